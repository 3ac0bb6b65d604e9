"""One page comparing studies: the jobs of a multirun sweep (`python -m evpipe.report
sweep=<dir|latest>`) or any runs (`python -m evpipe.report compare=<run_id>,<run_id>,...`).

The jobs of a sweep are the runs sharing `runs.sweep_dir` (Hydra's sweep folder, recorded by
every job). The page shows each run's differing overrides and design counts, their Pareto fronts
overlaid, the ranges over each front (like the paper's Table 2, one column per run) and every
rule's pick per run; each table with the SQL that produced it. It is written to
`<out>/sweeps/<sweep folder's parent>_<sweep folder>/` or `<out>/compare/<run_id>_<run_id>.../`
(index.html, report.md, fronts.png/svg).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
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


@dataclass(frozen=True)
class RunSet:
    """The runs a page compares: a condition on `runs r`, a title and the page's folder."""

    where: str
    title: str
    folder: Path

    @classmethod
    def sweep(cls, sweep_dir: str) -> RunSet:
        return cls(f"r.sweep_dir = {sql.literal(sweep_dir)}", f"evpipe sweep report: {sweep_dir}",
                   Path("sweeps") / "_".join(Path(sweep_dir).parts[-2:]))

    @classmethod
    def runs(cls, run_ids: list[str]) -> RunSet:
        ids = ", ".join(sql.literal(r) for r in run_ids)
        return cls(f"r.run_id IN ({ids})", f"evpipe comparison: {', '.join(run_ids)}",
                   Path("compare") / "_".join(run_ids))


def resolve_runs(store: Store, text: str) -> list[str]:
    """The run_ids of `compare=A,B,...` (each must be stored; at least two, no repeats)."""
    run_ids = [r.strip() for r in text.split(",") if r.strip()]
    if len(run_ids) < 2 or len(set(run_ids)) != len(run_ids):
        raise StoreError(f"compare={text}: give two or more distinct run_ids, comma-separated")
    for run_id in run_ids:
        store.run(run_id)  # StoreError for an unknown one
    return run_ids


def jobs_sql(where: str) -> str:
    """Each run of the set with its overrides and design counts."""
    return (
        "SELECT r.job_num, r.run_id, r.experiment, r.status, r.overrides,\n"
        "  COUNT(d.design_id) AS designs,\n"
        "  SUM(CASE WHEN d.status = 'failed' THEN 1 ELSE 0 END) AS failed,\n"
        "  SUM(CASE WHEN d.feasible THEN 1 ELSE 0 END) AS feasible,\n"
        "  SUM(CASE WHEN d.cached_from IS NOT NULL THEN 1 ELSE 0 END) AS cached,\n"
        "  (SELECT COUNT(*) FROM pareto p WHERE p.run_id = r.run_id) AS pareto,\n"
        "  (SELECT COUNT(DISTINCT s.rule) FROM selections s WHERE s.run_id = r.run_id) AS picked\n"
        "FROM runs r LEFT JOIN designs d ON d.run_id = r.run_id\n"
        f"WHERE {where}\n"
        "GROUP BY r.job_num, r.run_id, r.experiment, r.status, r.overrides, r.started_at\n"
        "ORDER BY r.job_num, r.started_at"
    )


def ranges_sql(where: str, keys, variables, dialect: str) -> str:
    """Per run: size of the stored Pareto set and min / max of each key over it."""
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
        f"WHERE {where}\n"
        "GROUP BY r.job_num, r.run_id, r.started_at\nORDER BY r.job_num, r.started_at, r.run_id"
    )


def selections_sql(where: str, rules, keys, variables, dialect: str) -> str:
    """Every rule's first pick in every run: design vector and objectives."""
    cols = ["s.rule", "r.job_num", "s.run_id", "d.design_id"]
    cols += [f"{sql.value_expr(k, variables, dialect)} AS {sql.ident(k)}" for k in keys]
    order = " ".join(f"WHEN {sql.literal(r)} THEN {i}" for i, r in enumerate(rules, start=1))
    rule_order = f"CASE s.rule {order} ELSE {len(rules) + 1} END" if rules else "1"
    return (
        "SELECT " + ",\n  ".join(cols) + "\n"
        "FROM selections s JOIN runs r ON r.run_id = s.run_id\n"
        "JOIN designs d ON d.design_id = s.design_id\n"
        "LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"WHERE {where} AND s.rank = 1\n"
        "GROUP BY s.rule, r.job_num, r.started_at, s.run_id, d.design_id, d.ns, d.np, d.emf, "
        "d.rg, d.params_json, d.battery_mass_kg, d.constraint_violation\n"
        f"ORDER BY {rule_order}, s.rule, r.job_num, r.started_at, s.run_id"
    )


