# evpipe root config: one group per concern. Experiments (`+experiment=...`) are small
# `# @package _global_` overrides on top of this.
defaults:
  - cell: a123_amp20
  - battery: ideal
  - inverter: default
  - motor: pmsm_foc
  - transmission: default
  - controller: pid
  - vehicle: default    # after the components: a vehicle may select its own (vehicle=zoe_ze50)
  - scenario: nedc                          # driving cycles to run (one or a list)
  - performance: [acceleration, max_speed]  # performance tests to run (one or a list)
  - sim: default
  - db: duckdb
  - problem: paper                          # variables, objectives, constraints
  - optimizer: nsga2
  - decision: [min_battery_mass, min_gear_ratio, knee, weighted_sum, topsis, lexicographic]
  - evaluator: serial
  - calibration: paper                      # targets and parameters for mode=calibrate
  - robustness: null                        # perturbations the picks are re-evaluated under
  - verification: null                      # re-simulate the picks with another motor reading
  - sensitivity: null                       # parameters and metrics for mode=sensitivity
  - design: paper_default                   # design point(s) for mode=simulate (last: an
                                            # exported design replaces the groups above)
  - override hydra/help: evpipe             # `evpipe --help`
  - _self_

name: default          # experiment name recorded in the database and used for output folders
mode: simulate         # simulate: design.points | optimize: the study | calibrate | reproduce
                       # | robustness, verify: the picks of `study` | sensitivity
seed: 0
resume: null           # optimise only: a run_id or `latest` to continue an interrupted study
report: true           # write a report under reports/<name>/<run_id>/ at the end of a study
study: null            # mode=robustness|verify: the stored study (run_id or latest) to analyse
scenario: {}           # filled by the groups above; stays empty with scenario=[] (or performance=[])
performance: {}

hydra:
  run:
    dir: runs/${name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: runs/multirun/${name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
