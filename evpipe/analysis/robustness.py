"""Robustness of the picks: each picked design re-evaluated under every combination of declared
perturbations, over the study's scenarios plus extra ones (`cfg.robustness`).

A perturbation changes one numeric parameter (an alias or a dotted config path) by `offset`s in
its unit, by `relative` fractions of its nominal value, or to absolute `values`; the nominal is
the pick's own value for a design variable, else the study config's. The pick is then judged by
the study's constraints plus `robustness.constraints` (e.g. tracking an extra cycle): margins in
the constraint's units, and normalised like the optimiser's (margin / span). Per pick: the
worst case, the case that breaks each constraint first (the smallest violating change: `size` is
the sum over parameters of |change| / the largest change declared for it), and a rank of the
picks by their worst normalised margin.

All cases of all picks are one Evaluator batch (one write) in a run of mode `robustness`; the
rows are linked to the picks in `pick_evaluations`.
"""

from __future__ import annotations

import itertools
import json
import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tabulate import tabulate

from evpipe.analysis import common
from evpipe.components.base import check_value
from evpipe.config import CONF_DIR
from evpipe.contract import ALIASES
from evpipe.errors import ConfigError
from evpipe.evaluate import Evaluator
from evpipe.problem import Problem, check_keys
from evpipe.runinfo import recorded_run
from evpipe.sim.params import canonical

log = logging.getLogger(__name__)

ANALYSIS = "robustness"
KINDS = ("offset", "relative", "values")
NOMINAL = "nominal"
CASE_COLUMNS = ["pick_design_id", "design_id", "case_label", "size"]
_ALIAS_OF = {path: alias for alias, path in ALIASES.items()}


@dataclass(frozen=True)
class Perturbation:
    """One parameter's levels: `offset`s (its unit), `relative` fractions, or absolute `values`."""

    column: str  # the design column: an alias (ns, np, emf, rg) or the dotted path
    kind: str
    levels: tuple[float, ...]

    def values(self, nominal: float) -> list[float]:
        if self.kind == "offset":
            return [nominal + x for x in self.levels]
        if self.kind == "relative":
            return [nominal * (1.0 + x) for x in self.levels]
        return list(self.levels)

    def changes(self, nominal: float) -> np.ndarray:
        """|change| of each level, as a fraction of the largest one (0 for no change)."""
        change = np.abs(np.array(self.values(nominal)) - nominal)
        top = change.max()
        return change / top if top > 0 else change

    def label(self, level: float, unit: str) -> str:
        if self.kind == "offset":
            return f"{self.column} {level:+g} {unit}".rstrip()
        if self.kind == "relative":
            return f"{self.column} {100 * level:+g} %"
        return f"{self.column} = {level:g} {unit}".rstrip()


@dataclass(frozen=True)
class Spec:
    """The validated `cfg.robustness`."""

    perturbations: tuple[Perturbation, ...]
    scenarios: tuple[str, ...]
    constraints: tuple[dict, ...]
    metrics: tuple[str, ...]
    max_rank: int

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> Spec:
        spec = OmegaConf.to_container(cfg.robustness, resolve=True)
        entries = _list(spec, "perturbations")
        perturbations = tuple(_perturbation(i, p) for i, p in enumerate(entries))
        columns = [p.column for p in perturbations]
        if len(set(columns)) != len(columns):
            raise ConfigError(f"robustness.perturbations: each parameter may appear once, got "
                              f"{columns}")
        scenarios = tuple(str(s) for s in _list(spec, "scenarios"))
        for name in scenarios:
            _group_of(name)
        max_rank = common.setting("robustness", spec, "max_rank", 1, 1, 100)
        return cls(perturbations, scenarios, tuple(_list(spec, "constraints")),
                   tuple(str(k) for k in _list(spec, "metrics")), max_rank)

    def config(self, source: DictConfig) -> DictConfig:
        """The study's config with the extra scenarios and constraints, as the run records it."""
        groups = {g: [s for s in self.scenarios if _group_of(s) == g]
                  for g in ("scenario", "performance")}
        extra = common.compose_options({g: f"[{','.join(names)}]"
                                        for g, names in groups.items() if names})
        sections = {g: {**OmegaConf.to_container(source[g], resolve=True), **extra.get(g, {})}
                    for g in groups}
        problem = OmegaConf.to_container(source.problem, resolve=True)
        problem["constraints"] = [*(problem.get("constraints") or []), *self.constraints]
        cfg = common.analysis_config(source, "robustness", problem=problem, **sections)
        where = "robustness.metrics"
        check_keys(cfg, where, self.metrics, Problem.from_cfg(cfg).variables)
        return cfg


