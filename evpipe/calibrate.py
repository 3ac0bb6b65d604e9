"""mode=calibrate: fit model parameters to declared targets (`cfg.calibration`), least squares.

A target is one metric of one scenario for one design point of `design.points` (by label), with a
target value, a tolerance and a weight; its residual is weight * (value - target) / tolerance.
Every fitted parameter is a numeric config path with bounds inside its allowed range. The fit
(scipy.optimize.least_squares, bounded trust region) evaluates all design points together in one
`evpipe.simulate` batch per call, through the `Evaluator`, so every evaluation is stored in the
database as a design of the run (`mode: calibrate`, `generation` = evaluation number, fitted
parameters in `params_json`); the final designs are marked in `selections` with rule
`calibrated`. The calibrated set is written as a config option `conf/<group>/<output>.yaml` for
every group a parameter belongs to, with the residual table in its header.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from scipy.optimize import least_squares
from tabulate import tabulate

from evpipe.components import COMPONENTS
from evpipe.components.base import numeric_fields
from evpipe.config import CONF_DIR
from evpipe.contract import ALIASES
from evpipe.errors import ConfigError
from evpipe.outputs import write_stored_outputs
from evpipe.problem import design_points
from evpipe.runinfo import recorded_run
from evpipe.settings import setting
from evpipe.sim.api import scenarios

log = logging.getLogger(__name__)

FAILED_RESIDUAL = 100.0  # residual standing in for a failed design's missing metric
RULE = "calibrated"
_META = {f"{s}.{f.name}": f.metadata for s, cls in COMPONENTS.items() for f in numeric_fields(cls)}


@dataclass(frozen=True)
class Parameter:
    """A fitted config parameter with its bounds and starting value."""

    path: str
    low: float
    high: float
    start: float


@dataclass(frozen=True)
class Target:
    """`design`'s `scenario.metric` should be `target` within `tolerance` (weight scales it)."""

    scenario: str
    metric: str
    design: str
    target: float
    tolerance: float
    weight: float = 1.0

    @property
    def key(self) -> str:
        return f"{self.scenario}.{self.metric}"


@dataclass(frozen=True)
class Calibration:
    """The validated `cfg.calibration` plus the design points it refers to."""

    parameters: tuple[Parameter, ...]
    targets: tuple[Target, ...]
    designs: dict[str, dict]
    output: str
    conf_dir: Path
    max_evaluations: int
    diff_step: float

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> Calibration:
        spec = cfg.get("calibration")
        if spec is None:
            raise ConfigError("calibration: missing; use +experiment=paper_calibration or "
                              "+calibration=<name>")
        spec = OmegaConf.to_container(spec, resolve=True)
        designs = design_points(cfg)
        run = {s.name: s.metrics for s in scenarios(cfg)}
        params = tuple(_parameter(cfg, i, p) for i, p in enumerate(_list(spec, "parameters")))
        if len({p.path for p in params}) != len(params):
            raise ConfigError("calibration.parameters: each path may appear once")
        targets = tuple(_target(i, t, designs, run) for i, t in enumerate(_list(spec, "targets")))
        output = spec.get("output")
        if not isinstance(output, str) or not output.isidentifier():
            raise ConfigError(f"calibration.output={output!r}: must be an option name such as "
                              "paper_calibrated")
        conf_dir = Path(spec.get("conf_dir") or CONF_DIR)
        if not conf_dir.is_dir():
            raise ConfigError(f"calibration.conf_dir={str(conf_dir)!r}: not a directory")
        used = {t.design for t in targets}
        return cls(params, targets, {k: v for k, v in designs.items() if k in used}, output,
                   conf_dir, setting("calibration", spec, "max_evaluations"),
                   setting("calibration", spec, "diff_step"))

    def design_table(self, x: np.ndarray) -> pd.DataFrame:
        """One row per design point: the design variables and the parameter values x."""
        rows = [{**point, **{p.path: float(v) for p, v in zip(self.parameters, x, strict=True)}}
                for point in self.designs.values()]
        return pd.DataFrame(rows)

    def residuals(self, wide: pd.DataFrame) -> np.ndarray:
        """Weighted, tolerance-normalised residuals of wide results (rows in `designs` order)."""
        rows = {name: i for i, name in enumerate(self.designs)}
        out = np.empty(len(self.targets))
        for i, t in enumerate(self.targets):
            value = float(wide[t.key].iloc[rows[t.design]]) if t.key in wide else np.nan
            r = t.weight * (value - t.target) / t.tolerance
            out[i] = r if np.isfinite(r) else FAILED_RESIDUAL
        return out

    def table(self, wide: pd.DataFrame) -> pd.DataFrame:
        """The residual table: each target, the value reached and whether it is within tolerance."""
        rows = {name: i for i, name in enumerate(self.designs)}
        values = [float(wide[t.key].iloc[rows[t.design]]) if t.key in wide else np.nan
                  for t in self.targets]
        frame = pd.DataFrame([t.__dict__ for t in self.targets]).drop(columns="weight")
        frame.insert(4, "value", values)
        frame["residual"] = self.residuals(wide)
        frame["within"] = (frame["value"] - frame["target"]).abs() <= frame["tolerance"]
        return frame


