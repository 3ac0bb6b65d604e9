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
kind: pmsm_foc
power_max_w: 100000.0
torque_max_nm: 131.998441
speed_max_rad_s: 725.962727
speed_taper_rad_s: 5.0
emf_nm_per_a: 1.0
resistance_ohm: 0.02
inductance_h: 0.0003
mutual_inductance_h: 5.0e-05
pole_pairs: 4
inertia_kg_m2: 0.05
viscous_nm_s_per_rad: 0.012002
phase_current_max_a: 600.0
