# Calibrated by `python -m evpipe +experiment=paper_calibration` (run 20261218-151845-c1e17d): generated, do not edit.
# Fitted (bounds):
#   motor.torque_max_nm = 131.998 in [80, 250]
#   motor.speed_max_rad_s = 725.963 in [500, 1000]
#   cell.current_max_a = 46.9898 in [20, 120]
#   motor.viscous_nm_s_per_rad = 0.0120017 in [0, 0.05]
# Residual table:
# scenario      metric         design           target     value    tolerance    residual  within
# ------------  -------------  -------------  --------  --------  -----------  ----------  --------
# acceleration  v10_kmh        paper_optimum    60.04    60.02           1      -0.01609   True
# acceleration  vmax_kmh       paper_optimum   119.6    119.6            1       0.006208  True
# max_speed     peak_power_kw  paper_optimum    49       50.16           2.5     0.4634    True
# max_speed     soc_end        paper_optimum     0.728    0.7223         0.01   -0.5703    True
# max_speed     peak_power_kw  paper_default    64       62.8            3.2    -0.3748    True
# max_speed     soc_end        paper_default     0.73     0.7387         0.01    0.8706    True
capacity_ah: 20.0
mass_kg: 0.496
voltage_nominal_v: 3.3
voltage_max_v: 3.65
voltage_min_v: 2.5
current_max_a: 46.989838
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
