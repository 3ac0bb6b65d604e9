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
kind: energy  # FASTSim ReversibleEnergyStorage
energy_capacity_kwh: 54.0  # pt_type.BEV.res.energy_capacity_joules
soc_init: 0.98  # pt_type.BEV.res.max_soc (run() starts a BEV there)
soc_min: 0.05  # pt_type.BEV.res.min_soc
soc_max: 0.98  # pt_type.BEV.res.max_soc
power_discharge_max_w: 201227.4239  # pt_type.BEV.res.pwr_out_max_watts
power_charge_max_w: 201227.4239  # pt_type.BEV.res.pwr_out_max_watts
efficiency: 0.9848857801796105  # pt_type.BEV.res.eff_interp.Constant
specific_energy_wh_per_kg: null  # pt_type.BEV.res.mass_kilograms or specific_energy_joules_per_kilogram (null: in vehicle mass)
