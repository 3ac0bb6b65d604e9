min_wltc_energy:
  kind: extreme
  key: wltc3b.energy_wh_per_km   # battery-terminal energy on WLTC 3b
  sense: min
  top: 1
  filters: []
