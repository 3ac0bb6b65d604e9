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
kind: energy  # FASTSim ReversibleEnergyStorage
energy_capacity_kwh: 66.0  # pt_type.BEV.res.energy_capacity_joules
soc_init: 1.0  # pt_type.BEV.res.max_soc (run() starts a BEV there)
soc_min: 0.0  # pt_type.BEV.res.min_soc
soc_max: 1.0  # pt_type.BEV.res.max_soc
power_discharge_max_w: 165000.0  # pt_type.BEV.res.pwr_out_max_watts
power_charge_max_w: 165000.0  # pt_type.BEV.res.pwr_out_max_watts
efficiency: null  # pt_type.BEV.res.eff_interp.CRateTemperature at 22 degC: a table
efficiency_c_rate_points_per_h: [-5.0, -3.0, -1.0, -0.5, -0.1, 0.1, 0.5, 1.0, 2.0, 3.0, 5.0]  # pt_type.BEV.res.eff_interp.CRateTemperature at 22 degC, grid 0 (P_terminal [W] / capacity [Wh])
efficiency_table: [0.8890316481891007, 0.9338005974644038, 0.9780031338233102, 0.9890050818240874, 0.9978012184646788, 0.9978232386500274, 0.9889296855280842, 0.977370163202461, 0.9526078178673105, 0.9252974719089084, 0.8606276861882831]  # pt_type.BEV.res.eff_interp.CRateTemperature at 22 degC, values
specific_energy_wh_per_kg: null  # pt_type.BEV.res.mass_kilograms or specific_energy_joules_per_kilogram (null: in vehicle mass)
