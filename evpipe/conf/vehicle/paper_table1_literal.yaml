# Table 1 exactly as printed (Crr = 0.2, Cd = 0.013). Kept to show why it cannot be the
# paper's model: rolling resistance alone is 3 kN, ~101 kW at 120 km/h.
defaults:
  - default
  - _self_
drag_coefficient: 0.013
rolling_coefficient: 0.2
