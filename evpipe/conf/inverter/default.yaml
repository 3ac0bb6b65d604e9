# Eq. (2)-(6): efficiency nu = 0.98 both ways; phase amplitude a * Vb / 2.
# The paper's PID output `a` has no stated bound. With Emf = 1 N.m/A the default design needs
# a ~ 5.5 at 120 km/h (Emf * wm ~ 714 V against Vb / 2 ~ 132 V); a is bounded at 6 so the
# paper's default runs as reported. A physical sine-PWM inverter has a <= 1 (1.15 with
# third-harmonic injection): set modulation_max to see the voltage limit the paper ignores.
efficiency: 0.98
modulation_max: 6.0
