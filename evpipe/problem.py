"""The declared study as data: design variables, objectives and constraints from `cfg.problem`.

A `Problem` turns the one-row-per-design "wide" results into the arrays an optimiser needs:
objectives F in minimisation form and constraints G in `<= 0` form, normalised by the bound span
so components of different units are comparable. A design that failed, or whose objective or
constraint value is not finite, is infeasible with violation `INVALID_CV` and finite F, so pymoo
never sees NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe.components.base import check_value
from evpipe.contract import ALIASES, PER_DESIGN
from evpipe.errors import ConfigError
from evpipe.settings import check_design_points, parameter_meta
from evpipe.sim.api import scenarios, validate

INVALID_CV = 1e6  # violation of a failed design: finite and far above any real violation
INVALID_F = 1e12  # objective value standing in for a missing one (only seen on invalid designs)
VARIABLE_TYPES = ("int", "real")
SENSES = ("min", "max")


@dataclass(frozen=True)
class Variable:
    """One design variable: `name` as declared, `path` in the config, bounds inclusive."""

    name: str
    path: str
    type: str
    low: float
    high: float


@dataclass(frozen=True)
class Objective:
    """One objective: a wide column `key` (`<scenario>.<metric>` or a bare per-design name) to
    minimise or maximise."""

    key: str
    sense: str

    @property
    def sign(self) -> float:
        """+1 for min, -1 for max: multiplying by it turns every objective into a minimisation."""
        return 1.0 if self.sense == "min" else -1.0


@dataclass(frozen=True)
class Constraint:
    """One constraint: `low <= key <= high`, either bound may be None."""

    key: str
    low: float | None
    high: float | None

    @property
    def span(self) -> float:
        """Normaliser: the interval width, or |bound| for a one-sided constraint (1 if zero)."""
        if self.low is not None and self.high is not None:
            return self.high - self.low
        bound = abs(self.low if self.low is not None else self.high)
        return bound if bound > 0 else 1.0


@dataclass(frozen=True)
class Problem:
    """Variables, objectives and constraints of a study, and their evaluation on wide results."""

    variables: tuple[Variable, ...]
    objective_specs: tuple[Objective, ...]
    constraint_specs: tuple[Constraint, ...] = ()

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> Problem:
        """Read and validate `cfg.problem` against the config and the scenarios that are run."""
        spec = cfg.get("problem")
        if spec is None:
            raise ConfigError("problem: missing; choose one with problem=<name> (e.g. paper)")
        variables = tuple(
            _variable(i, v) for i, v in enumerate(_entries(spec, "variables", required=True))
        )
        _unique("problem.variables", [v.name for v in variables])
        keys = _Keys(cfg, variables)
        objectives = tuple(
            _objective(i, o, keys) for i, o in enumerate(_entries(spec, "objectives", True))
        )
        _unique("problem.objectives", [o.key for o in objectives])
        constraints = tuple(
            _constraint(i, c, keys) for i, c in enumerate(_entries(spec, "constraints", False))
        )
        return cls(variables, objectives, constraints)

    @property
    def names(self) -> list[str]:
        """Variable names as declared (the columns of a design DataFrame)."""
        return [v.name for v in self.variables]

    @property
    def constraint_names(self) -> list[str]:
        """Names of the columns of G: each declared constraint, then `valid`."""
        return [c.key for c in self.constraint_specs] + ["valid"]

    @property
    def keys(self) -> list[str]:
        """Every wide column the problem reads (objectives first, then constraints)."""
        seen = [o.key for o in self.objective_specs] + [c.key for c in self.constraint_specs]
        return list(dict.fromkeys(seen))

    def values(self, wide: pd.DataFrame) -> pd.DataFrame:
        """The wide columns the problem reads, as floats (NaN where a column is missing)."""
        return pd.DataFrame(self._matrix(wide), columns=self.keys, index=wide.index)

    def _matrix(self, wide: pd.DataFrame) -> np.ndarray:
        """`values` as an array (n x keys): a study computes it several times per generation."""
        out = np.full((len(wide), len(self.keys)), np.nan)
        for j, key in enumerate(self.keys):
            if key in wide.columns:
                out[:, j] = wide[key].to_numpy(dtype=float, na_value=np.nan)
        return out

    def valid(self, wide: pd.DataFrame) -> np.ndarray:
        """True where the design simulated and every value the problem reads is finite."""
        return _valid(wide, self._matrix(wide))

    def objectives(self, wide: pd.DataFrame) -> np.ndarray:
        """F (n x n_obj) in minimisation form; missing values become INVALID_F."""
        values = self._matrix(wide)
        sign = np.array([o.sign for o in self.objective_specs])
        F = values[:, [self.keys.index(o.key) for o in self.objective_specs]] * sign
        return np.where(np.isfinite(F), F, INVALID_F)

    def constraints(self, wide: pd.DataFrame) -> np.ndarray:
        """G (n x (n_constr + 1)) in `<= 0` form, normalised; the last column flags invalid rows."""
        values = self._matrix(wide)
        keys = self.keys
        columns = [_normalised(c, values[:, keys.index(c.key)]) for c in self.constraint_specs]
        valid = np.where(_valid(wide, values), 0.0, INVALID_CV)
        G = np.column_stack([*columns, valid]) if columns else valid[:, None]
        return np.where(np.isfinite(G), G, 0.0)

    def violation(self, wide: pd.DataFrame) -> np.ndarray:
        """Constraint violation cv >= 0 (sum of the positive parts of G, as in pymoo)."""
        return np.maximum(self.constraints(wide), 0.0).sum(axis=1)

    def feasible(self, wide: pd.DataFrame) -> np.ndarray:
        """True where the design satisfies every constraint."""
        return self.satisfied(self.violation(wide))

    @staticmethod
    def satisfied(violation) -> np.ndarray:
        """Feasibility from `violation` (for callers that already computed it)."""
        return np.asarray(violation) <= 0.0


def design_points(cfg: DictConfig, store=None) -> dict[str, dict]:
    """The configured design points by label (`design_<i>` when a point has none). With the
    results `store`, a point `{design_id: N}` is stored design N (evpipe.analysis.reuse)."""
    points = OmegaConf.to_container(cfg.design.points, resolve=True) or []
    check_design_points(points)
    if store is not None:
        from evpipe.analysis.reuse import resolve_points

        points = resolve_points(points, store, cfg)
    _check_simulated(cfg, points)
    return {str(p.pop("label", f"design_{i}")): p for i, p in enumerate(points)}


def _check_simulated(cfg: DictConfig, points: list[dict]) -> None:
    """Refuse a point that sets a parameter the car does not simulate, naming the point: the
    paper's points (ns, np, emf) do not apply to an imported car's energy store or map."""
    model = validate(cfg)[0]
    for i, point in enumerate(points):
        for key in point:
            model.refuse_unused(f"design.points[{i}].{key}", ALIASES.get(key, key))


def _valid(wide: pd.DataFrame, values: np.ndarray) -> np.ndarray:
    """Rows that simulated and have every value the problem reads finite (`values`: _matrix)."""
    return np.isfinite(values).all(axis=1) & (wide["status"].to_numpy() == "ok")


def _normalised(c: Constraint, v: np.ndarray) -> np.ndarray:
    """Distance outside [low, high] divided by the span (negative inside)."""
    parts = []
    if c.low is not None:
        parts.append(c.low - v)
    if c.high is not None:
        parts.append(v - c.high)
    return np.maximum.reduce(parts) / c.span


def _entries(spec: DictConfig, key: str, required: bool) -> list:
    items = spec.get(key)
    if items is None or len(items) == 0:
        if required:
            raise ConfigError(f"problem.{key}: give at least one entry")
        return []
    if not OmegaConf.is_list(items):
        raise ConfigError(f"problem.{key}: must be a list, got {type(items).__name__}")
    return list(items)


def _unique(where: str, names: list[str]) -> None:
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{where}: duplicate entries {dup}")


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}={value!r}: must be a finite number")
    return float(value)


def _variable(i: int, v: DictConfig) -> Variable:
    """A declared variable; its bounds must lie in the declared range of the parameter."""
    where = f"problem.variables[{i}]"
    name = str(v.get("name"))
    try:
        path, meta = parameter_meta(name)
    except ConfigError:
        raise ConfigError(
            f"{where}.name: {name!r} is not a numeric config parameter; use one of "
            f"{sorted(ALIASES)} or a dotted path such as vehicle.mass_kg"
        ) from None
    vtype = v.get("type")
    if vtype not in VARIABLE_TYPES:
        raise ConfigError(f"{where}.type: {vtype!r} for {name}; allowed: {list(VARIABLE_TYPES)}")
    if meta["integer"] and vtype != "int":
        raise ConfigError(f"{where}.type: {vtype!r} for {name}, a whole number; use type int")
    low = check_value(f"{where}.low", v.get("low"), meta)
    high = check_value(f"{where}.high", v.get("high"), meta)
    if low >= high:
        raise ConfigError(f"{where}: low ({low:g}) must be below high ({high:g}) for {name}")
    if vtype == "int" and not (low.is_integer() and high.is_integer()):
        raise ConfigError(f"{where}: int {name} needs integer bounds, got {low:g}, {high:g}")
    return Variable(name, path, vtype, low, high)


class _Keys:
    """The keys objectives and constraints may use: per-design names and the
    `<scenario>.<metric>` of every scenario this config runs."""

    def __init__(self, cfg: DictConfig, variables: tuple[Variable, ...]):
        self.run = {s.name: s.metrics for s in scenarios(cfg)}
        self.bare = (*PER_DESIGN, *(v.name for v in variables))

    def check(self, where: str, key) -> str:
        key = str(key)
        scenario, _, metric = key.partition(".")
        if key in self.bare or metric in self.run.get(scenario, ()):
            return key
        if scenario in self.run:
            hint = f"metrics of {scenario}: {list(self.run[scenario])}"
        elif metric:
            hint = f"scenario {scenario!r} is not run (run: {list(self.run)})"
        else:
            hint = f"use one of {list(self.bare)} or <scenario>.<metric> (run: {list(self.run)})"
        raise ConfigError(f"{where}: unknown {key!r}; {hint}")


def _objective(i: int, o: DictConfig, keys: _Keys) -> Objective:
    where = f"problem.objectives[{i}]"
    sense = o.get("sense")
    if sense not in SENSES:
        raise ConfigError(f"{where}.sense: {sense!r}; allowed: {list(SENSES)}")
    return Objective(keys.check(f"{where}.key", o.get("key")), sense)


def _constraint(i: int, c: DictConfig, keys: _Keys) -> Constraint:
    where = f"problem.constraints[{i}]"
    key = keys.check(f"{where}.key", c.get("key"))
    low, high = c.get("min"), c.get("max")
    if low is None and high is None:
        raise ConfigError(f"{where}: {key} needs a min, a max or both")
    low = None if low is None else _number(f"{where}.min", low)
    high = None if high is None else _number(f"{where}.max", high)
    if low is not None and high is not None and low >= high:
        raise ConfigError(f"{where}: min ({low:g}) must be below max ({high:g}) for {key}")
    return Constraint(key, low, high)


def check_keys(cfg: DictConfig, where: str, keys, variables: tuple[Variable, ...] = ()) -> list:
    """Wide keys checked as objective keys are (a per-design name or `<scenario>.<metric>` of a
    scenario the config runs); a one-line ConfigError naming `where[i]` otherwise."""
    checker = _Keys(cfg, variables)
    return [checker.check(f"{where}[{i}]", key) for i, key in enumerate(keys)]