def swept(overrides: pd.Series) -> pd.DataFrame:
    """One column per override key whose value differs between jobs (missing: blank)."""
    parsed = [dict(o.partition("=")[::2] for o in json.loads(text)) for text in overrides]
    keys = list(dict.fromkeys(k for p in parsed for k in p))
    varying = [k for k in keys if len({p.get(k) for p in parsed}) > 1]
    return pd.DataFrame([[p.get(k) for k in varying] for p in parsed], columns=varying,
                        index=overrides.index)


def job_labels(jobs: pd.DataFrame) -> dict[str, str]:
    """run_id -> `job N` (with the run_id when a job number repeats), or `<experiment> <run_id>`
    for a run outside a sweep."""
    repeated = jobs["job_num"].duplicated(keep=False)
    return {rid: f"{exp} {rid}" if pd.isna(n) else f"job {n}" + (f" ({rid})" if rep else "")
            for rid, exp, n, rep in zip(jobs["run_id"], jobs["experiment"], jobs["job_num"],
                                        repeated, strict=True)}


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


def load_jobs(store: Store, runs: RunSet) -> pd.DataFrame:
    """The set's runs (job_num, then start order) with their config and `jobs_sql`'s counts."""
    jobs = store.read_sql(jobs_sql(runs.where))
    configs = store.read_sql(
        f"SELECT r.run_id, r.config_yaml FROM runs r WHERE {runs.where}"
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
    intro = (f"{{n}} job(s) of the multirun in {sweep_dir}, read from {store.db.label}. "
             "Swept overrides are those that differ between the jobs' runs.overrides. Each "
             "job's own report: evpipe-report run=<run_id>.")
    return write_comparison(store, RunSet.sweep(sweep_dir), intro, out_root, out_dir, svg)


def write_compare_report(store: Store, run_ids: list[str], out_root: Path | str = "reports",
                         out_dir: Path | str | None = None, svg: bool = False) -> Path:
    """Write the page comparing the given runs side by side into <out_root>/compare/<run_ids>/
    (or `out_dir`); returns index.html's path."""
    intro = (f"{{n}} runs side by side, read from {store.db.label}. The overrides shown are "
             "those that differ between the runs' runs.overrides. Each run's own report: "
             "evpipe-report run=<run_id>.")
    return write_comparison(store, RunSet.runs(run_ids), intro, out_root, out_dir, svg)


def write_comparison(store: Store, runs: RunSet, intro: str, out_root: Path | str,
                     out_dir: Path | str | None, svg: bool) -> Path:
    """Write the comparison page of a set of runs (`intro` with {n}: the number of runs)."""
    jobs = load_jobs(store, runs)
    labels = job_labels(jobs)
    keys = _common_objectives(jobs["cfg"])
    loaded = {rid: load_wide(store, rid) for rid in jobs["run_id"]}
    variables = list(dict.fromkeys(v for _, names in loaded.values() for v in names))
    rules = list(dict.fromkeys(r for cfg in jobs["cfg"] for r in declared_rules(cfg)))
    shown = list(dict.fromkeys([*variables, *keys]))
    limits = [k for cfg in jobs["cfg"] for k, _, _ in constraints_of(cfg)]
    ranged = list(dict.fromkeys([*shown, *limits]))
    spec = (variables, store.db.dialect)
    ranges = ranges_sql(runs.where, ranged, *spec)
    picks_sql = selections_sql(runs.where, rules, shown, *spec)
    picks = store.read_sql(picks_sql)
    picks.insert(1, "job", [labels[r] for r in picks["run_id"]])
    fronts = _fronts(store, jobs, {rid: w for rid, (w, _) in loaded.items()}, labels, keys)

    out = Path(out_dir) if out_dir else Path(out_root) / runs.folder
    out.mkdir(parents=True, exist_ok=True)
    blocks = [
        Heading(1, runs.title),
        Para(intro.format(n=len(jobs))),
        Heading(2, "Jobs", "jobs"),
        Table("table-jobs", "Jobs: swept overrides (parsed from runs.overrides) and designs "
              "evaluated", jobs_sql(runs.where), _jobs_frame(jobs, labels)),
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
    (out / "index.html").write_text(html(runs.title, blocks), encoding="utf-8")
    log.info("comparison written to %s", out / "index.html")
    return out / "index.html"
