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
capacity_ah: 20.0
mass_kg: 0.496
voltage_nominal_v: 3.3
voltage_max_v: 3.65
voltage_min_v: 2.5
current_max_a: 46.989142
charge_current_max_a: 47.0
soc_points:
- 0.0
- 0.02
- 0.05
- 0.1
- 0.2
- 0.3
- 0.4
- 0.5
- 0.6
- 0.7
- 0.8
- 0.9
- 0.95
- 0.98
- 1.0
ocv_v:
- 2.5
- 2.9
- 3.1
- 3.2
- 3.25
- 3.27
- 3.285
- 3.295
- 3.305
- 3.315
- 3.33
- 3.345
- 3.37
- 3.42
- 3.6
