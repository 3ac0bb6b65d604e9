"""The paper's published numbers, typed: what evpipe's results are checked against.

The numbers are data, `reproduction.paper` of `conf/experiment/paper_reproduction.yaml` (each with
the tolerance of its check); `PaperFacts.from_cfg` reads them into typed records and adds the
problem's constraint bands, which the named-design checks use.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import NamedTuple

from omegaconf import DictConfig, OmegaConf

from evpipe.errors import ConfigError
from evpipe.problem import Problem

#: the paper's named designs (Sections 3-4), keys of `reproduction.designs`
NAMED = ("default", "optimum", "min_mass", "min_gear")
#: the constraints the named designs are checked against
BANDED = ("acceleration.v10_kmh", "acceleration.vmax_kmh")


class Measured(NamedTuple):
    """A number the paper reports and the tolerance of evpipe's check."""

    value: float
    tolerance: float


class Span(NamedTuple):
    """A quantity at the start and at the end of a test (the SoC over NEDC, Fig. 15)."""

    start: float
    end: float


class Range(NamedTuple):
    """A closed interval the paper reports (a band over the front, a Table 2 range)."""

    low: float
    high: float


@dataclass(frozen=True)
class OptimumFacts:
    """The paper's optimum (80s4p, Emf 0.251, Rg 6.1): Section 4 and Figs 19-21."""

    v10_kmh: Measured
    vmax_kmh: Measured
    peak_power_kw: Measured
    soc_end: Measured


@dataclass(frozen=True)
class DefaultFacts:
    """The paper's default design (80s5p, Emf 1, Rg 6): Section 3."""

    peak_power_kw: Measured
    soc_end: Measured
    vmax_min_kmh: float


@dataclass(frozen=True)
class PaperFacts:
    """Every number of the paper that evpipe checks."""

    nedc_duration_s: float
    nedc_distance_km: Measured
    nedc_tracking_error_kmh: float
    nedc_soc: Span
    nedc_soc_tolerance: float
    nedc_repeats: Measured
    soc_min: float
    battery_mass_kg: dict[str, float]
    optimum: OptimumFacts
    default: DefaultFacts
    mass_reduction: Measured
    front_battery_mass_kg: Range
    front_soc_end: Range
    table2_ns: Range
    table2_np: Range
    table2_peak_power_kw: Range
    table2_rg: Range
    table2_rg_tolerance: float
    constraint_bands: dict[str, Range] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_cfg(cls, cfg: DictConfig, problem: Problem) -> PaperFacts:
        """`reproduction.paper` typed, plus the problem's V10 and Vmax constraint bands."""
        data = OmegaConf.to_container(cfg.reproduction.paper, resolve=True)
        data["constraint_bands"] = {k: band(problem, k) for k in BANDED}
        return _typed(cls, data, "reproduction.paper")


def band(problem: Problem, key: str) -> Range:
    """The problem's constraint on `key` as a closed range (infinite where unbounded)."""
    c = next(c for c in problem.constraint_specs if c.key == key)
    return Range(-float("inf") if c.low is None else c.low,
                 float("inf") if c.high is None else c.high)


def named_designs(cfg: DictConfig) -> dict[str, dict]:
    """The paper's named designs of `reproduction.designs`, each a design-variable mapping."""
    designs = OmegaConf.to_container(cfg.reproduction.designs, resolve=True)
    missing = [k for k in NAMED if k not in designs]
    if missing:
        raise ConfigError(f"reproduction.designs: missing {missing}; need {', '.join(NAMED)}")
    return designs


def _typed(cls, data, where: str):
    """`data` converted to the annotated type `cls` (dataclasses, NamedTuples, floats, dicts),
    or a one-line ConfigError naming the key."""
    if dataclasses.is_dataclass(cls):
        hints = typing.get_type_hints(cls)
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping, got {data!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in data
                   and f.default_factory is dataclasses.MISSING]
        if unknown or missing:
            raise ConfigError(f"{where}: unknown {unknown}, missing {missing}; "
                              f"keys: {', '.join(names)}")
        return cls(**{k: _typed(hints[k], v, f"{where}.{k}") for k, v in data.items()})
    if isinstance(cls, type) and issubclass(cls, tuple):  # Measured, Range
        if not isinstance(data, list | tuple) or len(data) != len(cls._fields):
            raise ConfigError(f"{where}={data!r}: expected [{', '.join(cls._fields)}]")
        return cls(*(_typed(float, v, where) for v in data))
    if typing.get_origin(cls) is dict:
        value_type = typing.get_args(cls)[1]
        return {str(k): _typed(value_type, v, f"{where}.{k}") for k, v in data.items()}
    if cls is float:
        if isinstance(data, bool) or not isinstance(data, int | float):
            raise ConfigError(f"{where}={data!r}: must be a number")
        return float(data)
    raise TypeError(f"{where}: no conversion to {cls}")  # a field type this module lacks

