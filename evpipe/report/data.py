"""Everything a report shows, read from the results database alone."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe.contract import ALIASES
from evpipe.decision import DecisionError, Objective, declared_rules, objective_key
from evpipe.decision.objectives import parse_objectives
from evpipe.report import sql

#: A test's top speed this far below its reference speed counts as not reaching it.
REFERENCE_TOLERANCE_KMH = 1.0


@dataclass
class Table:
    """One report table: the SQL that reproduces it (empty: not from the database) and its rows."""

    anchor: str
    title: str
    sql: str
    frame: pd.DataFrame
    vertical: bool = False  # one row shown as field / value pairs (a record, not a list)


@dataclass
class RunData:
    """A run as the report needs it: config, designs with metrics, front, picks, traces."""

    run: dict
    cfg: DictConfig
    rules: list[str]
    objectives: list[Objective]
    constraints: list[tuple[str, float | None, float | None]]
    variables: list[str]
    wide: pd.DataFrame  # one row per design of the run; `front` marks the Pareto set
    front_stored: bool  # False when the front was computed (run without pareto rows)
    selections: pd.DataFrame = field(default_factory=pd.DataFrame)
    generations: pd.DataFrame = field(default_factory=pd.DataFrame)
    traces: dict[int, pd.DataFrame] = field(default_factory=dict)
    references: list[tuple[str, float]] = field(default_factory=list)  # (test, speed_kmh)
    bins: list[tuple[str, float, float, bool]] = field(default_factory=list)  # near-duplicates

    @property
    def front(self) -> pd.DataFrame:
        return self.wide[self.wide["front"]]

    @property
    def computed_ids(self) -> list[int] | None:
        """design_ids of a computed front (None when the stored pareto rows define it)."""
        return None if self.front_stored else sorted(int(i) for i in self.front["design_id"])


def constraints_of(cfg: DictConfig) -> list[tuple[str, float | None, float | None]]:
    """(key, min, max) of every `cfg.problem.constraints` entry."""
    entries = OmegaConf.to_container(cfg.problem, resolve=True).get("constraints") or []
    return [(objective_key(c), c.get("min"), c.get("max")) for c in entries]


def objectives_of(cfg: DictConfig) -> list[Objective]:
    """The run's objectives from `cfg.problem.objectives`."""
    if cfg.get("problem") is None:
        raise DecisionError("problem: missing from the run's config; cannot tell the objectives")
    return parse_objectives(OmegaConf.to_container(cfg.problem.objectives, resolve=True))


def reference_speeds(cfg: DictConfig, wide: pd.DataFrame) -> list[tuple[str, float]]:
    """(test, speed_kmh) of every performance test that holds a reference speed and reports
    the top speed it reached (`<test>.max_speed_kmh`), e.g. ("max_speed", 120.0)."""
    tests = OmegaConf.to_container(cfg.get("performance") or {}, resolve=True)
    return [(name, float(spec["speed_kmh"])) for name, spec in tests.items()
            if isinstance(spec, dict) and "speed_kmh" in spec
            and f"{name}.max_speed_kmh" in wide.columns]


def below_reference(wide: pd.DataFrame, references) -> pd.Series:
    """Per design: the tests whose reference speed it did not reach, joined ('' if none)."""
    missed = np.full(len(wide), "", dtype=object)
    for test, speed in references:
        short = (wide[f"{test}.max_speed_kmh"] < speed - REFERENCE_TOLERANCE_KMH).to_numpy()
        missed[short] = [f"{m}, {test}" if m else test for m in missed[short]]
    return pd.Series(missed, index=wide.index)


def variable_bins(cfg: DictConfig) -> list[tuple[str, float, float, bool]]:
    """(name, low, high, is_integer) of the problem's variables: near-duplicates share their
    integers and lie in the same 1 % of each real variable's range."""
    return [(v["name"], float(v["low"]), float(v["high"]), v.get("type") == "int")
            for v in _problem_variables(cfg) if float(v["high"]) > float(v["low"])]


def _problem_variables(cfg: DictConfig) -> list[dict]:
    """The entries of `cfg.problem.variables`."""
    return OmegaConf.to_container(cfg.problem, resolve=True).get("variables") or []


