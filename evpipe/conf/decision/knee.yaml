# Knee of the front: the design farthest below the hyperplane through the individual best
# designs, in objectives normalised to [0, 1] over the candidates (Das 1999).
knee:
  kind: knee
  top: 1
  filters: []
