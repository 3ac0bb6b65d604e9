# Imported from FASTSim 3 by `python -m evpipe.vehicles import`: 2022 Renault Zoe ZE50 R135.
# Source: FASTSim 3.1.0 resource 2022_Renault_Zoe_ZE50_R135.yaml (min_fastsim_version 3.1.0).
# FASTSim: Copyright 2020 Alliance for Energy Innovation, LLC; Apache License 2.0 (evpipe/vehicles/licenses/).
# Changes: translated to evpipe's schema (docs/real_vehicles.md); re-import rather than edit.
# Notes:
#   - chassis.glider_mass_kilograms = 1502 (not used: the vehicle mass applies)
#   - chassis.cargo_mass_kilograms = 136.8 (not used: the vehicle mass applies)
#   - pt_type.BEV.em: regeneration at the efficiency of zero output power (0.84), FASTSim 3.1.0's rule, written as the axis from -1
#   - year = 2022
defaults:
  - override /motor@_global_.motor: zoe_ze50
  - override /battery@_global_.battery: zoe_ze50
  - override /transmission@_global_.transmission: zoe_ze50
  - override /inverter@_global_.inverter: lumped
  - _self_
mass_kg: 1600.0  # mass_kilograms
frontal_area_m2: 2.5121646  # chassis.frontal_area_square_meters
drag_coefficient: 0.33  # chassis.drag_coef
rolling_coefficient: 0.009  # chassis.wheel_rr_coef
air_density_kg_m3: 1.172848  # FASTSim 3.1.0 drag density
gravity_mps2: 9.8  # FASTSim 3.1.0 constant
aux_power_w: 250.0  # pwr_aux_base_watts
wheel_inertia_kg_m2: 0.815  # chassis.wheel_inertia_kilogram_square_meters (per wheel)
wheel_count: 4  # chassis.num_wheels
traction_accel_max_mps2: 4.109180345285524  # grip limit mu f g / (1 + s h mu / L) from chassis wheel_fric_coef, drive_axle_weight_frac, cg_height_meters, wheel_base_meters, drive_type