def varied(cfg: DictConfig, variables: list[str]) -> list[str]:
    """The stored variables (`load_wide`) a run varied: every parameter in its designs'
    params_json, and the aliases its problem declares (any alias when it declares none). The
    other alias columns hold the config's value: an energy store's ns is not simulated at all."""
    names = {v["name"] for v in _problem_variables(cfg)}
    return [v for v in variables if v not in ALIASES or v in names or not names]


def load_wide(store, run_id: str, design_ids: list[int] | None = None
              ) -> tuple[pd.DataFrame, list[str]]:
    """All designs of a run (or those of `design_ids`) with params expanded and
    `<scenario>.<metric>` columns; variables."""
    designs = store.designs(run_id, design_ids=design_ids)
    texts = [p or "{}" for p in designs["params_json"]]
    parsed = {text: json.loads(text) for text in set(texts)}  # a study's designs share a few
    params = [parsed[text] for text in texts]
    extras = sorted({k for p in params for k in p})
    for key in extras:
        designs[key] = [float(p[key]) if key in p else np.nan for p in params]
    metrics = store.metrics(run_id, wide=True, design_ids=design_ids)
    wide = designs.merge(metrics, on="design_id", how="left")
    return wide, [*ALIASES, *extras]


def non_dominated(f: np.ndarray) -> np.ndarray:
    """Mask of the rows of a minimisation matrix that no other row dominates."""
    keep = np.ones(len(f), dtype=bool)
    for i in range(len(f)):
        dominated = (f <= f[i]).all(axis=1) & (f < f[i]).any(axis=1)
        keep[i] = not dominated.any()
    return keep


def mark_front(store, run_id: str, wide: pd.DataFrame, objectives) -> tuple[pd.DataFrame, bool]:
    """`wide` with a `front` column: the stored Pareto rows, else the non-dominated feasible set."""
    stored = store.read_sql(sql.pareto_ids_sql(run_id))["design_id"].astype("int64")
    if len(stored):
        return wide.assign(front=wide["design_id"].isin(set(stored))), True
    keys = [o.key for o in objectives]
    usable = (wide["status"] == "ok") & wide["feasible"].fillna(False).astype(bool)
    usable &= wide.reindex(columns=keys).notna().all(axis=1)
    front = np.zeros(len(wide), dtype=bool)
    if usable.any():
        f = np.column_stack([o.sign * wide.loc[usable, o.key].to_numpy(float) for o in objectives])
        front[np.flatnonzero(usable.to_numpy())[non_dominated(f)]] = True
    return wide.assign(front=front), False


def _ordered(trace: pd.DataFrame, cfg: DictConfig) -> pd.DataFrame:
    """Trace rows with scenarios in config order (cycles, then performance tests)."""
    names = [*(cfg.get("scenario") or {}), *(cfg.get("performance") or {})]
    rank = trace["scenario"].map({n: i for i, n in enumerate(names)}).fillna(len(names))
    return trace.assign(_r=rank).sort_values(["_r", "scenario", "time_s"], kind="stable").drop(
        columns="_r").reset_index(drop=True)


def load(store, run_id: str) -> RunData:
    """Read a run, its designs, front, selections, generations and traces."""
    run = store.run(run_id)
    cfg = OmegaConf.create(run["config_yaml"])
    objectives = objectives_of(cfg)
    wide, variables = load_wide(store, run_id)
    variables = varied(cfg, variables)
    wide, stored = mark_front(store, run_id, wide, objectives)
    selections = store.read_sql(
        f"SELECT rule, rank, design_id FROM selections WHERE run_id = {sql.literal(run_id)} "
        "ORDER BY rule, rank"
    )
    declared = list(declared_rules(cfg))
    rules = declared + sorted(set(selections["rule"]) - set(declared))
    order = selections["rule"].map({r: i for i, r in enumerate(rules)})
    selections = selections.assign(_o=order).sort_values(["_o", "rank"]).drop(columns="_o")
    selections = selections.reset_index(drop=True)
    references = reference_speeds(cfg, wide)
    wide = wide.assign(below_reference=below_reference(wide, references))
    data = RunData(run, cfg, rules, objectives, constraints_of(cfg), variables, wide, stored,
                   selections, references=references, bins=variable_bins(cfg))
    data.generations = store.read_sql(sql.generations_sql(run_id))
    ids = sorted({int(i) for i in selections["design_id"]})
    data.traces = {i: _ordered(t, cfg) for i in ids if not (t := store.traces(i)).empty}
    return data
