# The paper's kind of study on an imported real car (vehicle=zoe_ze50, `+experiment=zoe_pareto`):
# pack size and gear ratio of an efficiency-map car. Keys as in problem/paper.yaml.
variables:
  - {name: battery.energy_capacity_kwh, type: real, low: 30.0, high: 80.0}  # pack energy
  - {name: transmission.gear_ratio, type: real, low: 6.0, high: 12.0}       # single reduction
objectives:
  - {key: battery_mass_kg, sense: min}               # pack mass (capacity / specific energy)
  - {key: wltc3b.energy_wh_per_km, sense: min}       # battery-terminal energy on WLTC 3b
  - {key: acceleration.t_0_100_s, sense: min}        # 0-100 km/h time
constraints:
  - {key: acceleration.t_0_100_s, max: 12.0}         # no slower than 12 s to 100 km/h
  - {key: max_speed.max_speed_kmh, min: 115}         # reaches the 120 km/h test speed (-5 km/h)
  - {key: wltc3b.max_speed_error_kmh, max: 5.0}      # follows the cycle it is scored on (its
                                                     # 131 km/h peak: a slower car uses less)
