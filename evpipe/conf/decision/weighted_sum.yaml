# Lowest weighted sum of min-max normalised objectives (maximised ones flipped). Keys are the
# objective keys of cfg.problem.objectives; an objective not named gets weight 0. Empty = equal.
weighted_sum:
  kind: weighted_sum
  weights: {}
  top: 1
  filters: []
