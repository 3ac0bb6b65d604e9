"""`python -m evpipe.report sweep=<dir|latest>`: one page comparing the jobs of a multirun sweep.

The jobs of a sweep are the runs sharing `runs.sweep_dir` (Hydra's sweep folder, recorded by
every job). The page shows each job's swept overrides and design counts, their Pareto fronts
overlaid, the ranges over each front (like the paper's Table 2, one column per job) and every
rule's pick per job; each table with the SQL that produced it. It is written to
`<out>/sweeps/<sweep folder's parent>_<sweep folder>/{index.html, report.md, fronts.png/svg}`.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import matplotlib
import pandas as pd
from omegaconf import OmegaConf

from evpipe.db import Store, StoreError
from evpipe.decision import declared_rules
from evpipe.report import figures, sql
from evpipe.report.data import Table, constraints_of, load_wide, mark_front, objectives_of
from evpipe.report.document import FigureRef, Heading, Para, html, markdown
from evpipe.report.labels import fmt, label, unit

log = logging.getLogger(__name__)
JOB_COLOURS = matplotlib.colormaps["tab10"].colors


def resolve_sweep(store: Store, sweep: str, name: str | None = None) -> str:
    """The recorded sweep_dir for `sweep` (a folder, or `latest`: the newest sweep, of `name`)."""
    if sweep == "latest":
        query = "SELECT sweep_dir FROM runs WHERE sweep_dir IS NOT NULL"
        params = {}
        if name:
            query += " AND experiment = :name"
            params["name"] = name
        found = store.read_sql(query + " ORDER BY started_at DESC LIMIT 1", params)
        if found.empty:
            raise StoreError("no multirun sweep in the database"
                             + (f" for experiment {name!r}" if name else ""))
        return str(found["sweep_dir"].iloc[0])
    path = str(Path(sweep).expanduser().resolve())
    if store.read_sql("SELECT run_id FROM runs WHERE sweep_dir = :d", {"d": path}).empty:
        raise StoreError(f"sweep={sweep}: no runs recorded with sweep_dir {path} "
                         "(give the multirun folder, or sweep=latest)")
    return path


def jobs_sql(sweep_dir: str) -> str:
    """Each job of the sweep with its overrides and design counts."""
    return (
        "SELECT r.job_num, r.run_id, r.experiment, r.status, r.overrides,\n"
        "  COUNT(d.design_id) AS designs,\n"
        "  SUM(CASE WHEN d.status = 'failed' THEN 1 ELSE 0 END) AS failed,\n"
        "  SUM(CASE WHEN d.feasible THEN 1 ELSE 0 END) AS feasible,\n"
        "  SUM(CASE WHEN d.cached_from IS NOT NULL THEN 1 ELSE 0 END) AS cached,\n"
        "  (SELECT COUNT(*) FROM pareto p WHERE p.run_id = r.run_id) AS pareto,\n"
        "  (SELECT COUNT(DISTINCT s.rule) FROM selections s WHERE s.run_id = r.run_id) AS picked\n"
        "FROM runs r LEFT JOIN designs d ON d.run_id = r.run_id\n"
        f"WHERE r.sweep_dir = {sql.literal(sweep_dir)}\n"
        "GROUP BY r.job_num, r.run_id, r.experiment, r.status, r.overrides, r.started_at\n"
        "ORDER BY r.job_num, r.started_at"
    )


def ranges_sql(sweep_dir: str, keys, variables, dialect: str) -> str:
    """Per job: size of the stored Pareto set and min / max of each key over it."""
    cols = ["r.job_num", "r.run_id", 'COUNT(DISTINCT d.design_id) AS "number of solutions"']
    for key in keys:
        expr = sql.value_expr(key, variables, dialect)
        if sql.is_metric(key, variables):  # the value per metrics row, not value_expr's MAX
            scenario, _, metric = key.partition(".")
            expr = (f"CASE WHEN m.scenario = {sql.literal(scenario)} AND m.metric = "
                    f"{sql.literal(metric)} THEN m.value END")
        for agg in ("MIN", "MAX"):
            cols.append(f"CAST({agg}({expr}) AS {sql.DOUBLE}) AS {sql.ident(f'{agg} {key}')}")
    return (
        "SELECT " + ",\n  ".join(cols) + "\n"
        "FROM runs r JOIN pareto p ON p.run_id = r.run_id\n"
        "JOIN designs d ON d.design_id = p.design_id\n"
        "LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"WHERE r.sweep_dir = {sql.literal(sweep_dir)}\n"
        "GROUP BY r.job_num, r.run_id\nORDER BY r.job_num, r.run_id"
    )


def selections_sql(sweep_dir: str, rules, keys, variables, dialect: str) -> str:
    """Every rule's first pick in every job: design vector and objectives."""
    cols = ["s.rule", "r.job_num", "s.run_id", "d.design_id"]
    cols += [f"{sql.value_expr(k, variables, dialect)} AS {sql.ident(k)}" for k in keys]
    order = " ".join(f"WHEN {sql.literal(r)} THEN {i}" for i, r in enumerate(rules, start=1))
    rule_order = f"CASE s.rule {order} ELSE {len(rules) + 1} END" if rules else "1"
    return (
        "SELECT " + ",\n  ".join(cols) + "\n"
        "FROM selections s JOIN runs r ON r.run_id = s.run_id\n"
        "JOIN designs d ON d.design_id = s.design_id\n"
        "LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"WHERE r.sweep_dir = {sql.literal(sweep_dir)} AND s.rank = 1\n"
        "GROUP BY s.rule, r.job_num, s.run_id, d.design_id, d.ns, d.np, d.emf, d.rg, "
        "d.params_json, d.battery_mass_kg, d.constraint_violation\n"
        f"ORDER BY {rule_order}, s.rule, r.job_num, s.run_id"
    )


