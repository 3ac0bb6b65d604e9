# The paper's study made fair: the same variables, objectives and constraints, plus c4: the 250 s
# max-speed test's 120 km/h reference must be reached (within 0.5 km/h). The paper maximises the
# SoC at the end of that test, so a car that cannot reach 120 km/h drives slower, covers less
# distance and ends with more charge: it wins f2 by not doing the test. With c4 every design
# compared on f2 has driven the same speed profile (to 0.4 %). c2 still allows Vmax 115-125 km/h,
# so c4 in effect raises its lower bound to the reference.
defaults:
  - paper
  - _self_
constraints:
  - {key: acceleration.v10_kmh, min: 55, max: 65}    # c1: V10 = 60 +- 5 km/h
  - {key: acceleration.vmax_kmh, min: 115, max: 125} # c2: Vmax = 120 +- 5 km/h
  - {key: battery_mass_kg, max: 200}                 # c3: battery lighter than 200 kg
  - {key: max_speed.max_speed_kmh, min: 119.5}       # c4: the 120 km/h reference is reached
