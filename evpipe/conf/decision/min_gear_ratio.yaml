# The paper's second pick: priority to the smallest gearbox (lowest gear ratio).
min_gear_ratio:
  kind: extreme
  key: rg
  sense: min
  top: 1
  filters: []
