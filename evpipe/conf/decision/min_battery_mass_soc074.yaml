# The lightest battery among the designs that end the 250 s max-speed test with SoC >= 0.74.
# Not selected by default: add it with `decision=[min_battery_mass,min_battery_mass_soc074]`
# or `+decision=min_battery_mass_soc074`.
min_battery_mass_soc074:
  kind: extreme
  key: battery_mass_kg
  sense: min
  top: 1
  filters: ["max_speed.soc_end >= 0.74"]
