# NSGA-III (pymoo): reference directions by Das-Dennis; pop_size is raised to their number.
kind: nsga3
pop_size: 100
n_gen: 100
n_partitions: 6                  # 84 directions for 4 objectives
seed: ${seed}
eliminate_duplicates: true
crossover: {prob: 0.9, eta: 30}
mutation: {prob: 1.0, eta: 20}
checkpoint_dir: runs/checkpoints
checkpoint_every: 10
