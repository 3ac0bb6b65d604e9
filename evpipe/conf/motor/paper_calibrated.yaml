# Calibrated by `python -m evpipe +experiment=paper_calibration` (run 20261218-193147-e98daa): generated, do not edit.
# Fitted (bounds):
#   motor.torque_max_nm = 132.056 in [80, 250]
#   motor.speed_max_rad_s = 725.77 in [500, 1000]
#   cell.current_max_a = 46.9891 in [20, 120]
#   motor.viscous_nm_s_per_rad = 0.0124207 in [0, 0.05]
# Residual table:
# scenario      metric         design           target     value    tolerance    residual  within
# ------------  -------------  -------------  --------  --------  -----------  ----------  --------
# acceleration  v10_kmh        paper_optimum    60.04    60.04           1      0.0005016  True
# acceleration  vmax_kmh       paper_optimum   119.6    119.6            1     -0.02914    True
# max_speed     peak_power_kw  paper_optimum    49       50.07           2.5    0.4271     True
# max_speed     soc_end        paper_optimum     0.728    0.7216         0.01  -0.6352     True
# max_speed     peak_power_kw  paper_default    64       62.58           3.2   -0.4438     True
# max_speed     soc_end        paper_default     0.73     0.7382         0.01   0.8172     True
kind: pmsm_foc
power_max_w: 100000.0
torque_max_nm: 132.055565
speed_max_rad_s: 725.770347
speed_taper_rad_s: 5.0
emf_nm_per_a: 1.0
resistance_ohm: 0.02
inductance_h: 0.0003
mutual_inductance_h: 5.0e-05
pole_pairs: 4
inertia_kg_m2: 0.05
viscous_nm_s_per_rad: 0.012421
phase_current_max_a: 600.0
