# Uniform random sampling of the design space (a baseline): pop_size designs per generation.
kind: random
pop_size: 100
n_gen: 100
seed: ${seed}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
