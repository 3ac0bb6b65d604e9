# The paper's car (Table 1) with Crr and Cd in their physical places: Table 1 prints
# Crr = 0.2 and Cd = 0.013, which would need ~101 kW to cruise at 120 km/h (the paper's own peak
# is 64 kW); read as swapped, Crr = 0.013 and Cd = 0.2. See vehicle=paper_table1_literal.
mass_kg: 1540.0
frontal_area_m2: 1.8
drag_coefficient: 0.2
rolling_coefficient: 0.013
air_density_kg_m3: 1.2
gravity_mps2: 9.81
