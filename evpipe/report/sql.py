"""The SQL behind every report table, written out in full so a reader can rerun it.

Queries are plain, portable SQL (DuckDB and PostgreSQL) with the run_id inlined as a literal, so
the text shown in the report is exactly the text that produced the table.
"""

from __future__ import annotations

from collections.abc import Sequence

from evpipe.contract import ALIASES
from evpipe.report.labels import unit

DESIGN_COLUMNS = (*ALIASES, "battery_mass_kg", "constraint_violation")
DOUBLE = "DOUBLE PRECISION"


def literal(text: str) -> str:
    """A SQL string literal."""
    return "'" + str(text).replace("'", "''") + "'"


def ident(name: str) -> str:
    """A quoted SQL identifier (column aliases such as "max_speed.soc_end")."""
    return '"' + str(name).replace('"', '""') + '"'


def json_number(dialect: str, key: str) -> str:
    """Numeric value of `key` in designs.params_json."""
    if dialect == "postgresql":
        return f"CAST(d.params_json::json ->> {literal(key)} AS {DOUBLE})"
    path = literal('$."' + key + '"')
    return f"CAST(json_extract_string(d.params_json, {path}) AS {DOUBLE})"


def is_metric(key: str, variables: Sequence[str]) -> bool:
    """Whether `key` is a `<scenario>.<metric>` (not a designs column or a varied parameter)."""
    return key not in DESIGN_COLUMNS and key not in variables


def value_expr(key: str, variables: Sequence[str], dialect: str) -> str:
    """Expression for a wide key over `designs d` LEFT JOIN `metrics m` (metrics aggregated)."""
    if key in DESIGN_COLUMNS:
        return f"d.{key}"
    if key in variables:
        return json_number(dialect, key)
    scenario, _, metric = key.partition(".")
    return (
        f"MAX(CASE WHEN m.scenario = {literal(scenario)} AND m.metric = {literal(metric)} "
        "THEN m.value END)"
    )


def run_sql(run_id: str) -> str:
    return (
        "SELECT run_id, experiment, mode, status, seed, started_at, finished_at, "
        "evpipe_version, git_commit, hostname, overrides\n"
        f"FROM runs WHERE run_id = {literal(run_id)}"
    )


def counts_sql(run_id: str) -> str:
    rid = literal(run_id)
    return (
        "SELECT COUNT(*) AS designs,\n"
        "  SUM(CASE WHEN status = 'ok' THEN 1 ELSE 0 END) AS ok,\n"
        "  SUM(CASE WHEN status = 'failed' THEN 1 ELSE 0 END) AS failed,\n"
        "  SUM(CASE WHEN feasible THEN 1 ELSE 0 END) AS feasible,\n"
        "  SUM(CASE WHEN cached_from IS NOT NULL THEN 1 ELSE 0 END) AS cached,\n"
        f"  (SELECT COUNT(*) FROM pareto WHERE run_id = {rid}) AS pareto\n"
        f"FROM designs WHERE run_id = {rid}"
    )


def pareto_ids_sql(run_id: str) -> str:
    return f"SELECT design_id FROM pareto WHERE run_id = {literal(run_id)}"


def in_set(run_id: str, computed_ids: Sequence[int] | None) -> str:
    """The design_id set of the front: the stored Pareto rows or an explicit computed list."""
    if computed_ids is None:
        return f"({pareto_ids_sql(run_id)})"
    return "(" + (", ".join(str(int(i)) for i in computed_ids) or "NULL") + ")"


def ranges_sql(run_id, keys, variables, dialect, computed_ids=None) -> str:
    """Table-2-like ranges: min and max of each key over the front, then its size."""
    front = in_set(run_id, computed_ids)
    parts = []
    for i, key in enumerate(keys, start=1):
        head = f"SELECT {i} AS ord, {literal(key)} AS quantity, {literal(unit(key))} AS unit"
        if is_metric(key, variables):
            scenario, metric = key.split(".", 1)
            parts.append(
                f"{head}, MIN(m.value) AS minimum, MAX(m.value) AS maximum\n"
                f"  FROM metrics m WHERE m.design_id IN {front}\n"
                f"  AND m.scenario = {literal(scenario)} AND m.metric = {literal(metric)}"
            )
        else:
            expr = value_expr(key, variables, dialect)
            parts.append(
                f"{head}, CAST(MIN({expr}) AS {DOUBLE}) AS minimum, "
                f"CAST(MAX({expr}) AS {DOUBLE}) AS maximum\n"
                f"  FROM designs d WHERE d.design_id IN {front}"
            )
    parts.append(
        f"SELECT {len(keys) + 1} AS ord, 'number of solutions' AS quantity, '' AS unit, "
        f"CAST(COUNT(*) AS {DOUBLE}) AS minimum, CAST(COUNT(*) AS {DOUBLE}) AS maximum\n"
        f"  FROM designs d WHERE d.design_id IN {front}"
    )
    body = "\nUNION ALL\n".join(parts)
    return f"SELECT quantity, unit, minimum, maximum FROM (\n{body}\n) t ORDER BY ord"


