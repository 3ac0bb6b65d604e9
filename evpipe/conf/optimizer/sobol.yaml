# Scrambled Sobol' points (scipy.stats.qmc): a low-discrepancy design of experiments of n_samples
# points (a power of 2); integers floored so each integer has an equal share. Evaluated
# batch_size points per generation; n_gen follows from n_samples.
kind: sobol
n_samples: 1024
batch_size: 512
optimization: null     # null | random-cd | lloyd
seed: ${seed}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
