# @package _global_
# The paper's default design (80s5p, Emf 1, Rg 6) and its optimum (80s4p, Emf 0.251, Rg 6.1)
# over NEDC, the acceleration test and the 250 s maximum-speed test.
defaults:
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /design: paper_default
name: paper_default
mode: simulate
