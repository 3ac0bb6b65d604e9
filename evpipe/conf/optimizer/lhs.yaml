# Latin hypercube design of experiments (scipy.stats.qmc): n_samples points, one in each of
# n_samples equal slices of every variable; integers floored so each integer has an equal share.
# Evaluated batch_size points per generation; n_gen follows from n_samples.
kind: lhs
n_samples: 1000
batch_size: 500
optimization: null     # null | random-cd (lower centred discrepancy) | lloyd
seed: ${seed}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
