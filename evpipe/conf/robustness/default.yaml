# Robustness of the picks: each pick re-evaluated under every combination of the perturbations
# (3 x 3 x 3 = 27 cases), over the study's scenarios plus `scenarios`, and judged by the study's
# constraints plus `constraints`. A perturbation is {path, offset | relative | values}: `path` an
# alias (ns, np, emf, rg) or a numeric config path; `offset` in the parameter's unit, `relative`
# a fraction of the nominal value (the pick's own for a design variable, else the study's),
# `values` absolute. Run after a study (`robustness=default`) or on a stored one
# (`mode=robustness study=<run_id|latest> robustness=default`).
perturbations:
  - {path: vehicle.mass_kg, offset: [0, 100, 200]}                   # kg: passengers, luggage
  - {path: vehicle.drag_coefficient, relative: [-0.10, 0.0, 0.10]}     # Cd +-10 %
  - {path: vehicle.rolling_coefficient, relative: [-0.10, 0.0, 0.10]}  # tyres and road +-10 %
scenarios: [wltc3b, udds, us06, grade]
constraints:                                     # judged besides the study's own constraints
  - {key: wltc3b.rms_speed_error_kmh, max: 2.0}  # WLTP's +-2 km/h speed band, as an rms bound
  - {key: udds.rms_speed_error_kmh, max: 2.0}
  - {key: grade.max_speed_error_kmh, max: 5.0}   # holds 60 km/h on the 8 % grade within 5 km/h
# shown as ranges besides the objectives and constrained quantities; US06 (up to 3.8 m/s2) is
# beyond a car built for 60 km/h in 10 s, so its tracking is shown, not required
metrics: [nedc.energy_wh_per_km, wltc3b.energy_wh_per_km, udds.energy_wh_per_km,
          us06.energy_wh_per_km, us06.rms_speed_error_kmh]
max_rank: 1            # analyse each rule's picks of rank <= max_rank