def swept(overrides: pd.Series) -> pd.DataFrame:
    """One column per override key whose value differs between jobs (missing: blank)."""
    parsed = [dict(o.partition("=")[::2] for o in json.loads(text)) for text in overrides]
    keys = list(dict.fromkeys(k for p in parsed for k in p))
    varying = [k for k in keys if len({p.get(k) for p in parsed}) > 1]
    return pd.DataFrame([[p.get(k) for k in varying] for p in parsed], columns=varying,
                        index=overrides.index)


def job_labels(jobs: pd.DataFrame) -> dict[str, str]:
    """run_id -> `job N` (with the run_id when a job number repeats)."""
    repeated = jobs["job_num"].duplicated(keep=False)
    return {rid: f"job {n}" + (f" ({rid})" if rep else "")
            for rid, n, rep in zip(jobs["run_id"], jobs["job_num"], repeated, strict=True)}


def _ranges_frame(frame: pd.DataFrame, keys, labels: dict[str, str]) -> pd.DataFrame:
    """The per-job ranges turned to quantity rows and one `min - max` column per job."""
    rows = {"quantity": [*keys, "number of solutions"],
            "unit": [*(unit(k) for k in keys), ""]}
    for _, job in frame.iterrows():
        cells = [_span(job[f"MIN {k}"], job[f"MAX {k}"]) for k in keys]
        rows[labels[job["run_id"]]] = [*cells, fmt(int(job["number of solutions"]))]
    return pd.DataFrame(rows)


def _span(low, high) -> str:
    return fmt(low) if fmt(low) == fmt(high) else f"{fmt(low)} – {fmt(high)}"


def fronts_figure(fronts: dict[str, pd.DataFrame], keys, picks: pd.DataFrame):
    """Each job's Pareto set in its colour on the paper's objective pairs, picks ringed."""
    pairs = figures.paper_pairs(keys)
    with matplotlib.rc_context(figures.STYLE):
        fig = figures.new_figure(5.2 * len(pairs), 4.8)
        axes = fig.subplots(1, len(pairs), squeeze=False)[0]
        for i, (name, front) in enumerate(fronts.items()):
            colour = JOB_COLOURS[i % len(JOB_COLOURS)]
            feasible = front["feasible"].fillna(False).astype(bool)
            chosen = front[front["design_id"].isin(picks["design_id"])]
            for ax, (x, y) in zip(axes, pairs, strict=True):
                ax.scatter(front.loc[feasible, x], front.loc[feasible, y], s=14, color=colour,
                           label=name, linewidths=0)
                if not feasible.all():  # a front without feasible designs: its least infeasible
                    ax.scatter(front.loc[~feasible, x], front.loc[~feasible, y], s=30,
                               marker="x", color=colour, label=f"{name} (infeasible)")
                ax.scatter(chosen[x], chosen[y], s=90, facecolors="none", edgecolors=colour,
                           linewidths=1.4, zorder=3)
                ax.set(xlabel=label(x), ylabel=label(y))
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="outside upper center", ncols=min(len(names), 2))
    return fig


def _fronts(store: Store, jobs: pd.DataFrame, wides: dict, labels: dict[str, str], keys) -> dict:
    """label -> the Pareto set rows (stored, else computed) of every job that has designs."""
    out = {}
    legends = _legends(jobs, labels)
    for rid, cfg in zip(jobs["run_id"], jobs["cfg"], strict=True):
        wide = wides[rid]
        if wide.empty or not set(keys) <= set(wide.columns):
            continue
        wide, _ = mark_front(store, rid, wide, objectives_of(cfg))
        out[legends[rid]] = wide[wide["front"]]
    return out


def _legends(jobs: pd.DataFrame, labels: dict[str, str]) -> dict[str, str]:
    """run_id -> `job N: key=value, ...` of its swept overrides."""
    values = swept(jobs["overrides"])
    return {
        rid: ": ".join(filter(None, [labels[rid], ", ".join(
            f"{k}={v}" for k, v in row.items() if v is not None)]))
        for rid, (_, row) in zip(jobs["run_id"], values.iterrows(), strict=True)
    }


