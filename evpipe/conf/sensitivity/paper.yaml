# Which of mass, Cd, Crr, Emf, Rg, Ns, Np drive NEDC energy and V10? Sobol' indices (SALib) over
# ranges around the paper's designs: N (2D + 2) = 1024 x 16 = 16,384 evaluations.
method: sobol          # sobol: S1, ST, S2 with confidence intervals | morris: mu, mu_star, sigma
parameters:            # name: an alias (ns, np, emf, rg) or a numeric config path
  - {name: vehicle.mass_kg, low: 1400, high: 1700}
  - {name: vehicle.drag_coefficient, low: 0.18, high: 0.22}
  - {name: vehicle.rolling_coefficient, low: 0.0117, high: 0.0143}
  - {name: emf, low: 0.2, high: 1.2}
  - {name: rg, low: 5.0, high: 7.0}
  - {name: ns, low: 60, high: 100, type: int}
  - {name: np, low: 3, high: 7, type: int}
metrics: [nedc.energy_wh_per_km, acceleration.v10_kmh]
n: 1024                # base samples (Sobol': a power of 2) or trajectories (Morris)
second_order: true     # Sobol': also S2 (N (2D + 2) evaluations instead of N (D + 2))
levels: 4              # Morris: grid levels (even)
resamples: 100         # bootstrap resamples for the confidence intervals
confidence: 0.95
seed: ${seed}
batch_size: 4096       # samples per evaluation batch (one database write each)
constraints: ${problem.constraints}   # decide each sample's `feasible` (not the indices)
