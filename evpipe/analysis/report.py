"""The analyses in reports: robustness and verification sections of a study's report, and the
page of a sensitivity run. Everything is read from the results database.

`study_sections(store, run_id)` returns the blocks and figure jobs the study report appends;
`write_sensitivity_report` writes a sensitivity run's own page; `shown_run` maps a robustness or
verification run to the study whose report shows it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from evpipe.analysis import common, robustness, verification
from evpipe.analysis.robustness import NOMINAL
from evpipe.problem import Problem
from evpipe.report import sql
from evpipe.report.data import Table
from evpipe.report.document import Code, FigureRef, Heading, Para, html, markdown
from evpipe.report.figures import STYLE, fixed_margins, new_figure, save
from evpipe.report.labels import RULE_COLOURS, fmt, label, unit

log = logging.getLogger(__name__)
ANALYSIS_MODES = {"robustness": robustness.ANALYSIS, "verify": verification.ANALYSIS}


def shown_run(store, run_id: str) -> str:
    """The run whose report shows `run_id`: its study for a robustness or verification run."""
    if store.run(run_id)["mode"] not in ANALYSIS_MODES:
        return run_id
    return store.analysed_run(run_id) or run_id


# study report sections -------------------------------------------------------------------------
def study_sections(store, run_id: str) -> tuple[list, list]:
    """Blocks and figure jobs of the study's latest robustness and verification runs."""
    blocks, jobs = [], []
    rob = common.latest_run(store, run_id, robustness.ANALYSIS)
    if rob is not None:
        more, figs = _robustness(store, run_id, rob)
        blocks += more
        jobs += figs
    ver = common.latest_run(store, run_id, verification.ANALYSIS)
    if ver is not None:
        blocks += _verification(store, run_id, ver)
    return blocks, jobs


def _variables(cfg) -> list[str]:
    return list(dict.fromkeys(["ns", "np", "emf", "rg", *Problem.from_cfg(cfg).names]))


def cases_sql(run_id: str, keys: list[str], variables: list[str], dialect: str) -> str:
    """Every case of an analysis run: the pick, the case, its feasibility and the wide keys."""
    cols = [f"{sql.value_expr(k, variables, dialect)} AS {sql.ident(k)}" for k in keys]
    return (
        "SELECT e.pick_design_id, e.case_label, e.case_json, d.design_id, d.status, d.feasible,\n"
        "  " + ",\n  ".join(cols) + "\n"
        "FROM pick_evaluations e JOIN designs d ON d.design_id = e.design_id\n"
        "LEFT JOIN metrics m ON m.design_id = d.design_id\n"
        f"WHERE e.run_id = {sql.literal(run_id)}\n"
        "GROUP BY e.pick_design_id, e.case_label, e.case_json, d.design_id, d.status, "
        "d.feasible, d.ns, d.np, d.emf, d.rg, d.params_json, d.battery_mass_kg, "
        "d.constraint_violation\n"
        "ORDER BY e.pick_design_id, d.design_id")


