# A user trace: `scenario=csv scenario.csv.path=/path/to/trace.csv` (columns time_s and
# speed_mps or speed_kmh).
csv:
  kind: cycle
  cycle: csv
  path: null
