# C-TAEA (pymoo), a two-archive algorithm for constrained many-objective problems; its
# population is the number of Das-Dennis reference directions. (pymoo's MOEA/D refuses
# constrained problems, hence this decomposition-style alternative.)
kind: ctaea
n_gen: 100
n_partitions: 6                  # 84 directions for 4 objectives
seed: ${seed}
crossover: {prob: 1.0, eta: 30, n_offsprings: 1}
mutation: {prob: 1.0, eta: 20}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
