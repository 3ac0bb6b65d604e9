# @package _global_
# Global sensitivity of the paper's study (NEDC, acceleration and 250 s max-speed tests, calibrated
# motor and cell): Sobol' indices of NEDC energy and V10 to mass, Cd, Crr, Emf, Rg, Ns and Np.
# `sensitivity.method=morris` screens with elementary effects instead.
defaults:
  - override /motor: paper_calibrated
  - override /cell: paper_calibrated
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /sensitivity: paper
name: paper_sensitivity
mode: sensitivity
evaluator:
  chunk_size: 4096     # one simulate call per batch
