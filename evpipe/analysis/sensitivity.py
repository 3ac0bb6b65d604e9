"""mode=sensitivity: global sensitivity indices of any metric over declared parameter ranges.

`cfg.sensitivity` names the parameters (aliases or numeric config paths, each with a range, `type:
int` for integers), the metrics (wide keys) and the method, with SALib doing the statistics:

- `sobol`: Saltelli's sampling of a scrambled Sobol' sequence, N (2D + 2) evaluations with second
  order (N (D + 2) without); first-order S1, total ST and second-order S2 indices, each with a
  bootstrap confidence interval (`resamples`, `confidence`).
- `morris`: N trajectories of elementary effects on `levels` levels, N (D + 1) evaluations;
  mu, mu_star (with its confidence interval) and sigma.

An integer parameter is sampled uniformly on [low, high + 1) and floored, so every integer has the
same weight. The samples are evaluated by the `Evaluator` in batches of `batch_size` (one write
each, `generation` = batch number) as designs of a run of mode `sensitivity`; the indices go to
`sensitivity_indices`. A metric without a value for some sample (a failed design, a 0-100 km/h
time never reached) gets no indices; the log and the report say why.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from SALib.analyze import morris as morris_analyze
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample
from tabulate import tabulate

from evpipe.analysis import common
from evpipe.components.base import check_value
from evpipe.errors import ConfigError
from evpipe.evaluate import Evaluator
from evpipe.problem import Problem, check_keys
from evpipe.runinfo import recorded_run
from evpipe.sim.params import canonical

log = logging.getLogger(__name__)

METHODS = ("sobol", "morris")
MAX_N = 65536  # base samples or trajectories: at most ~1.1 million evaluations
KEYS = ("method", "parameters", "metrics", "n", "second_order", "levels", "resamples",
        "confidence", "seed", "batch_size", "constraints")
#: statistic -> the SALib result holding its confidence half-width
SOBOL_STATS = {"S1": "S1_conf", "ST": "ST_conf"}
MORRIS_STATS = {"mu": None, "mu_star": "mu_star_conf", "sigma": None}


@dataclass(frozen=True)
class Parameter:
    """A sampled parameter: its design column (alias or dotted path) and inclusive range."""

    name: str
    low: float
    high: float
    integer: bool

    @property
    def bounds(self) -> list[float]:
        """The range SALib samples: [low, high + 1) for an integer (then floored)."""
        return [self.low, self.high + 1.0] if self.integer else [self.low, self.high]

    def values(self, x: np.ndarray) -> np.ndarray:
        return np.minimum(np.floor(x), self.high).astype("int64") if self.integer else x


@dataclass(frozen=True)
class Spec:
    """The validated `cfg.sensitivity`."""

    method: str
    parameters: tuple[Parameter, ...]
    metrics: tuple[str, ...]
    n: int
    second_order: bool = True
    levels: int = 4
    resamples: int = 100
    confidence: float = 0.95
    seed: int = 0
    batch_size: int = 4096
    constraints: tuple[dict, ...] = ()

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> Spec:
        if cfg.get("sensitivity") is None:
            raise ConfigError("mode=sensitivity: choose the study with sensitivity=<option> "
                              "(e.g. sensitivity=paper)")
        spec = OmegaConf.to_container(cfg.sensitivity, resolve=True)
        unknown = sorted(set(spec) - set(KEYS))
        if unknown:
            raise ConfigError(f"sensitivity.{unknown[0]}: unknown key; allowed: "
                              f"{', '.join(KEYS)}")
        method = spec.get("method")
        if method not in METHODS:
            raise ConfigError(f"sensitivity.method={method!r}: allowed: {', '.join(METHODS)}")
        entries = spec.get("parameters") or []
        if not isinstance(entries, list) or len(entries) < 2:
            raise ConfigError("sensitivity.parameters: give a list of at least two "
                              "{name, low, high[, type: int]}")
        parameters = tuple(_parameter(i, p) for i, p in enumerate(entries))
        names = [p.name for p in parameters]
        if len(set(names)) != len(names):
            raise ConfigError(f"sensitivity.parameters: each parameter may appear once: {names}")
        metrics = spec.get("metrics") or []
        if not isinstance(metrics, list) or not metrics or len(set(metrics)) != len(metrics):
            raise ConfigError(f"sensitivity.metrics={metrics!r}: give a list of distinct keys "
                              "such as nedc.energy_wh_per_km")
        n = common.setting("sensitivity", spec, "n", None, 2, MAX_N)
        if method == "sobol" and n & (n - 1):
            raise ConfigError(f"sensitivity.n={n}: Sobol' sampling needs a power of 2 "
                              f"(e.g. {2 ** round(math.log2(n))})")
        levels = common.setting("sensitivity", spec, "levels", 4, 2, 64)
        if levels % 2:
            raise ConfigError(f"sensitivity.levels={levels}: must be even (Morris)")
        confidence = common.setting("sensitivity", spec, "confidence", 0.95, 0.5, 0.999, False)
        out = cls(method, parameters, tuple(str(m) for m in metrics), n,
                  bool(spec.get("second_order", True)), levels,
                  common.setting("sensitivity", spec, "resamples", 100, 1, 10000), confidence,
                  common.setting("sensitivity", spec, "seed", 0, 0, 2**32 - 1),
                  common.setting("sensitivity", spec, "batch_size", 4096, 1, 100000),
                  tuple(spec.get("constraints") or ()))
        check_keys(cfg, "sensitivity.metrics", out.metrics)
        check_keys(cfg, "sensitivity.constraints", [c.get("key") for c in out.constraints])
        out.problem(cfg)
        return out

    @property
    def salib_problem(self) -> dict:
        return {"num_vars": len(self.parameters), "names": [p.name for p in self.parameters],
                "bounds": [p.bounds for p in self.parameters]}

    def problem(self, cfg: DictConfig) -> Problem:
        """The parameters as variables, the metrics as objectives, and the constraints that
        decide each sample's `feasible`."""
        variables = [{"name": p.name, "type": "int" if p.integer else "real", "low": p.low,
                      "high": p.high} for p in self.parameters]
        objectives = [{"key": m, "sense": "min"} for m in self.metrics]
        return Problem.from_cfg(common.analysis_config(cfg, "sensitivity", problem={
            "variables": variables, "objectives": objectives,
            "constraints": list(self.constraints)}))

    def sample(self) -> tuple[np.ndarray, pd.DataFrame]:
        """SALib's sample matrix and the designs it stands for (integers floored)."""
        if self.method == "sobol":
            X = sobol_sample.sample(self.salib_problem, self.n,
                                    calc_second_order=self.second_order, seed=self.seed)
        else:
            X = morris_sample.sample(self.salib_problem, self.n, num_levels=self.levels,
                                     seed=self.seed)
        designs = pd.DataFrame({p.name: p.values(X[:, j]) for j, p in enumerate(self.parameters)})
        return X, designs

    def indices(self, X: np.ndarray, Y: dict[str, np.ndarray]) -> pd.DataFrame:
        """Long table of indices per metric (method, metric, parameter, parameter_2,
        statistic, value, conf, conf_level); metrics with a missing value are left out."""
        frames = []
        for metric, y in Y.items():
            y = np.asarray(y, dtype=float)
            if not np.isfinite(y).all():
                log.warning("sensitivity of %s: %d of %d samples have no value; no indices",
                            metric, int((~np.isfinite(y)).sum()), len(y))
                continue
            frames.append(self._sobol(metric, y) if self.method == "sobol"
                          else self._morris(metric, X, y))
        columns = ["method", "metric", "parameter", "parameter_2", "statistic", "value",
                   "conf", "conf_level"]
        return pd.concat(frames, ignore_index=True)[columns] if frames else pd.DataFrame(
            columns=columns)

    def _sobol(self, metric: str, y: np.ndarray) -> pd.DataFrame:
        res = sobol_analyze.analyze(self.salib_problem, y, calc_second_order=self.second_order,
                                    num_resamples=self.resamples, conf_level=self.confidence,
                                    seed=self.seed)
        names = [p.name for p in self.parameters]
        rows = [(name, None, stat, res[stat][j], res[conf][j])
                for stat, conf in SOBOL_STATS.items() for j, name in enumerate(names)]
        if self.second_order:
            rows += [(names[j], names[k], "S2", res["S2"][j, k], res["S2_conf"][j, k])
                     for j in range(len(names)) for k in range(j + 1, len(names))]
        return self._frame(metric, rows)

    def _morris(self, metric: str, X: np.ndarray, y: np.ndarray) -> pd.DataFrame:
        res = morris_analyze.analyze(self.salib_problem, X, y, num_resamples=self.resamples,
                                     conf_level=self.confidence, num_levels=self.levels,
                                     seed=self.seed)
        rows = [(name, None, stat, res[stat][j], None if conf is None else res[conf][j])
                for stat, conf in MORRIS_STATS.items()
                for j, name in enumerate(res["names"])]
        return self._frame(metric, rows)

    def _frame(self, metric: str, rows: list[tuple]) -> pd.DataFrame:
        frame = pd.DataFrame(rows, columns=["parameter", "parameter_2", "statistic", "value",
                                            "conf"])
        frame[["value", "conf"]] = frame[["value", "conf"]].astype(float)
        return frame.assign(method=self.method, metric=metric, conf_level=self.confidence)


