"""Scenario specifications: what to drive (a reference trace on the time grid) and how.

Kinds: `cycle` (a regulatory or csv trace, tracked by the PID), `acceleration` (full demand from
standstill), `max_speed` (a constant reference from standstill, the paper's 120 km/h for 250 s),
`grade` (hold a constant speed on a grade, starting at that speed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from evpipe.components.base import ConfigError, check_value
from evpipe.contract import METRICS
from evpipe.scenarios import cycles

KINDS = ("cycle", "acceleration", "max_speed", "grade")
# Allowed keys per kind with their ranges (unit in the name); `cycle`/`path` are strings.
_RANGES = {
    "duration_s": (1.0, 100000.0, "s"),
    "speed_kmh": (1.0, 400.0, "km/h"),
    "grade_percent": (-30.0, 30.0, "%"),
}
_KEYS = {
    "cycle": {"cycle", "path"},
    "acceleration": {"duration_s"},
    "max_speed": {"speed_kmh", "duration_s"},
    "grade": {"speed_kmh", "grade_percent", "duration_s"},
}


@dataclass(frozen=True)
class Scenario:
    """A reference speed sampled every dt, the road grade, the initial speed and the demand mode."""

    name: str
    kind: str
    speed_ref_mps: np.ndarray
    dt_s: float
    grade_rad: float = 0.0
    speed_init_mps: float = 0.0
    full_demand: bool = False

    @property
    def metrics(self) -> tuple[str, ...]:
        return METRICS[self.kind]


def _number(name: str, spec: Mapping, key: str) -> float:
    low, high, unit = _RANGES[key]
    meta = {"low": low, "high": high, "unit": unit, "integer": False}
    if key not in spec:
        raise ConfigError(
            f"scenario {name}.{key}: missing; must be a number in [{low:g}, {high:g}] {unit}")
    return check_value(f"scenario {name}.{key}", spec[key], meta)


def _on_grid(time_s: np.ndarray, speed_mps: np.ndarray, dt_s: float) -> np.ndarray:
    """Linear interpolation of a trace onto the simulation grid 0, dt, ..., duration."""
    n = int(round(time_s[-1] / dt_s))
    return np.interp(np.arange(n + 1) * dt_s, time_s, speed_mps)


def _constant(speed_mps: float, duration_s: float, dt_s: float) -> np.ndarray:
    return np.full(int(round(duration_s / dt_s)) + 1, speed_mps)


def build(name: str, spec: Mapping, dt_s: float) -> Scenario:
    """Validate one scenario entry of the config and sample it on the time grid."""
    kind = spec.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"scenario {name}.kind={kind!r}: must be one of {', '.join(KINDS)}")
    extra = sorted(set(spec) - _KEYS[kind] - {"kind"})
    if extra:
        allowed = ", ".join(sorted(_KEYS[kind] | {"kind"}))
        raise ConfigError(
            f"scenario {name}.{extra[0]}: unknown key for kind {kind}; allowed: {allowed}")
    if kind == "cycle":
        cycle = _cycle(name, spec)
        return Scenario(name, kind, _on_grid(cycle.time_s, cycle.speed_mps, dt_s), dt_s)
    duration = _number(name, spec, "duration_s")
    if kind == "acceleration":
        return Scenario(name, kind, _constant(0.0, duration, dt_s), dt_s, full_demand=True)
    speed = _number(name, spec, "speed_kmh") / 3.6
    if kind == "max_speed":
        return Scenario(name, kind, _constant(speed, duration, dt_s), dt_s)
    grade = math.atan(_number(name, spec, "grade_percent") / 100.0)
    return Scenario(name, kind, _constant(speed, duration, dt_s), dt_s, grade, speed)


def _cycle(name: str, spec: Mapping) -> cycles.Cycle:
    which = spec.get("cycle")
    if which == "csv":
        if not spec.get("path"):
            raise ConfigError(f"scenario {name}.path: required for cycle csv (a file with time_s "
                              "and speed_mps or speed_kmh)")
        return cycles.load_csv(spec["path"])
    if which not in cycles.CYCLE_NAMES:
        allowed = ", ".join((*cycles.CYCLE_NAMES, "csv"))
        raise ConfigError(f"scenario {name}.cycle={which!r}: unknown cycle; allowed: {allowed}")
    return cycles.load(which)
