# NSGA-II (pymoo) with SBX crossover and polynomial mutation; integers by rounding repair.
# The paper gives no population or generation count: see the README, "Design optimisation", for why these.
kind: nsga2
pop_size: 100
n_gen: 100
seed: ${seed}
eliminate_duplicates: true
crossover: {prob: 0.9, eta: 15}   # pymoo SBX keyword arguments
mutation: {prob: 1.0, eta: 20}    # pymoo PM keyword arguments (prob_var defaults to 1/n_var)
checkpoint_dir: runs/checkpoints  # <checkpoint_dir>/<run_id>.pkl at the start and every checkpoint_every generations
checkpoint_every: 10              # a resume replays up to checkpoint_every - 1 generations from the database