def _list(spec: dict, key: str) -> list:
    items = spec.get(key) or []
    if not isinstance(items, list):
        raise ConfigError(f"robustness.{key}: must be a list, got {type(items).__name__}")
    return items


def _perturbation(i: int, entry) -> Perturbation:
    where = f"robustness.perturbations[{i}]"
    if not isinstance(entry, dict) or "path" not in entry:
        raise ConfigError(f"{where}: give {{path: <parameter>, offset|relative|values: [...]}}")
    path = canonical(str(entry["path"]))
    kinds = [k for k in KINDS if k in entry]
    extra = sorted(set(entry) - {"path", *KINDS})
    if len(kinds) != 1 or extra:
        raise ConfigError(f"{where}: needs exactly one of {', '.join(KINDS)} besides path, got "
                          f"{sorted(entry)}")
    levels = entry[kinds[0]]
    if not isinstance(levels, list) or not levels or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in levels):
        raise ConfigError(f"{where}.{kinds[0]}: must be a non-empty list of numbers, got "
                          f"{levels!r}")
    if len(set(levels)) != len(levels):
        raise ConfigError(f"{where}.{kinds[0]}: repeated levels {levels}")
    return Perturbation(_ALIAS_OF.get(path, path), kinds[0], tuple(float(x) for x in levels))


def _group_of(name: str) -> str:
    """The group an extra scenario is an option of: `scenario` (cycles) or `performance`."""
    for group in ("scenario", "performance"):
        if (CONF_DIR / group / f"{name}.yaml").exists():
            return group
    options = sorted(p.stem for g in ("scenario", "performance")
                     for p in (CONF_DIR / g).glob("*.yaml"))
    raise ConfigError(f"robustness.scenarios: unknown {name!r}; allowed: {', '.join(options)}")


def cases(spec: Spec, picks: pd.DataFrame, source: DictConfig) -> pd.DataFrame:
    """Every pick under every combination of the levels, the nominal case first: the design
    columns, pick_design_id, case_label, case_json (values and size)."""
    rows = []
    for _, pick in picks.iterrows():
        design = {c: pick[c] for c in picks.columns if c not in ("design_id", "rules")
                  and pd.notna(pick[c])}
        nominal = {p.column: float(design.get(p.column, _config_value(source, p.column)))
                   for p in spec.perturbations}
        grids = [list(zip(p.levels, p.values(nominal[p.column]), p.changes(nominal[p.column]),
                          strict=True)) for p in spec.perturbations]
        rows.append(_case(pick, {**design, **nominal}, nominal, NOMINAL, 0.0))
        for combo in itertools.product(*grids):
            values = {p.column: v for p, (_, v, _) in zip(spec.perturbations, combo, strict=True)}
            if values == nominal:
                continue
            changed = [(p, lv) for p, (lv, v, _) in zip(spec.perturbations, combo, strict=True)
                       if v != nominal[p.column]]
            label = ", ".join(p.label(lv, _unit(p.column)) for p, lv in changed)
            size = float(sum(c for _, _, c in combo))
            rows.append(_case(pick, {**design, **values}, values, label, size))
    frame = pd.DataFrame(rows)
    _check_ranges(frame, spec)
    return frame


def _case(pick, design: dict, values: dict, label: str, size: float) -> dict:
    case = json.dumps({"values": values, "size": size}, sort_keys=True)
    return {**design, "pick_design_id": int(pick["design_id"]), "case_label": label,
            "case_json": case}


def _config_value(cfg: DictConfig, column: str) -> float:
    return float(OmegaConf.select(cfg, ALIASES.get(column, column)))


def _unit(column: str) -> str:
    return common.PARAMETER_META[canonical(column)]["unit"]


def _check_ranges(frame: pd.DataFrame, spec: Spec) -> None:
    """Every perturbed value inside its parameter's allowed range (one-line error naming it)."""
    for i, p in enumerate(spec.perturbations):
        meta = common.PARAMETER_META[canonical(p.column)]
        for value, label, pick in zip(frame[p.column], frame["case_label"],
                                      frame["pick_design_id"], strict=True):
            check_value(f"robustness.perturbations[{i}] ({label} of design {pick})",
                        _plain(value, meta), meta)


def _plain(value, meta):
    return int(round(value)) if meta["integer"] and float(value).is_integer() else float(value)


