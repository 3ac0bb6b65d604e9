# @package _global_
# The paper's kind of study on a real car: the Renault Zoe ZE50 R135 imported from FASTSim 3
# (vehicle=zoe_ze50, efficiency-map motor, energy-store battery), optimised over pack size and
# gear ratio for pack mass, WLTC 3b consumption and 0-100 km/h time (problem/zoe.yaml).
# FASTSim gives no torque or speed limit, gear ratio or pack mass; without them the gear ratio
# would not matter. The values below are stated assumptions (docs/real_vehicles.md,
# "Optimising a real car"): Renault's published 245 N.m, 140 km/h top speed and 326 kg pack.
defaults:
  - override /vehicle: zoe_ze50
  - override /scenario: [wltc3b]
  - override /performance: [acceleration, max_speed]
  - override /problem: zoe
  - override /optimizer: nsga2
  - override /decision: [min_battery_mass, min_wltc_energy, knee, topsis]
name: zoe_pareto
mode: optimize
vehicle:
  mass_kg: 1274.0                 # 1600 kg test mass minus the 326 kg pack (added back by evpipe)
battery:
  specific_energy_wh_per_kg: 167.7  # 54.66 kWh / 326 kg: the pack mass scales with capacity
motor:
  torque_max_nm: 245.0
  speed_max_rad_s: 1170.0         # 140 km/h at gear ratio 9.3 and the 0.31045 m wheel
transmission:
  gear_ratio: 9.3                 # the reference design's reduction (assumption)
optimizer:
  pop_size: 40
  n_gen: 25