def _list(spec: dict, key: str) -> list:
    entries = spec.get(key)
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"calibration.{key}: must be a non-empty list")
    return entries


def _number(where: str, entry: dict, key: str) -> float:
    value = entry.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise ConfigError(f"{where}.{key}={value!r}: must be a number")
    return float(value)


def _parameter(cfg: DictConfig, i: int, entry: dict) -> Parameter:
    where = f"calibration.parameters[{i}]"
    path = entry.get("path") if isinstance(entry, dict) else None
    if not isinstance(path, str):
        raise ConfigError(f"{where}.path: missing; give a numeric config path such as "
                          "motor.torque_max_nm")
    if path in ALIASES or path in ALIASES.values():
        raise ConfigError(f"{where}.path={path}: a design variable; set it in design.points")
    if path not in _META:
        raise ConfigError(f"{where}.path={path}: unknown; give a numeric config path such as "
                          "motor.torque_max_nm")
    meta = _META[path]
    if meta["integer"]:
        raise ConfigError(f"{where}.path={path}: an integer parameter cannot be fitted")
    low, high = _number(where, entry, "low"), _number(where, entry, "high")
    if not meta["low"] <= low < high <= meta["high"]:
        raise ConfigError(f"{where}: bounds [{low:g}, {high:g}] must satisfy low < high inside "
                          f"the allowed [{meta['low']:g}, {meta['high']:g}] {meta['unit']}")
    start = entry.get("start")
    start = float(OmegaConf.select(cfg, path)) if start is None else _number(where, entry, "start")
    return Parameter(path, low, high, min(max(start, low), high))


def _target(i: int, entry: dict, designs: dict, run: dict) -> Target:
    where = f"calibration.targets[{i}]"
    scenario, metric, design = (entry.get(k) for k in ("scenario", "metric", "design"))
    if scenario not in run:
        raise ConfigError(f"{where}.scenario={scenario!r}: not run; configured: "
                          f"{', '.join(run)}")
    if metric not in run[scenario]:
        raise ConfigError(f"{where}.metric={metric!r}: not a metric of {scenario}; allowed: "
                          f"{', '.join(run[scenario])}")
    if design not in designs:
        raise ConfigError(f"{where}.design={design!r}: not a label of design.points; allowed: "
                          f"{', '.join(designs)}")
    tolerance = _number(where, entry, "tolerance")
    weight = _number(where, entry, "weight") if "weight" in entry else 1.0
    if tolerance <= 0 or weight <= 0:
        raise ConfigError(f"{where}: tolerance and weight must be positive")
    return Target(scenario, metric, design, _number(where, entry, "target"), tolerance, weight)


@dataclass
class Fit:
    """The fitted values, the wide results there, and the least-squares report."""

    values: np.ndarray
    wide: pd.DataFrame
    cost: float
    n_evaluations: int
    message: str


