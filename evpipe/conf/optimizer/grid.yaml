# Full-factorial design of experiments: `levels` evenly spaced values per variable (an int, or a
# mapping {variable: levels}); integer variables take at most every integer of their range.
# Evaluated batch_size points per generation; n_gen follows from the grid size.
kind: grid
levels: 5
batch_size: 500
seed: ${seed}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
