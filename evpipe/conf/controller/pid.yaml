# Speed PID (the paper's PID_Voltage; gains not given in the paper). The output is an
# acceleration demand; regeneration first, friction brakes for the rest.
kp_per_s: 3.0
ki_per_s2: 2.0
kd: 0.0
brake_decel_max_mps2: 6.0
regen_min_speed_mps: 1.0
