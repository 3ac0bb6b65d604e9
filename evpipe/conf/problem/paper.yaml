# The paper's study (Section 4): four design variables with the bounds of Table 1, four
# objectives and three constraints. Keys are `<scenario>.<metric>` of the output contract or a
# per-design name (battery_mass_kg or a variable); any of them can be swapped without code changes.
variables:
  - {name: ns, type: int, low: 1, high: 100}     # cells in series
  - {name: np, type: int, low: 1, high: 10}      # parallel strings
  - {name: emf, type: real, low: 0.1, high: 2.0}  # motor EMF constant, N.m/A
  - {name: rg, type: real, low: 1.0, high: 12.0}  # gear ratio
objectives:
  - {key: battery_mass_kg, sense: min}            # f1: battery mass
  - {key: max_speed.soc_end, sense: max}          # f2: SoC at the end of the 250 s max-speed test
  - {key: max_speed.peak_power_kw, sense: min}    # f3: peak electric power
  - {key: rg, sense: min}                         # f4: gear ratio (gearbox volume)
constraints:
  - {key: acceleration.v10_kmh, min: 55, max: 65}    # c1: V10 = 60 +- 5 km/h
  - {key: acceleration.vmax_kmh, min: 115, max: 125} # c2: Vmax = 120 +- 5 km/h
  - {key: battery_mass_kg, max: 200}                 # c3: battery lighter than 200 kg
