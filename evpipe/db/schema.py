"""The results-database schema, defined once as SQLAlchemy Core tables.

No foreign keys: DuckDB rejects UPDATEs of rows that other tables reference, and a run's status
is updated in place. Integer primary keys use an explicit Sequence (duckdb-engine needs it) and the
schema is never reflected (reflection breaks with duckdb-engine on SQLAlchemy >= 2.0.45).

Versions: a database records the SCHEMA_VERSION that created it. `MIGRATIONS[v]` upgrades a
database of version v to v + 1 in place; they only add (tables), so every row a database holds
keeps its meaning. Version 2 added `pick_evaluations` and `sensitivity_indices`.
"""

import sqlalchemy as sa

from evpipe.contract import ALIASES, CONTRACT_PAIRS, INTEGER_ALIASES

SCHEMA_VERSION = 2

RUN_STATUSES = ("running", "finished", "failed", "interrupted")
DESIGN_STATUSES = ("ok", "failed")

TRACE_COLUMNS = (
    "time_s",
    "speed_ref_kmh",
    "speed_kmh",
    "soc",
    "current_a",
    "power_kw",
    "torque_nm",
    "motor_speed_rad_s",
)

metadata = sa.MetaData()
design_id_seq = sa.Sequence("design_id_seq", metadata=metadata)

schema_version = sa.Table(
    "schema_version", metadata, sa.Column("version", sa.Integer, nullable=False)
)

runs = sa.Table(
    "runs",
    metadata,
    sa.Column("run_id", sa.Text, primary_key=True),
    sa.Column("experiment", sa.Text, nullable=False),
    sa.Column("mode", sa.Text, nullable=False),
    sa.Column("started_at", sa.DateTime, nullable=False),
    sa.Column("finished_at", sa.DateTime),
    sa.Column("status", sa.Text, nullable=False),
    sa.Column("seed", sa.BigInteger),
    sa.Column("config_yaml", sa.Text, nullable=False),
    sa.Column("config_hash", sa.Text, nullable=False),
    sa.Column("overrides", sa.Text, nullable=False),
    sa.Column("evpipe_version", sa.Text, nullable=False),
    sa.Column("git_commit", sa.Text),
    sa.Column("hostname", sa.Text, nullable=False),
    sa.Column("pid", sa.Integer, nullable=False),
    sa.Column("output_dir", sa.Text),
    sa.Column("sweep_dir", sa.Text),
    sa.Column("job_num", sa.Integer),
)

designs = sa.Table(
    "designs",
    metadata,
    sa.Column("design_id", sa.BigInteger, design_id_seq, primary_key=True),
    sa.Column("run_id", sa.Text, nullable=False),
    sa.Column("generation", sa.Integer),
    *(sa.Column(a, sa.Integer if a in INTEGER_ALIASES else sa.Double, nullable=False)
      for a in ALIASES),
    sa.Column("params_json", sa.Text, nullable=False),
    sa.Column("model_hash", sa.Text, nullable=False),
    sa.Column("status", sa.Text, nullable=False),
    sa.Column("failure_reason", sa.Text),
    sa.Column("battery_mass_kg", sa.Double),
    sa.Column("feasible", sa.Boolean),
    sa.Column("constraint_violation", sa.Double),
    sa.Column("cached_from", sa.BigInteger),
)

metrics = sa.Table(
    "metrics",
    metadata,
    sa.Column("design_id", sa.BigInteger, nullable=False),
    sa.Column("scenario", sa.Text, nullable=False),
    sa.Column("metric", sa.Text, nullable=False),
    sa.Column("value", sa.Double, nullable=False),
)

traces = sa.Table(
    "traces",
    metadata,
    sa.Column("design_id", sa.BigInteger, nullable=False),
    sa.Column("scenario", sa.Text, nullable=False),
    *(sa.Column(name, sa.Double) for name in TRACE_COLUMNS),
)