def _robustness(store, study_id: str, run_id: str) -> tuple[list, list]:
    cfg = common.stored_config(store, run_id)
    constraints = common.judged_constraints(cfg)
    spec = OmegaConf.to_container(cfg.robustness, resolve=True)
    keys = list(dict.fromkeys([*(o.key for o in Problem.from_cfg(cfg).objective_specs),
                               *(c.key for c in constraints), *(spec.get("metrics") or [])]))
    query = cases_sql(run_id, keys, _variables(cfg), store.db.dialect)
    cases = store.read_sql(query)
    cases["size"] = [robustness.case_size(c) for c in cases["case_json"]]
    m = common.margins(cases, constraints, robustness.CASE_COLUMNS)
    ranked = robustness.ranking(m, cases)
    rules = common.load_picks(store, study_id, int(spec.get("max_rank", 1)))
    ranked.insert(2, "rules", ranked["pick"].map(rules.set_index("design_id")["rules"]))
    n_cases = cases.groupby("pick_design_id").size().max()
    blocks = [
        Heading(2, "Robustness of the picks", "robustness"),
        Para(f"Run {run_id} re-evaluated each pick in {n_cases} cases: every combination of "
             + "; ".join(_describe(p) for p in spec.get("perturbations") or [])
             + f", over the study's scenarios plus {', '.join(spec.get('scenarios') or [])}. "
             "Margins are in the constraint's unit (< 0: violated); the normalised margin is "
             "the margin over the constraint's span, as the optimiser scores it. A constraint "
             "breaks first at its violating case with the smallest change."),
        FigureRef("robustness", "Normalised constraint margins of each pick over the cases: "
                  "bar from worst to best case, dot at nominal, violated left of 0"),
        Table("table-robustness-rank", "Picks ranked by their worst case (from the rows of "
              "the SQL below)", query, ranked),
        Table("table-robustness-margins", "Constraint margins over the cases (from the rows "
              "of the SQL below)", query, robustness.constraint_table(m)),
        Table("table-robustness-ranges", "Objectives and metrics over the cases (from the "
              "rows of the SQL below)", query, ranges(cases, keys)),
    ]
    titles = {p: f"pick {p} ({r})" for p, r in zip(ranked["pick"], ranked["rules"], strict=True)}
    return blocks, [("robustness", margins_figure, (m, titles))]


def _describe(entry: dict) -> str:
    kind = next(k for k in robustness.KINDS if k in entry)
    levels = ", ".join(f"{100 * x:+g} %" if kind == "relative" else f"{x:g}"
                       for x in entry[kind])
    return f"{entry['path']} {kind} {levels}"


def ranges(cases: pd.DataFrame, keys: list[str]) -> pd.DataFrame:
    """Per pick and key: nominal, minimum and maximum over the cases."""
    rows = []
    for pick, group in cases.groupby("pick_design_id", sort=True):
        nominal = group[group["case_label"] == NOMINAL]
        for key in keys:
            values = group[key].astype(float)
            rows.append({"pick": pick, "quantity": key, "unit": unit(key),
                         "nominal": float(nominal[key].iloc[0]) if len(nominal) else np.nan,
                         "minimum": values.min(), "maximum": values.max()})
    return pd.DataFrame(rows)


def margins_figure(m: pd.DataFrame, titles: dict):
    """One panel per pick (titled by `titles`): each constraint's normalised margin from worst
    to best case, the nominal case as a dot."""
    picks = sorted(m["pick_design_id"].unique())
    keys = list(dict.fromkeys(m["constraint"]))
    with matplotlib.rc_context(STYLE):
        fig = new_figure(7.5, 0.9 + 0.32 * len(keys) * len(picks), layout=None)
        fixed_margins(fig, 2.4, 0.2, 0.3, 0.5, wspace=0.0, hspace=0.25)
        axes = fig.subplots(len(picks), 1, squeeze=False, sharex=True)[:, 0]
        for ax, pick in zip(axes, picks, strict=True):
            rows = m[m["pick_design_id"] == pick]
            for y, key in enumerate(keys):
                v = rows.loc[rows["constraint"] == key]
                low, high = v["normalised"].min(), v["normalised"].max()
                colour = RULE_COLOURS[0] if low < 0 else RULE_COLOURS[2]
                ax.plot([low, high], [y, y], color=colour, linewidth=5, alpha=0.6,
                        solid_capstyle="butt")
                ax.plot(v.loc[v["case_label"] == NOMINAL, "normalised"], [y], "ko", ms=3)
            ax.axvline(0.0, color="black", linewidth=0.8)
            ax.set_yticks(range(len(keys)), keys, fontsize=7)
            ax.set_ylim(len(keys) - 0.5, -0.5)  # the first constraint on top
            ax.set_title(titles.get(pick, f"pick {pick}"), fontsize=8, loc="left")
        axes[-1].set_xlabel("normalised margin (margin / span; < 0 violated)")
    return fig


