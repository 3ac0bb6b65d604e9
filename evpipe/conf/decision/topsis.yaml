# TOPSIS: highest relative closeness to the ideal design (vector-normalised objectives,
# weights as in weighted_sum; empty = equal weights).
topsis:
  kind: topsis
  weights: {}
  top: 1
  filters: []
