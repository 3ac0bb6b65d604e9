# Default motor: quasi-steady dq reading (i_d = 0) of the paper's PMSM. The paper does not give
# Pmax, Cmax, wmax, R, L, M, p, J, B: these are chosen so the paper's default and optimum land near
# its reported V10, Vmax, peak powers and end SoC (see README, "Deviations from the paper").
kind: pmsm_foc
power_max_w: 100000.0       # not binding: the battery current limit sets the peak power
torque_max_nm: 132.0        # sets V10 (~60 km/h for Rg ~ 6)
speed_max_rad_s: 726.0      # sets Vmax = wmax * rw / Rg (~120 km/h for Rg ~ 6.1)
speed_taper_rad_s: 5.0
emf_nm_per_a: 1.0
resistance_ohm: 0.02
inductance_h: 0.0003
mutual_inductance_h: 0.00005
pole_pairs: 4
inertia_kg_m2: 0.05
viscous_nm_s_per_rad: 0.012
phase_current_max_a: 600.0