def _verification(store, study_id: str, run_id: str) -> list:
    cfg = common.stored_config(store, run_id)
    pairs = verification.load_pairs(store, study_id, run_id)
    verdicts = verification.verdicts(pairs, common.judged_constraints(cfg))
    rid = sql.literal(run_id)
    verdict_sql = (
        "SELECT e.pick_design_id AS pick, p.feasible AS fast_feasible, d.status, "
        "d.feasible AS verifying_feasible,\n  d.constraint_violation, d.failure_reason\n"
        "FROM pick_evaluations e JOIN designs p ON p.design_id = e.pick_design_id\n"
        f"JOIN designs d ON d.design_id = e.design_id\nWHERE e.run_id = {rid}\n"
        "ORDER BY e.pick_design_id")
    diff_sql = (
        "SELECT e.pick_design_id AS pick, f.scenario, f.metric, f.value AS fast,\n"
        "  a.value AS verifying, a.value - f.value AS difference,\n"
        "  (a.value - f.value) / NULLIF(ABS(f.value), 0) AS relative\n"
        "FROM pick_evaluations e JOIN metrics f ON f.design_id = e.pick_design_id\n"
        "LEFT JOIN metrics a ON a.design_id = e.design_id AND a.scenario = f.scenario "
        "AND a.metric = f.metric\n"
        f"WHERE e.run_id = {rid}\nORDER BY e.pick_design_id, f.scenario, f.metric")
    flagged = verdicts[verdicts["verdict"] != "confirmed"]
    spec = cfg.verification
    return [
        Heading(2, "Verification by the three-phase model", "verification"),
        Para(f"Run {run_id} simulated each pick again over the study's scenarios with "
             f"motor={spec.motor} (keys {', '.join(spec.circuit)} from that option, the rest of "
             f"the study's motor kept). "
             + ("Every pick's constraints are confirmed." if flagged.empty else
                f"{len(flagged)} pick(s) NOT confirmed: "
                + "; ".join(f"{p}: {v}" for p, v in zip(flagged["pick"], flagged["verdict"],
                                                         strict=True)) + ".")),
        Table("table-verification", "Verdicts: the study's constraints under the verifying "
              "model (verdicts from the margins of these rows)", verdict_sql, verdicts),
        Table("table-verification-metrics", "Every metric, fast model against the verifying "
              "model", diff_sql, store.read_sql(diff_sql)),
    ]


# sensitivity run page --------------------------------------------------------------------------
def indices_sql(run_id: str, method: str) -> str:
    """First-order and total indices (or mu, mu_star, sigma) per metric and parameter."""
    stats = ("S1", "ST") if method == "sobol" else ("mu_star", "sigma", "mu")
    primary = "ST" if method == "sobol" else "mu_star"
    cols = []
    for stat in stats:
        cols.append(f"MAX(CASE WHEN statistic = {sql.literal(stat)} THEN value END) AS "
                    f"{sql.ident(stat)}")
        if stat in ("S1", "ST", "mu_star"):
            cols.append(f"MAX(CASE WHEN statistic = {sql.literal(stat)} THEN conf END) AS "
                        f"{sql.ident(stat + ' ±')}")
    return ("SELECT metric, parameter, " + ", ".join(cols) + "\nFROM sensitivity_indices\n"
            f"WHERE run_id = {sql.literal(run_id)} AND parameter_2 IS NULL\n"
            f"GROUP BY metric, parameter\nORDER BY metric, {sql.ident(primary)} DESC")


def second_order_sql(run_id: str) -> str:
    return ("SELECT metric, parameter, parameter_2, value AS S2, conf AS \"S2 ±\"\n"
            "FROM sensitivity_indices\n"
            f"WHERE run_id = {sql.literal(run_id)} AND statistic = 'S2'\n"
            "ORDER BY metric, ABS(value) DESC")


def indices_figure(indices: pd.DataFrame, method: str):
    """Per metric: S1 and ST with their confidence intervals (Sobol'), or mu_star against
    sigma (Morris)."""
    metrics = list(dict.fromkeys(indices["metric"]))
    with matplotlib.rc_context(STYLE):
        fig = new_figure(4.6 * len(metrics), 4.2)
        for ax, metric in zip(fig.subplots(1, len(metrics), squeeze=False)[0], metrics,
                              strict=True):
            rows = indices[indices["metric"] == metric]
            if method == "sobol":
                _sobol_bars(ax, rows)
            else:
                _morris_points(ax, rows)
            ax.set_title(label(metric))
    return fig


