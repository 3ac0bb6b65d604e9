# The paper's maximum-velocity test: a 120 km/h reference from standstill held for 250 s.
max_speed:
  kind: max_speed
  speed_kmh: 120.0
  duration_s: 250.0