def _margin(expr: str, low: float | None, high: float | None) -> str:
    """Distance inside the bounds (negative = violated), in the constraint's units."""
    inside = [f"{expr} - ({low!r})"] if low is not None else []
    inside += [f"({high!r}) - {expr}"] if high is not None else []
    return inside[0] if len(inside) == 1 else f"LEAST({', '.join(inside)})"


def reached_name(test: str, speed_kmh: float) -> str:
    """Column that says whether a design reached a test's reference speed."""
    return f"reached {test} {speed_kmh:g} km/h"


def _reached(test: str, speed_kmh: float, tolerance_kmh: float) -> str:
    """'yes' / 'no': the test's top speed within `tolerance_kmh` of its reference speed."""
    top = value_expr(f"{test}.max_speed_kmh", (), "")
    return (f"CASE WHEN {top} IS NULL THEN NULL WHEN {top} < {speed_kmh - tolerance_kmh!r} "
            f"THEN 'no' ELSE 'yes' END AS {ident(reached_name(test, speed_kmh))}")


def _design_rows_columns(variables, objectives, constraints, dialect: str,
                         references=(), tolerance_kmh: float = 0.0) -> list[str]:
    """SELECT list: design vector, objectives, whether each reference speed was reached, then
    a margin per constraint."""
    cols = ["d.design_id"]
    cols += [f"{value_expr(v, variables, dialect)} AS {ident(v)}" for v in variables]
    shown = set(variables)
    for key in objectives:
        if key not in shown:
            cols.append(f"{value_expr(key, variables, dialect)} AS {ident(key)}")
            shown.add(key)
    cols += [_reached(test, speed, tolerance_kmh) for test, speed in references]
    for key, low, high in constraints:
        expr = value_expr(key, variables, dialect)
        cols.append(f"{_margin(expr, low, high)} AS {ident('margin ' + key)}")
    return cols


_GROUP = "d.design_id, d.ns, d.np, d.emf, d.rg, d.params_json, d.battery_mass_kg"


def selections_sql(run_id, rules, variables, objectives, constraints, dialect, references=(),
                   tolerance_kmh: float = 0.0) -> str:
    """Each selection with its design vector, objectives, reference speeds reached and
    constraint margins."""
    order = " ".join(f"WHEN {literal(r)} THEN {i}" for i, r in enumerate(rules, start=1))
    rule_order = f"CASE s.rule {order} ELSE {len(rules) + 1} END" if rules else "1"
    cols = _design_rows_columns(variables, objectives, constraints, dialect, references,
                                tolerance_kmh)
    return (
        "SELECT s.rule, s.rank, " + ",\n  ".join(cols) + "\n"
        "FROM selections s JOIN designs d ON d.design_id = s.design_id\n"
        "LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"WHERE s.run_id = {literal(run_id)}\n"
        f"GROUP BY s.rule, s.rank, {_GROUP}\n"
        f"ORDER BY {rule_order}, s.rule, s.rank"
    )


def group_keys(bins, variables, dialect: str) -> list[str]:
    """Expressions equal for near-duplicate designs: integer variables as they are, each real
    variable binned to 1 % of its range (`bins`: (name, low, high, is_integer))."""
    keys = []
    for name, low, high, integer in bins:
        expr = value_expr(name, variables, dialect)
        keys.append(expr if integer else
                    f"ROUND(CAST(({expr} - ({low!r})) * {100.0 / (high - low)!r} AS {DOUBLE}))")
    return keys


def front_sql(run_id, variables, objectives, constraints, dialect, computed_ids=None,
              references=(), tolerance_kmh: float = 0.0, bins=()) -> str:
    """The Pareto set with near-duplicates grouped (`group_keys`): one row per group, its first
    design, and `group_size`; ordered by the first objective then design_id."""
    cols = _design_rows_columns(variables, objectives, constraints, dialect, references,
                                tolerance_kmh)
    first = ident(objectives[0]) if objectives and objectives[0] not in variables else '"ns"'
    partition = ", ".join(group_keys(bins, variables, dialect)) or "d.design_id"
    names = [c.rsplit(" AS ", 1)[-1] for c in cols]
    return (
        "SELECT " + ", ".join(["t.design_id", "t.group_size", *[f"t.{n}" for n in names[1:]]])
        + "\nFROM (\n  SELECT " + ",\n    ".join(cols) + ",\n"
        f"    COUNT(*) OVER (PARTITION BY {partition}) AS group_size,\n"
        f"    ROW_NUMBER() OVER (PARTITION BY {partition} ORDER BY d.design_id) AS member\n"
        "  FROM designs d LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"  WHERE d.design_id IN {in_set(run_id, computed_ids)}\n"
        f"  GROUP BY {_GROUP}\n"
        ") t WHERE t.member = 1\n"
        f"ORDER BY t.{first}, t.design_id"
    )


def generations_sql(run_id: str) -> str:
    return (
        "SELECT generation, n_evals, n_new, n_feasible, hypervolume,\n"
        f"  CAST(n_feasible AS {DOUBLE}) / NULLIF(n_evals, 0) AS feasible_share\n"
        f"FROM generations WHERE run_id = {literal(run_id)} ORDER BY generation"
    )
