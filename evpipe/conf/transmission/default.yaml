# Gearbox ratio Rg (a design variable), an ideal gear as in the paper's Modelica model, rw = 0.28 m.
gear_ratio: 6.0
efficiency: 1.0
wheel_radius_m: 0.28
