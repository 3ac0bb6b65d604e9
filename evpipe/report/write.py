"""`write_report(store, run_id)`: the run's report from the database alone."""

from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd
from omegaconf import OmegaConf

from evpipe.analysis import report as analysis_report
from evpipe.decision import DecisionError, select
from evpipe.heap import frozen
from evpipe.report import figures, sql
from evpipe.report.data import REFERENCE_TOLERANCE_KMH, RunData, Table, load
from evpipe.report.document import Code, FigureRef, Heading, Para, html, markdown
from evpipe.report.labels import rule_colours
from evpipe.report.render import Job, draw_all

log = logging.getLogger(__name__)
OUTPUTS = ("index.html", "report.md", "*.png", "*.svg")


def report_dir(out_root: Path | str, experiment: str, run_id: str) -> Path:
    """Where a run's report goes: <out_root>/<experiment>/<run_id>."""
    return Path(out_root) / experiment / run_id


def _labels(selections: pd.DataFrame) -> list[str]:
    """`rule` for a rule's first pick, `rule #k` for its k-th."""
    pairs = zip(selections["rule"], selections["rank"], strict=True)
    return [r if k == 1 else f"{r} #{k}" for r, k in pairs]


def _picks(data: RunData) -> tuple[pd.DataFrame, dict[str, str]]:
    """Selections labelled as in `_labels`, and a colour per label (that of its rule)."""
    sel = data.selections.copy()
    base = rule_colours(data.rules)
    sel["rule"] = _labels(sel)
    colours = {lab: base[r] for lab, r in zip(sel["rule"], data.selections["rule"], strict=True)}
    return sel, colours


def tables(store, data: RunData) -> dict[str, Table]:
    """Every report table, each produced by the SQL it shows."""
    rid, dialect = data.run["run_id"], store.db.dialect
    objectives = [o.key for o in data.objectives]
    keys = list(dict.fromkeys([*data.variables, *objectives, *(c[0] for c in data.constraints)]))
    spec = (data.variables, objectives, data.constraints, dialect)
    speeds = {"references": data.references, "tolerance_kmh": REFERENCE_TOLERANCE_KMH}
    queries = {
        "run": ("Run record", sql.run_sql(rid)),
        "counts": ("Designs evaluated", sql.counts_sql(rid)),
        "ranges": ("Ranges over the Pareto set (like the paper's Table 2)",
                   sql.ranges_sql(rid, keys, data.variables, dialect, data.computed_ids)),
        "selections": ("Selections: design vector, objectives, reference speeds reached and "
                       "constraint margins (margin < 0: violated)",
                       sql.selections_sql(rid, data.rules, *spec, **speeds)),
        "front": ("The Pareto set, near-duplicates grouped (same integer variables, real "
                  "variables in the same 1 % of their range): one row per group, its first "
                  "design and the group's size",
                  sql.front_sql(rid, *spec, computed_ids=data.computed_ids, bins=data.bins,
                                **speeds)),
    }
    if not data.generations.empty:
        queries["generations"] = ("Generations", sql.generations_sql(rid))
    return {k: Table(f"table-{k}", t, q, store.read_sql(q), vertical=k == "run")
            for k, (t, q) in queries.items()}


def _unpicked(data: RunData) -> list[str]:
    """Why each declared rule has no stored selection (rerunning the pure rules on the front)."""
    missing = [r for r in data.rules if r not in set(data.selections["rule"])]
    if not missing:
        return []
    try:
        rows = select(data.cfg, data.front, data.objectives)
    except DecisionError as exc:
        return [f"decision rule {r!r}: {exc}" for r in missing]
    messages = rows.drop_duplicates("rule").set_index("rule")["message"]
    return [messages.get(r) or f"decision rule {r!r}: no selection stored" for r in missing]


def _misses(frame: pd.DataFrame, test: str) -> pd.Series:
    return frame["below_reference"].map(lambda tests: test in tests.split(", "))


def _reference_notes(data: RunData) -> list[str]:
    """How many Pareto designs and picks did not reach a test's reference speed."""
    notes = []
    front, picked = data.front, data.wide[data.wide["design_id"].isin(data.selections["design_id"])]
    for test, speed in data.references:
        short = _misses(front, test)
        if not short.any():
            continue
        ids = sorted(int(i) for i in picked.loc[_misses(picked, test), "design_id"])
        notes.append(
            f"{int(short.sum())} of {len(front)} Pareto designs do not reach {speed:g} km/h in "
            f"the {test} test (top speed more than {REFERENCE_TOLERANCE_KMH:g} km/h below it; "
            f"column '{sql.reached_name(test, speed)}', marked in the figures): what they save "
            "in that test partly comes from driving slower. "
            + (f"Picks among them: design {', '.join(map(str, ids))}." if ids else
               "No pick is among them."))
    return notes


