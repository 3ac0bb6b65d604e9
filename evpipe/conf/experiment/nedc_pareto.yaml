# @package _global_
# The paper's study (Section 4): NSGA-II over Ns, Np, Emf, Rg (Table 1 bounds) minimising
# battery mass, peak power of the 250 s max-speed test and gear ratio, maximising its end SoC,
# subject to V10 = 60 +- 5 km/h, Vmax = 120 +- 5 km/h and battery mass < 200 kg.
# NEDC is run too so that reports show the chosen designs on the paper's cycle. The motor and cell
# use the parameters fitted by `+experiment=paper_calibration` (motor/cell=paper_calibrated).
# After the study the picks are verified by the three-phase motor model and re-evaluated under
# perturbed mass, Cd, Crr and four more scenarios; `~verification ~robustness` skips both.
defaults:
  - override /motor: paper_calibrated
  - override /cell: paper_calibrated
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /problem: paper
  - override /optimizer: nsga2
  - override /verification: abc
  - override /robustness: default
name: nedc_pareto
mode: optimize
