# @package _global_
# Does evpipe reproduce the paper? Runs its default design, its optimum and the two named Pareto
# designs over NEDC, the acceleration test and the 250 s max-speed test, runs the NSGA-II study
# (problem paper, optimizer nsga2), and writes reports/paper_reproduction/<run_id>/ with a verdict
# per number (pass, fail, or not reproducible with evpipe's own evidence) and Figs 14-21 redrawn.
# The numbers below are the paper's (inputs to compare with, not results), each with the
# tolerance of evpipe's check.
defaults:
  - override /scenario: nedc
  - override /performance: [acceleration, max_speed]
  - override /problem: paper
  - override /optimizer: nsga2
name: paper_reproduction
mode: reproduce
reproduction:
  out_root: reports/paper_reproduction  # the report goes to <out_root>/<run_id>/
  study_run: null                       # null: run the study now; or the run_id of a finished one
  designs:                              # the paper's named designs (Sections 3-4)
    default: {ns: 80, np: 5, emf: 1.0, rg: 6.0}
    optimum: {ns: 80, np: 4, emf: 0.251, rg: 6.1}
    min_mass: {ns: 76, np: 4, emf: 0.264, rg: 6.91}     # "priority to the battery mass"
    min_gear: {ns: 79, np: 5, emf: 0.309, rg: 4.92}     # "priority to the gear-box volume"
  paper:
    nedc_duration_s: 1180.0
    nedc_distance_km: [11.01, 0.05]          # [value, tolerance]
    nedc_tracking_error_kmh: 2.4             # the paper's "< 2 %" of 120 km/h, at most
    nedc_soc: [0.80, 0.67]                   # Fig. 15: start and end of NEDC
    nedc_soc_tolerance: 0.01
    nedc_repeats: [4.6, 0.2]                 # with SoC_min below
    soc_min: 0.2
    battery_mass_kg: {default: 198.4, optimum: 158.72, min_mass: 150.8}
    optimum: {v10_kmh: [60.04, 1.0], vmax_kmh: [119.6, 1.0], peak_power_kw: [49.0, 2.5],
              soc_end: [0.728, 0.010]}
    default: {peak_power_kw: [64.0, 3.2], soc_end: [0.730, 0.010], vmax_min_kmh: 120.0}
    mass_reduction: [0.20, 0.005]            # optimum against default
    front_battery_mass_kg: [146.8, 198.4]    # floor checked by a Cmax x per-cell current scan
    front_soc_end: [0.71, 0.76]              # checked on the front's packs >= the mass floor
    table2_ns: [74, 83]                      # Table 2 ranges over the front
    table2_np: [4, 5]
    table2_peak_power_kw: [151.1, 178.4]
    table2_rg: [4.92, 7.36]
    table2_rg_tolerance: 0.25