def _sobol_bars(ax, rows: pd.DataFrame) -> None:
    names = list(dict.fromkeys(rows["parameter"]))
    x = np.arange(len(names))
    for k, (stat, colour) in enumerate((("S1", RULE_COLOURS[4]), ("ST", RULE_COLOURS[8]))):
        v = rows[rows["statistic"] == stat].set_index("parameter").loc[names]
        ax.bar(x + (k - 0.5) * 0.38, v["value"], 0.38, yerr=v["conf"], capsize=2,
               color=colour, label=stat)
    ax.set_xticks(x, names, rotation=35, ha="right", fontsize=7)
    ax.set_ylabel("Sobol' index (–)")
    ax.legend(fontsize=7)


def _morris_points(ax, rows: pd.DataFrame) -> None:
    wide = rows.pivot(index="parameter", columns="statistic", values="value")
    ax.scatter(wide["mu_star"], wide["sigma"], color=RULE_COLOURS[8])
    for name, row in wide.iterrows():
        ax.annotate(name, (row["mu_star"], row["sigma"]), fontsize=7, xytext=(4, 2),
                    textcoords="offset points")
    ax.set(xlabel="mu* (metric's unit)", ylabel="sigma (metric's unit)")


def write_sensitivity_report(store, run_id: str, out_root: Path | str = "reports",
                             out_dir: Path | str | None = None, svg: bool = False) -> Path:
    """<out_root>/<experiment>/<run_id>/ (or `out_dir`) of a sensitivity run, the figure as PNG
    (and SVG with `svg`); returns the path of index.html."""
    with store.session():
        run = store.run(run_id)
        cfg = OmegaConf.create(run["config_yaml"])
        indices = store.sensitivity_indices(run_id)
        method = str(cfg.sensitivity.method)
        tables = [Table("table-run", "Run record", sql.run_sql(run_id),
                        store.read_sql(sql.run_sql(run_id))),
                  Table("table-counts", "Samples evaluated", sql.counts_sql(run_id),
                        store.read_sql(sql.counts_sql(run_id))),
                  Table("table-indices", "Indices per metric and parameter (± = half-width "
                        f"of the {cfg.sensitivity.confidence:.0%} confidence interval)",
                        indices_sql(run_id, method), store.read_sql(indices_sql(run_id, method)))]
        if method == "sobol" and cfg.sensitivity.second_order:
            query = second_order_sql(run_id)
            tables.append(Table("table-s2", "Second-order indices S2", query,
                                store.read_sql(query)))
    out = Path(out_dir) if out_dir else Path(out_root) / run["experiment"] / run_id
    out.mkdir(parents=True, exist_ok=True)
    missing = [m for m in cfg.sensitivity.metrics if m not in set(indices["metric"])]
    blocks = [Heading(1, f"evpipe sensitivity report: {run['experiment']} / {run_id}"),
              Para(f"Method {method} (SALib) over {len(cfg.sensitivity.parameters)} parameters, "
                   f"N = {cfg.sensitivity.n}. "
                   + ", ".join(f"{p.name} in [{fmt(p.low)}, {fmt(p.high)}]"
                               for p in cfg.sensitivity.parameters) + "."),
              *[Para(f"{m}: no indices, some samples have no value (failed designs or a "
                     "threshold never reached); see the samples' status") for m in missing],
              Heading(2, "Indices", "indices")]
    if not indices.empty:
        save(indices_figure(indices[indices["parameter_2"].isna()], method), out, "indices", svg)
        blocks.append(FigureRef("indices", "Sensitivity indices per metric", svg))
    blocks += [*tables[2:], Heading(2, "Run", "run"), *tables[:2],
               Heading(2, "Configuration", "config"),
               Code(OmegaConf.to_yaml(cfg), "yaml", "Full resolved configuration of the run")]
    title = f"evpipe sensitivity {run['experiment']} {run_id}"
    (out / "report.md").write_text(markdown(blocks), encoding="utf-8")
    (out / "index.html").write_text(html(title, blocks), encoding="utf-8")
    log.info("sensitivity report written to %s", out / "index.html")
    return out / "index.html"
