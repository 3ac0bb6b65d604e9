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
  - default  # gear_ratio: not in FASTSim (see the docs)
  - _self_
efficiency: 0.98  # pt_type.BEV.transmission.eff_interp (both directions)
wheel_radius_m: 0.33435  # chassis.wheel_radius_meters
