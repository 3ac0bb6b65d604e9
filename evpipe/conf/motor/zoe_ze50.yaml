# Imported from FASTSim 3 by `python -m evpipe.vehicles import`: 2022 Renault Zoe ZE50 R135.
# Source: FASTSim 3.1.0 resource 2022_Renault_Zoe_ZE50_R135.yaml (min_fastsim_version 3.1.0).
# FASTSim: Copyright 2020 Alliance for Energy Innovation, LLC; Apache License 2.0 (evpipe/vehicles/licenses/).
# Changes: translated to evpipe's schema (docs/real_vehicles.md); re-import rather than edit.
# Notes:
#   - chassis.glider_mass_kilograms = 1502 (not used: the vehicle mass applies)
#   - chassis.cargo_mass_kilograms = 136.8 (not used: the vehicle mass applies)
#   - pt_type.BEV.em: regeneration at the efficiency of zero output power (0.84), FASTSim 3.1.0's rule, written as the axis from -1
#   - year = 2022
kind: efficiency_map  # FASTSim ElectricMachine (motor + inverter)
power_max_w: 100000.0  # pt_type.BEV.em.pwr_out_max_watts (both directions)
torque_max_nm: null  # not in FASTSim: power-limited only
speed_max_rad_s: null  # not in FASTSim: no speed limit
inertia_kg_m2: 0.0  # not in FASTSim
efficiency_power_fraction_points: [-1.0, 0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]  # pt_type.BEV.em.eff_interp_achieved.data.grid (shaft power / power_max_w)
efficiency_values: [0.84, 0.84, 0.86, 0.88, 0.9, 0.91, 0.92, 0.9400000000000001, 0.95, 0.95, 0.9400000000000001, 0.93]  # pt_type.BEV.em.eff_interp_achieved.data.values
efficiency_interpolation: linear  # pt_type.BEV.em.eff_interp_achieved.strategy
