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
  - default  # gear_ratio: not in FASTSim (see the docs)
  - _self_
efficiency: 0.92  # pt_type.BEV.transmission.eff_interp (both directions)
wheel_radius_m: 0.31045  # chassis.wheel_radius_meters
