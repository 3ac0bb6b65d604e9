# Imported from FASTSim 3 by `python -m evpipe.vehicles import`: 2020 Chevrolet Bolt EV.
# Source: FASTSim 3.1.0 resource 2020 Chevrolet Bolt EV thrml.yaml (min_fastsim_version 3.1.0).
# FASTSim: Copyright 2020 Alliance for Energy Innovation, LLC; Apache License 2.0 (evpipe/vehicles/licenses/).
# Changes: translated to evpipe's schema (docs/real_vehicles.md); re-import rather than edit.
# Unsupported (in the source, not simulated by evpipe):
#   - cabin = LumpedCabin: cabin thermal model, not simulated
#   - hvac = LumpedCabinAndRES: HVAC (its aux power is not added), not simulated
#   - pt_type.BEV.res.thrml = RESLumpedThermal: battery thermal model, not simulated
# Approximated:
#   - pt_type.BEV.res.eff_interp: CRateTemperature at 22 degC (FASTSim's thermal model lets the battery temperature vary)
# Notes:
#   - pt_type.BEV.em: regeneration at the efficiency of zero output power (0.873611), FASTSim 3.1.0's rule, written as the axis from -1
#   - year = 2020
kind: efficiency_map  # FASTSim ElectricMachine (motor + inverter)
power_max_w: 149139.974  # pt_type.BEV.em.pwr_out_max_watts (both directions)
torque_max_nm: null  # not in FASTSim: power-limited only
speed_max_rad_s: null  # not in FASTSim: no speed limit
inertia_kg_m2: 0.0  # not in FASTSim
efficiency_power_fraction_points: [-1.0, 0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]  # pt_type.BEV.em.eff_interp_achieved.data.grid (shaft power / power_max_w)
efficiency_values: [0.8736113907685258, 0.8736113907685258, 0.894336709838892, 0.9150620289092581, 0.9357873479796243, 0.9461500075148074, 0.9565126670499905, 0.9772379861203567, 0.9876006456555396, 0.9876006456555396, 0.9772379861203567, 0.9668753265851735]  # pt_type.BEV.em.eff_interp_achieved.data.values
efficiency_interpolation: linear  # pt_type.BEV.em.eff_interp_achieved.strategy