def run(cfg: DictConfig, store, study_id: str) -> str:
    """Re-evaluate the picks of the stored study under every case; returns the run_id."""
    spec = Spec.from_cfg(cfg)
    source = common.stored_config(store, study_id)
    rob_cfg = spec.config(source)
    rob_cfg.robustness = OmegaConf.to_container(cfg.robustness, resolve=True)
    picks = common.load_picks(store, study_id, spec.max_rank)
    table = cases(spec, picks, source)
    link_columns = ["pick_design_id", "case_label", "case_json"]
    X = table.drop(columns=link_columns)
    with recorded_run(store, rob_cfg) as run_id:
        with Evaluator(rob_cfg, store, run_id, variables=list(X.columns)) as evaluator:
            batch = evaluator.evaluate(X)
            with store.session():  # the rows and their links: one open of the database
                wide = evaluator.write(batch)
                store.write_pick_evaluations(run_id, table[link_columns].assign(
                    analysis=ANALYSIS, source_run_id=study_id,
                    design_id=wide["design_id"].astype("int64").to_numpy()))
    log.info("robustness of %d pick(s) of run %s: %d evaluations in run %s", len(picks),
             study_id, len(X), run_id)
    print(summary_text(store, study_id, run_id, rob_cfg))
    return run_id


# results: the same functions for the command line and the report -------------------------------
def constraint_table(m: pd.DataFrame) -> pd.DataFrame:
    """Per pick and constraint: nominal, worst and best margin, the worst case, and the case that
    breaks it first (smallest violating size, then lowest design_id; 'never' if none)."""
    rows = []
    for (pick, key), group in m.groupby(["pick_design_id", "constraint"], sort=False):
        known = group.dropna(subset=["margin"])
        nominal = group.loc[group["case_label"] == NOMINAL, "margin"]
        worst = known.loc[known["margin"].idxmin()] if len(known) else None
        broken = known[known["margin"] < 0].sort_values(["size", "design_id"])
        rows.append({
            "pick": pick, "constraint": key,
            "nominal margin": float(nominal.iloc[0]) if len(nominal) else np.nan,
            "worst margin": np.nan if worst is None else float(worst["margin"]),
            "best margin": float(known["margin"].max()) if len(known) else np.nan,
            "worst case": "" if worst is None else worst["case_label"],
            "breaks first at": broken["case_label"].iloc[0] if len(broken) else "never",
            "cases violated": f"{len(broken)} of {len(group)}",
        })
    return pd.DataFrame(rows)


def ranking(m: pd.DataFrame, cases_frame: pd.DataFrame) -> pd.DataFrame:
    """The picks ranked by their worst normalised margin over every case and constraint (a
    failed or unassessed case counts as -inf), with the share of cases meeting every constraint."""
    m = m.assign(normalised=m["normalised"].fillna(-np.inf))
    worst = m.loc[m.groupby("pick_design_id", sort=False)["normalised"].idxmin()]
    feasible = cases_frame.groupby("pick_design_id")["feasible"].agg(
        lambda f: f"{int(f.fillna(False).astype(bool).sum())} of {len(f)}")
    out = pd.DataFrame({
        "pick": worst["pick_design_id"].to_numpy(),
        "worst normalised margin": worst["normalised"].to_numpy(),
        "at constraint": worst["constraint"].to_numpy(),
        "in case": worst["case_label"].to_numpy(),
    })
    out["cases meeting every constraint"] = out["pick"].map(feasible)
    out = out.sort_values(["worst normalised margin", "pick"], ascending=[False, True])
    out.insert(0, "rank", range(1, len(out) + 1))
    return out.reset_index(drop=True)


def case_size(case_json: str) -> float:
    """How far a stored case is from nominal (see the module docstring)."""
    return float(json.loads(case_json)["size"])


def load_cases(store, study_id: str, run_id: str, keys: list[str]) -> pd.DataFrame:
    """The analysis run's cases: pick, design_id, case, size, feasible, and the wide keys."""
    links = store.pick_evaluations(study_id, ANALYSIS)
    links = links[links["run_id"] == run_id].drop(columns="run_id")
    frame = links.merge(common.designs_wide(store, links["design_id"]).drop(columns="run_id"),
                        on="design_id", how="left")
    frame["size"] = [case_size(c) for c in frame["case_json"]]
    return frame.reindex(columns=[*frame.columns, *(k for k in keys if k not in frame)])


def summary_text(store, study_id: str, run_id: str | None = None,
                 cfg: DictConfig | None = None) -> str:
    """The ranking and the constraint table of a robustness run of the study (default: the
    latest) as text; `cfg` is that run's config when the caller has it."""
    run_id = run_id or common.latest_run(store, study_id, ANALYSIS)
    cfg = cfg if cfg is not None else common.stored_config(store, run_id)
    constraints = common.judged_constraints(cfg)
    frame = load_cases(store, study_id, run_id, [c.key for c in constraints])
    m = common.margins(frame, constraints, CASE_COLUMNS)
    return (f"Robustness of the picks of run {study_id} (run {run_id})\n"
            + tabulate(ranking(m, frame), headers="keys", showindex=False, floatfmt=".4g")
            + "\n\n" + tabulate(constraint_table(m), headers="keys", showindex=False,
                                floatfmt=".4g"))