def _parameter(i: int, entry) -> Parameter:
    where = f"sensitivity.parameters[{i}]"
    if not isinstance(entry, dict) or not {"name", "low", "high"} <= set(entry):
        raise ConfigError(f"{where}: give {{name, low, high[, type: int]}}, got {entry!r}")
    name = str(entry["name"])
    meta = common.PARAMETER_META[canonical(name)]
    kind = entry.get("type", "int" if meta["integer"] else "real")
    if kind not in ("int", "real"):
        raise ConfigError(f"{where}.type={kind!r}: allowed: int, real")
    low = check_value(f"{where}.low", entry["low"], meta)
    high = check_value(f"{where}.high", entry["high"], meta)
    if low >= high:
        raise ConfigError(f"{where}: low ({low:g}) must be below high ({high:g}) for {name}")
    if kind == "int" and not (low.is_integer() and high.is_integer()):
        raise ConfigError(f"{where}: int {name} needs integer bounds, got {low:g}, {high:g}")
    return Parameter(name, low, high, kind == "int")


def run(cfg: DictConfig, store) -> str:
    """Sample, evaluate in stored batches, compute and store the indices; returns the run_id."""
    spec = Spec.from_cfg(cfg)
    X, designs = spec.sample()
    log.info("sensitivity (%s): %d parameters, %d evaluations", spec.method,
             len(spec.parameters), len(designs))
    with recorded_run(store, cfg) as run_id:
        wides = []
        with Evaluator(cfg, store, run_id, problem=spec.problem(cfg),
                       variables=list(designs.columns)) as evaluator:
            for batch, start in enumerate(range(0, len(designs), spec.batch_size)):
                part = designs.iloc[start:start + spec.batch_size].reset_index(drop=True)
                wides.append(evaluator(part, generation=batch))
        wide = pd.concat(wides, ignore_index=True)
        Y = {m: wide[m].to_numpy(float) if m in wide else np.full(len(wide), np.nan)
             for m in spec.metrics}
        store.write_sensitivity_indices(run_id, spec.indices(X, Y))
    print(summary_text(store, run_id))
    return run_id


def summary_text(store, run_id: str) -> str:
    """The first-order and total indices (or mu_star and sigma), one row per metric and
    parameter."""
    indices = store.sensitivity_indices(run_id)
    if indices.empty:
        return f"sensitivity run {run_id}: no indices (every metric lacks values)"
    first = indices[indices["parameter_2"].isna()]
    table = first.pivot_table(index=["metric", "parameter"], columns="statistic",
                              values=["value", "conf"], sort=False)
    table.columns = [s if v == "value" else f"{s} ±" for v, s in table.columns]
    table = table[sorted(table.columns, key=lambda c: (c.rstrip(" ±"), c.endswith("±")))]
    return (f"sensitivity run {run_id} ({first['method'].iloc[0]}; ± = half-width of the "
            f"{first['conf_level'].iloc[0]:.0%} confidence interval)\n"
            + tabulate(table.reset_index(), headers="keys", showindex=False, floatfmt=".3g"))
