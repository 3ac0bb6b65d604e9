# Objectives in priority order: at each level keep the designs within
# max(abs_tol, rel_tol * |best|) of the best, then take the best on the levels in order.
# Here: a battery at most 5 % above the lightest, then peak power at most 2 % above the lowest,
# then the lowest gear ratio. `sense` defaults to the objective's own.
lexicographic:
  kind: lexicographic
  order:
    - {key: battery_mass_kg, rel_tol: 0.05}
    - {key: max_speed.peak_power_kw, rel_tol: 0.02}
    - {key: rg}
  top: 1
  filters: []
