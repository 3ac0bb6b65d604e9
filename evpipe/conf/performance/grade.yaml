# Hold a speed on a grade (the paper's "velocity in a grade road"), starting at that speed.
grade:
  kind: grade
  speed_kmh: 60.0
  grade_percent: 8.0
  duration_s: 120.0
