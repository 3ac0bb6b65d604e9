# Full demand from standstill: V10 (speed at 10 s), 0-100 km/h time, terminal top speed Vmax.
acceleration:
  kind: acceleration
  duration_s: 30.0