def _figures(data: RunData) -> tuple[dict[str, FigureRef], list[Job]]:
    """References by name to every figure the data allows, and the jobs that draw them."""
    picks, colours = _picks(data)
    keys = [o.key for o in data.objectives]
    refs, jobs = {}, []

    def add(name: str, make, args: tuple, caption: str) -> None:
        jobs.append((name, make, args))
        refs[name] = FigureRef(name, caption)

    if (data.wide["status"] == "ok").any() and len(keys) > 1:
        add("front_matrix", figures.scatter_matrix, (data.wide, keys, picks, colours),
            "Objectives of every design: infeasible, feasible and Pareto; picks ringed per rule; "
            "diagonal: histogram of each objective over the Pareto set")
        add("fronts_2d", figures.fronts_2d, (data.wide, keys, picks, colours),
            "2-D Pareto fronts in objective pairs (as the paper's Fig. 18), picks numbered")
    if not data.front.empty:
        columns = list(dict.fromkeys([*data.variables, *keys]))
        add("parallel", figures.parallel,
            (data.front.reset_index(drop=True), columns, picks, colours),
            "Parallel coordinates of variables and objectives over the Pareto set")
    if not data.generations.empty:
        add("convergence", figures.convergence, (data.generations,),
            "Convergence: hypervolume and feasible share per generation")
    return refs, jobs


def _trace_figures(data: RunData) -> tuple[list[FigureRef], list[Job]]:
    """One figure with the time series of every selected design that has stored traces,
    numbered as in the 2-D fronts: its reference and the job that draws it."""
    picks, colours = _picks(data)
    points = figures.pick_points(data.wide, picks)
    wide = data.wide.set_index("design_id")
    picked = []
    for row in figures.pick_numbers(points).itertuples():
        if row.design_id not in data.traces:
            continue
        vector = " ".join(f"{v}={wide.loc[row.design_id, v]:.3g}" for v in data.variables)
        colour = colours[row.rules.split(", ")[0]]
        picked.append((f"{row.number}  design {row.design_id} ({row.rules}) {vector}", colour,
                       data.traces[row.design_id]))
    if not picked:
        return [], []
    caption = ("Time series of the selected designs (reference and actual speed, SoC, motor "
               "torque, battery power per scenario), numbered as in the 2-D fronts")
    return [FigureRef("traces", caption)], [("traces", figures.traces, (picked,))]


def _blocks(data: RunData, tabs: dict[str, Table], figs: dict, trace_figs: list,
            analyses: list) -> list:
    run = data.run
    front_figs = [figs[n] for n in ("front_matrix", "fronts_2d", "parallel") if n in figs]
    front = ("stored by the optimiser" if data.front_stored else
             "computed here as the non-dominated feasible designs (the run stored no Pareto set)")
    blocks = [
        Heading(1, f"evpipe report: {run['experiment']} / {run['run_id']}"),
        Para(f"Mode {run['mode']}, status {run['status']}, seed {run['seed']}, evpipe "
             f"{run['evpipe_version']}. The Pareto set is {front}. Objectives: "
             + ", ".join(f"{o.sense} {o.key}" for o in data.objectives) + "."),
        Heading(2, "Run", "run"), tabs["run"], tabs["counts"],
        Heading(2, "Pareto front", "front"), *[Para(n) for n in _reference_notes(data)],
        *front_figs, tabs["ranges"],
        Heading(2, "Selections", "selections"), tabs["selections"],
        *[Para(note) for note in _unpicked(data)],
        Heading(2, "Traces of the selected designs", "traces"),
        *(trace_figs or [Para("No traces stored for the selections of this run.")]),
    ]
    if "generations" in tabs:
        blocks += [Heading(2, "Convergence", "convergence"), figs["convergence"],
                   tabs["generations"]]
    blocks += [
        *analyses,
        Heading(2, "Pareto set", "pareto-set"), tabs["front"],
        Heading(2, "Configuration", "config"),
        Code(OmegaConf.to_yaml(data.cfg), "yaml", "Full resolved configuration of the run"),
    ]
    return blocks


def write_report(store, run_id: str, out_root: Path | str = "reports",
                 out_dir: Path | str | None = None, svg: bool = False) -> Path:
    """Write <out_root>/<experiment>/<run_id>/, or `out_dir` when given (index.html, report.md,
    figures as PNG, and SVG with `svg`) from the database alone; returns index.html's path. A
    sensitivity run gets its own page; a robustness or verification run is shown in its study's
    report."""
    if store.run(run_id)["mode"] == "sensitivity":
        return analysis_report.write_sensitivity_report(store, run_id, out_root, out_dir, svg)
    with frozen():
        return _write(store, analysis_report.shown_run(store, run_id), out_root, out_dir, svg)


def _write(store, run_id: str, out_root: Path | str, out_dir: Path | str | None,
           svg: bool) -> Path:
    """`write_report` of a study's run."""
    with store.session():  # every read in one open of the database
        data = load(store, run_id)
        tabs = tables(store, data)
        analyses, analysis_jobs = analysis_report.study_sections(store, run_id)
    out = Path(out_dir) if out_dir else report_dir(out_root, data.run["experiment"], run_id)
    out.mkdir(parents=True, exist_ok=True)
    for pattern in OUTPUTS:
        for old in out.glob(pattern):
            old.unlink()
    figs, jobs = _figures(data)
    trace_figs, trace_jobs = _trace_figures(data)
    draw_all(out, jobs + trace_jobs + analysis_jobs, svg)  # a forked helper draws some of them
    for ref in [*figs.values(), *trace_figs, *(b for b in analyses if isinstance(b, FigureRef))]:
        ref.svg = svg
    blocks = _blocks(data, tabs, figs, trace_figs, analyses)
    title = f"evpipe report {data.run['experiment']} {run_id}"
    (out / "report.md").write_text(markdown(blocks), encoding="utf-8")
    (out / "index.html").write_text(html(title, blocks), encoding="utf-8")
    log.info("report written to %s", out / "index.html")
    return out / "index.html"
