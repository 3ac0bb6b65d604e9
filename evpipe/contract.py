"""The public output contract, defined once: scenario names, metric names, design variables.

Reports, the database view, problems and users rely on these names; later versions extend them
without renaming.
"""

#: scenario name -> kind of test it runs (see evpipe.scenarios.spec)
SCENARIOS = {
    "nedc": "cycle", "wltc3b": "cycle", "udds": "cycle", "hwfet": "cycle", "us06": "cycle",
    "csv": "cycle", "acceleration": "acceleration", "max_speed": "max_speed", "grade": "grade",
}
CYCLE_METRICS = ("distance_km", "max_speed_error_kmh", "rms_speed_error_kmh", "soc_end",
                 "soc_drop", "energy_wh_per_km", "wheel_energy_pos_wh_per_km", "peak_power_kw",
                 "max_speed_kmh")
#: kind -> the metrics every scenario of that kind reports
METRICS = {
    "cycle": CYCLE_METRICS,
    "grade": CYCLE_METRICS,
    "acceleration": ("v10_kmh", "vmax_kmh", "t_0_100_s"),
    "max_speed": ("peak_power_kw", "soc_end", "max_speed_kmh"),
}
#: (scenario, metric) pairs of the standard scenarios (the columns of the design_metrics view)
CONTRACT_PAIRS = tuple((s, m) for s, kind in SCENARIOS.items() for m in METRICS[kind])

#: the paper's design variables, as aliases of the config parameters they set
ALIASES = {
    "ns": "battery.n_series",
    "np": "battery.n_parallel",
    "emf": "motor.emf_nm_per_a",
    "rg": "transmission.gear_ratio",
}
#: the aliases that count cells (whole numbers); the others are real numbers
INTEGER_ALIASES = ("ns", "np")
#: per-design quantities (no scenario prefix)
PER_DESIGN = ("battery_mass_kg", *ALIASES)
#: run modes (`evpipe.app.RUNNERS` holds the runner of each); the database records all but
#: `reproduce`, which stores its designs as a simulate run and its study as an optimize run;
#: `robustness` and `verify` analyse the picks of a stored study
MODES = ("simulate", "optimize", "calibrate", "reproduce", "robustness", "verify", "sensitivity")
