# A123 AMP20 LiFePO4 pouch cell. Capacity: the paper's 20 Ah (the datasheet says 19.6 Ah); mass,
# voltages from the datasheet (0.496 kg, 3.3 V nominal, 3.65 / 2.5 V limits). The datasheet allows
# 360 A continuous discharge; the paper's reported peak powers (64 kW for 80s5p, 49 kW for 80s4p)
# follow from a per-cell limit near 47 A, used here for discharge and regen charge.
# OCV table: a representative LiFePO4 curve (assumption, not datasheet data), plateau at 3.3 V.
capacity_ah: 20.0
mass_kg: 0.496
voltage_nominal_v: 3.3
voltage_max_v: 3.65
voltage_min_v: 2.5
current_max_a: 47.0
charge_current_max_a: 47.0
soc_points: [0.0, 0.02, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 0.98, 1.0]
ocv_v: [2.50, 2.90, 3.10, 3.20, 3.25, 3.27, 3.285, 3.295, 3.305, 3.315, 3.33, 3.345, 3.37, 3.42, 3.60]