def fit(cal: Calibration, evaluate: Callable[[pd.DataFrame, int], pd.DataFrame]) -> Fit:
    """Bounded least squares over the parameters; `evaluate(designs, k)` returns wide results.

    Each parameter is mapped to u in [1, 2] over its bounds, so a relative `diff_step` is the
    same fraction of every range.
    """
    low = np.array([p.low for p in cal.parameters])
    span = np.array([p.high for p in cal.parameters]) - low
    count = [0]

    def physical(u: np.ndarray) -> np.ndarray:
        return low + (np.clip(u, 1.0, 2.0) - 1.0) * span

    def residuals(u: np.ndarray) -> np.ndarray:
        count[0] += 1
        return cal.residuals(evaluate(cal.design_table(physical(u)), count[0]))

    u0 = 1.0 + (np.array([p.start for p in cal.parameters]) - low) / span
    result = least_squares(residuals, u0, bounds=(1.0, 2.0), diff_step=cal.diff_step,
                           max_nfev=cal.max_evaluations, x_scale=1.0)
    values = physical(result.x)
    wide = evaluate(cal.design_table(values), count[0] + 1)
    return Fit(values, wide, float(result.cost), count[0] + 1, str(result.message))


def write_options(cfg: DictConfig, cal: Calibration, fitted: Fit, run_id: str) -> list[Path]:
    """`conf/<group>/<output>.yaml` for each group holding a fitted parameter (self-contained)."""
    table = cal.table(fitted.wide)
    header = [f"Calibrated by `python -m evpipe +experiment={cfg.name}` (run {run_id}): "
              "generated, do not edit.",
              "Fitted (bounds):",
              *(f"  {p.path} = {v:.6g} in [{p.low:g}, {p.high:g}]"
                for p, v in zip(cal.parameters, fitted.values, strict=True)),
              "Residual table:",
              *tabulate(table, headers="keys", showindex=False, floatfmt=".4g").splitlines()]
    written = []
    values = dict(zip((p.path for p in cal.parameters), fitted.values, strict=True))
    for group in dict.fromkeys(p.path.split(".")[0] for p in cal.parameters):
        section = OmegaConf.to_container(cfg[group], resolve=True)
        for path, value in values.items():
            if path.startswith(f"{group}."):
                section[path.split(".", 1)[1]] = round(float(value), 6)
        path = cal.conf_dir / group / f"{cal.output}.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        body = OmegaConf.to_yaml(OmegaConf.create(section))
        path.write_text("".join(f"# {line}\n" for line in header) + body)
        written.append(path)
    return written


def main(cfg: DictConfig, store, out_dir: Path | str | None = None) -> str:
    """Run the calibration as a stored run; write the options, and the residual table into
    `out_dir` when given."""
    from evpipe.evaluate import Evaluator

    cal = Calibration.from_cfg(cfg)
    with recorded_run(store, cfg) as run_id:
        variables = [*ALIASES, *(p.path for p in cal.parameters)]
        with Evaluator(cfg, store, run_id, variables=variables) as evaluator:
            fitted = fit(cal, lambda designs, k: evaluator(designs, generation=k))
        store.write_selections(run_id, [
            {"rule": RULE, "design_id": int(i), "rank": k + 1}
            for k, i in enumerate(fitted.wide["design_id"])])
        written = write_options(cfg, cal, fitted, run_id)
    table = cal.table(fitted.wide)
    text = tabulate(table, headers="keys", showindex=False, floatfmt=".4g")
    if out_dir is not None:
        table.to_csv(Path(out_dir) / "residuals.csv", index=False)
        write_stored_outputs(store, run_id, out_dir)
    fitted_text = ", ".join(f"{p.path}={v:.5g}" for p, v in
                            zip(cal.parameters, fitted.values, strict=True))
    print(f"run {run_id} ({cfg.name}): {fitted.n_evaluations} evaluations, cost "
          f"{fitted.cost:.4g} ({fitted.message})\nfitted: {fitted_text}\n{text}")
    print("wrote " + ", ".join(str(p) for p in written))
    return run_id