def _common_objectives(cfgs) -> list[str]:
    """Objective keys every job shares, in the first job's order."""
    per_job = [[o.key for o in objectives_of(c)] for c in cfgs]
    return [k for k in per_job[0] if all(k in keys for keys in per_job)]


def load_jobs(store: Store, sweep_dir: str) -> pd.DataFrame:
    """The sweep's runs (job_num order) with their config and the counts of `jobs_sql`."""
    jobs = store.read_sql(jobs_sql(sweep_dir))
    configs = store.read_sql(
        "SELECT run_id, config_yaml FROM runs WHERE sweep_dir = :d", {"d": sweep_dir}
    ).set_index("run_id")["config_yaml"]
    jobs["cfg"] = [OmegaConf.create(configs[rid]) for rid in jobs["run_id"]]
    return jobs


def _jobs_frame(jobs: pd.DataFrame, labels: dict[str, str]) -> pd.DataFrame:
    """The jobs table: label, job_num, the swept overrides as columns, then the counts."""
    head = jobs.drop(columns=["cfg", "overrides"])
    head.insert(0, "job", [labels[r] for r in jobs["run_id"]])
    return pd.concat([head.iloc[:, :2], swept(jobs["overrides"]), head.iloc[:, 2:]], axis=1)


def _front_blocks(fronts: dict, keys, picks: pd.DataFrame, out: Path, svg: bool) -> list:
    """The fronts figure (saved next to the page, PNG and with `svg` SVG), or why there is
    none."""
    for old in out.glob("fronts.*"):
        old.unlink()
    if len(keys) < 2 or not fronts:
        return [Para("No figure: the jobs share fewer than two objectives or have no front.")]
    figures.save(fronts_figure(fronts, keys, picks), out, "fronts", svg)
    return [FigureRef("fronts", "Pareto set of every job on the objective pairs (as the "
                      "paper's Fig. 18); each job's rule picks ringed", svg)]


def write_sweep_report(store: Store, sweep_dir: str, out_root: Path | str = "reports",
                       out_dir: Path | str | None = None, svg: bool = False) -> Path:
    """Write the sweep's comparison page into <out_root>/sweeps/<sweep>/ (or `out_dir`) from the
    database alone; returns index.html's path."""
    jobs = load_jobs(store, sweep_dir)
    labels = job_labels(jobs)
    keys = _common_objectives(jobs["cfg"])
    loaded = {rid: load_wide(store, rid) for rid in jobs["run_id"]}
    variables = list(dict.fromkeys(v for _, names in loaded.values() for v in names))
    rules = list(dict.fromkeys(r for cfg in jobs["cfg"] for r in declared_rules(cfg)))
    shown = list(dict.fromkeys([*variables, *keys]))
    limits = [k for cfg in jobs["cfg"] for k, _, _ in constraints_of(cfg)]
    ranged = list(dict.fromkeys([*shown, *limits]))
    spec = (variables, store.db.dialect)
    ranges = ranges_sql(sweep_dir, ranged, *spec)
    picks_sql = selections_sql(sweep_dir, rules, shown, *spec)
    picks = store.read_sql(picks_sql)
    picks.insert(1, "job", [labels[r] for r in picks["run_id"]])
    fronts = _fronts(store, jobs, {rid: w for rid, (w, _) in loaded.items()}, labels, keys)

    out = Path(out_dir) if out_dir else Path(out_root) / "sweeps" / "_".join(
        Path(sweep_dir).parts[-2:])
    out.mkdir(parents=True, exist_ok=True)
    blocks = [
        Heading(1, f"evpipe sweep report: {sweep_dir}"),
        Para(f"{len(jobs)} job(s) of the multirun in {sweep_dir}, read from {store.db.label}. "
             "Swept overrides are those that differ between the jobs' runs.overrides. Each "
             "job's own report: evpipe-report run=<run_id>."),
        Heading(2, "Jobs", "jobs"),
        Table("table-jobs", "Jobs: swept overrides (parsed from runs.overrides) and designs "
              "evaluated", jobs_sql(sweep_dir), _jobs_frame(jobs, labels)),
        Heading(2, "Pareto fronts", "fronts"),
        *_front_blocks(fronts, keys, picks, out, svg),
        Table("table-ranges", "Ranges over each job's stored Pareto set (like the paper's "
              "Table 2): the query's MIN/MAX columns, one column per job", ranges,
              _ranges_frame(store.read_sql(ranges), ranged, labels)),
        Heading(2, "Selections", "selections"),
        Table("table-selections", "Every decision rule's pick (rank 1) in every job", picks_sql,
              picks),
    ]
    (out / "report.md").write_text(markdown(blocks), encoding="utf-8")
    (out / "index.html").write_text(html(f"evpipe sweep {sweep_dir}", blocks), encoding="utf-8")
    log.info("sweep report written to %s", out / "index.html")
    return out / "index.html"
