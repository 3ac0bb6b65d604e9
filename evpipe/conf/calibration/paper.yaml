# Calibration of parameters the paper does not give, against the numbers it reports for
# its default design (80s5p, Emf 1, Rg 6) and its optimum (80s4p, Emf 0.251, Rg 6.1), the design
# points of `design.points` (labels paper_default, paper_optimum).
# Residual = weight * (value - target) / tolerance; the tolerances are the reproduction report's.
# `python -m evpipe +experiment=paper_calibration` writes conf/<group>/<output>.yaml for every
# group below (here conf/motor/paper_calibrated.yaml and conf/cell/paper_calibrated.yaml).
output: paper_calibrated
conf_dir: null          # null: the project's conf/ directory
max_evaluations: 120    # least-squares function evaluations (each one batch of all design points)
diff_step: 0.01         # finite-difference step, as a fraction of each parameter's bound range
parameters:             # start: null takes the value of the composed config
  - {path: motor.torque_max_nm, low: 80.0, high: 250.0}         # Cmax sets V10
  - {path: motor.speed_max_rad_s, low: 500.0, high: 1000.0}     # wmax sets Vmax = wmax rw / Rg
  - {path: cell.current_max_a, low: 20.0, high: 120.0}          # Imax sets the peak battery power
  - {path: motor.viscous_nm_s_per_rad, low: 0.0, high: 0.05}    # B: losses, hence the end SoC
targets:
  - {scenario: acceleration, metric: v10_kmh, design: paper_optimum, target: 60.04, tolerance: 1.0}
  - {scenario: acceleration, metric: vmax_kmh, design: paper_optimum, target: 119.6, tolerance: 1.0}
  - {scenario: max_speed, metric: peak_power_kw, design: paper_optimum, target: 49.0, tolerance: 2.5}
  - {scenario: max_speed, metric: soc_end, design: paper_optimum, target: 0.728, tolerance: 0.010}
  - {scenario: max_speed, metric: peak_power_kw, design: paper_default, target: 64.0, tolerance: 3.2}
  - {scenario: max_speed, metric: soc_end, design: paper_default, target: 0.730, tolerance: 0.010}
