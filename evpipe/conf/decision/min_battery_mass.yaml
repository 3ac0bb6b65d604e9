# The paper's first pick: priority to the lightest battery. Ties: the objectives in declared
# order, then the lowest design_id.
min_battery_mass:
  kind: extreme
  key: battery_mass_kg
  sense: min
  top: 1
  filters: []
