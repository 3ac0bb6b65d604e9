# @package _global_
# The paper's study with the fair problem (problem=paper_equal_speed): every design compared on
# the end SoC of the 250 s max-speed test has reached its 120 km/h reference. Compare it with
# the paper's formulation: `evpipe-report compare=<nedc_pareto run>,<this run>`.
defaults:
  - nedc_pareto
  - override /problem: paper_equal_speed
name: nedc_pareto_fair