generations = sa.Table(
    "generations",
    metadata,
    sa.Column("run_id", sa.Text, nullable=False),
    sa.Column("generation", sa.Integer, nullable=False),
    sa.Column("n_evals", sa.Integer, nullable=False),
    sa.Column("n_new", sa.Integer, nullable=False),
    sa.Column("n_feasible", sa.Integer, nullable=False),
    sa.Column("hypervolume", sa.Double),
    sa.Column("recorded_at", sa.DateTime, nullable=False),
)

pareto = sa.Table(
    "pareto",
    metadata,
    sa.Column("run_id", sa.Text, nullable=False),
    sa.Column("design_id", sa.BigInteger, nullable=False),
)

selections = sa.Table(
    "selections",
    metadata,
    sa.Column("run_id", sa.Text, nullable=False),
    sa.Column("rule", sa.Text, nullable=False),
    sa.Column("design_id", sa.BigInteger, nullable=False),
    sa.Column("rank", sa.Integer, nullable=False),
)

pick_evaluations = sa.Table(
    "pick_evaluations",
    metadata,
    sa.Column("run_id", sa.Text, nullable=False),  # the analysis run that evaluated it
    sa.Column("analysis", sa.Text, nullable=False),  # robustness | verification
    sa.Column("source_run_id", sa.Text, nullable=False),  # the study whose pick it is
    sa.Column("pick_design_id", sa.BigInteger, nullable=False),
    sa.Column("design_id", sa.BigInteger, nullable=False),  # the evaluation (a designs row)
    sa.Column("case_label", sa.Text, nullable=False),
    sa.Column("case_json", sa.Text, nullable=False),
)

sensitivity_indices = sa.Table(
    "sensitivity_indices",
    metadata,
    sa.Column("run_id", sa.Text, nullable=False),
    sa.Column("method", sa.Text, nullable=False),  # sobol | morris
    sa.Column("metric", sa.Text, nullable=False),  # the wide key, e.g. nedc.energy_wh_per_km
    sa.Column("parameter", sa.Text, nullable=False),
    sa.Column("parameter_2", sa.Text),  # the second parameter of a second-order index
    sa.Column("statistic", sa.Text, nullable=False),  # S1, ST, S2 | mu, mu_star, sigma
    sa.Column("value", sa.Double),
    sa.Column("conf", sa.Double),  # half-width of the confidence interval (NULL: none)
    sa.Column("conf_level", sa.Double),
)

#: version -> the tables a database of that version lacks; created when it is opened for writing
MIGRATIONS = {1: (pick_evaluations, sensitivity_indices)}

# PostgreSQL plans the view's join with these; DuckDB's zone maps do without (ART indexes would
# only slow its bulk inserts).
for _table, _cols in ((designs, ("run_id",)), (metrics, ("design_id",)), (traces, ("design_id",)),
                      (pick_evaluations, ("source_run_id",))):
    sa.Index(f"ix_{_table.name}_{'_'.join(_cols)}", *(_table.c[c] for c in _cols)).ddl_if(
        dialect="postgresql"
    )

VIEW_NAME = "design_metrics"


def view_column(scenario: str, metric: str) -> str:
    """Name of the design_metrics column holding `metric` on `scenario`."""
    return f"{scenario}_{metric}"


def design_metrics_view_sql() -> str:
    """CREATE VIEW statement pivoting metrics into one column per contract pair (portable SQL)."""
    pivots = ",\n    ".join(
        f"MAX(CASE WHEN scenario = '{s}' AND metric = '{m}' THEN value END) AS {view_column(s, m)}"
        for s, m in CONTRACT_PAIRS
    )
    design_cols = ", ".join(f"d.{c.name}" for c in designs.columns)
    metric_cols = ", ".join(f"p.{view_column(s, m)}" for s, m in CONTRACT_PAIRS)
    return (
        f"CREATE VIEW {VIEW_NAME} AS\nSELECT {design_cols},\n  {metric_cols}\nFROM designs d\n"
        f"LEFT JOIN (\n  SELECT design_id,\n    {pivots}\n  FROM metrics GROUP BY design_id\n) p "
        "ON p.design_id = d.design_id"
    )
