# @package _global_
# Fit the parameters the paper leaves out (calibration/paper.yaml) to the numbers it reports for
# its default design and optimum; writes conf/motor/paper_calibrated.yaml and
# conf/cell/paper_calibrated.yaml and stores the fit as a run with mode calibrate.
# Use the result with `motor=paper_calibrated cell=paper_calibrated`.
defaults:
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /design: paper_default
name: paper_calibration
mode: calibrate
