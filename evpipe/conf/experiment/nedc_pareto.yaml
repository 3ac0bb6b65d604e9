# @package _global_
# The paper's study (Section 4): NSGA-II over Ns, Np, Emf, Rg (Table 1 bounds) minimising
# battery mass, peak power of the 250 s max-speed test and gear ratio, maximising its end SoC,
# subject to V10 = 60 +- 5 km/h, Vmax = 120 +- 5 km/h and battery mass < 200 kg.
# NEDC is run too so that reports show the chosen designs on the paper's cycle. The motor and cell
# use the parameters fitted by `+experiment=paper_calibration` (motor/cell=paper_calibrated).
defaults:
  - override /motor: paper_calibrated
  - override /cell: paper_calibrated
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /problem: paper
  - override /optimizer: nsga2
name: nedc_pareto
mode: optimize
