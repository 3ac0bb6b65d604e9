# Imported from FASTSim 3 by `python -m evpipe.vehicles import`: 2022 Tesla Model 3 RWD.
# Source: FASTSim 3.1.0 resource 2022 Tesla Model 3 RWD thrml.yaml (min_fastsim_version 3.1.0).
# FASTSim: Copyright 2020 Alliance for Energy Innovation, LLC; Apache License 2.0 (evpipe/vehicles/licenses/).
# Changes: translated to evpipe's schema (docs/real_vehicles.md); re-import rather than edit.
# Unsupported (in the source, not simulated by evpipe):
#   - cabin = LumpedCabin: cabin thermal model, not simulated
#   - hvac = LumpedCabinAndRES: HVAC (its aux power is not added), not simulated
#   - pt_type.BEV.res.thrml = RESLumpedThermal: battery thermal model, not simulated
# Notes:
#   - pt_type.BEV.em: regeneration at the efficiency of zero output power (0.84), FASTSim 3.1.0's rule, written as the axis from -1
#   - year = 2022
defaults:
  - override /motor@_global_.motor: model3_rwd
  - override /battery@_global_.battery: model3_rwd
  - override /transmission@_global_.transmission: model3_rwd
  - override /inverter@_global_.inverter: lumped
  - _self_
mass_kg: 1752.0  # mass_kilograms
frontal_area_m2: 2.22  # chassis.frontal_area_square_meters
drag_coefficient: 0.23  # chassis.drag_coef
rolling_coefficient: 0.007  # chassis.wheel_rr_coef
air_density_kg_m3: 1.172848  # FASTSim 3.1.0 drag density
gravity_mps2: 9.8  # FASTSim 3.1.0 constant
aux_power_w: 250.0  # pwr_aux_base_watts
wheel_inertia_kg_m2: 0.815  # chassis.wheel_inertia_kilogram_square_meters (per wheel)
wheel_count: 4  # chassis.num_wheels
traction_accel_max_mps2: 4.64700763173447  # grip limit mu f g / (1 + s h mu / L) from chassis wheel_fric_coef, drive_axle_weight_frac, cg_height_meters, wheel_base_meters, drive_type
