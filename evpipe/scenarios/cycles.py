"""Driving cycles: speed-versus-time traces the simulated vehicle must follow.

NEDC is built from its regulation segment table; WLTC class 3b, UDDS, HWFET and US06 ship as
1 Hz CSV traces in ``evpipe/data/cycles``; ``load_csv`` reads and validates a user trace.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from evpipe.errors import CycleError

KMH_PER_MPS = 3.6

CYCLE_NAMES = ("nedc", "wltc3b", "udds", "hwfet", "us06")

_SHIPPED_FILES = {
    "wltc3b": "wltc_class3b.csv",
    "udds": "udds.csv",
    "hwfet": "hwfet.csv",
    "us06": "us06.csv",
}

# NEDC segment tables after UNECE R101 / R83 Annex 4a (Directive 70/220/EEC as amended).
# Each segment is (duration_s, end_speed_kmh); speed ramps linearly from the previous end speed.
# Gear changes are held at constant speed, except the ECE-15 change at 176-178 s (35 -> 32 km/h).
ECE15_SEGMENTS: tuple[tuple[int, float], ...] = (
    (11, 0),  # 0-11 s idle
    (4, 15),  # accelerate 0 -> 15 km/h
    (8, 15),  # cruise 15 km/h
    (2, 10),  # decelerate 15 -> 10 km/h
    (3, 0),  # decelerate, clutch disengaged, 10 -> 0 km/h
    (21, 0),  # 28-49 s idle
    (5, 15),  # accelerate 0 -> 15 km/h
    (2, 15),  # gear change
    (5, 32),  # accelerate 15 -> 32 km/h
    (24, 32),  # cruise 32 km/h
    (8, 10),  # decelerate 32 -> 10 km/h
    (3, 0),  # decelerate, clutch disengaged, 10 -> 0 km/h
    (21, 0),  # 96-117 s idle
    (5, 15),  # accelerate 0 -> 15 km/h
    (2, 15),  # gear change
    (9, 35),  # accelerate 15 -> 35 km/h
    (2, 35),  # gear change
    (8, 50),  # accelerate 35 -> 50 km/h
    (12, 50),  # cruise 50 km/h
    (8, 35),  # decelerate 50 -> 35 km/h
    (13, 35),  # cruise 35 km/h until 176 s
    (2, 32),  # gear change 176-178 s, 35 -> 32 km/h
    (7, 10),  # decelerate 32 -> 10 km/h
    (3, 0),  # decelerate, clutch disengaged, 10 -> 0 km/h
    (7, 0),  # 188-195 s idle
)

EUDC_SEGMENTS: tuple[tuple[int, float], ...] = (
    (20, 0),  # 0-20 s idle
    (5, 15),  # accelerate 0 -> 15 km/h
    (2, 15),  # gear change
    (9, 35),  # accelerate 15 -> 35 km/h
    (2, 35),  # gear change
    (8, 50),  # accelerate 35 -> 50 km/h
    (2, 50),  # gear change
    (13, 70),  # accelerate 50 -> 70 km/h
    (50, 70),  # cruise 70 km/h
    (8, 50),  # decelerate 70 -> 50 km/h
    (69, 50),  # cruise 50 km/h
    (13, 70),  # accelerate 50 -> 70 km/h
    (50, 70),  # cruise 70 km/h
    (35, 100),  # accelerate 70 -> 100 km/h
    (30, 100),  # cruise 100 km/h
    (20, 120),  # accelerate 100 -> 120 km/h
    (10, 120),  # cruise 120 km/h
    (16, 80),  # decelerate 120 -> 80 km/h
    (8, 50),  # decelerate 80 -> 50 km/h
    (10, 0),  # decelerate, clutch disengaged, 50 -> 0 km/h
    (20, 0),  # 380-400 s idle
)

NEDC_SEGMENTS: tuple[tuple[int, float], ...] = ECE15_SEGMENTS * 4 + EUDC_SEGMENTS


@dataclass(frozen=True)
class Cycle:
    """A speed trace: ``time_s`` strictly increasing from 0, ``speed_mps`` >= 0 (read-only)."""

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray

    def __post_init__(self) -> None:
        label = f"cycle '{self.name}'"
        time_s = _readonly(self.time_s)
        speed_mps = _readonly(self.speed_mps)
        if time_s.ndim != 1 or time_s.shape != speed_mps.shape:
            raise CycleError(
                f"{label}: time_s and speed_mps must be 1-D arrays of equal length, "
                f"got shapes {time_s.shape} and {speed_mps.shape}"
            )
        _check_trace(label, time_s, speed_mps, "speed_mps", lambda i: f"sample {i}")
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "speed_mps", speed_mps)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def distance_m(self) -> float:
        """Distance by the trapezoidal rule, the usual convention for 1 Hz cycle tables."""
        mean_speed_mps = 0.5 * (self.speed_mps[1:] + self.speed_mps[:-1])
        return float(np.sum(np.diff(self.time_s) * mean_speed_mps))

    @property
    def max_speed_mps(self) -> float:
        return float(self.speed_mps.max())


def expand_segments(segments: tuple[tuple[int, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Expand (duration_s, end_speed_kmh) segments from standstill into a 1 Hz trace (s, m/s)."""
    durations_s = np.array([d for d, _ in segments], dtype=float)
    break_t_s = np.concatenate(([0.0], np.cumsum(durations_s)))
    break_v_kmh = np.concatenate(([0.0], [v for _, v in segments]))
    time_s = np.arange(0.0, break_t_s[-1] + 1.0)
    return time_s, np.interp(time_s, break_t_s, break_v_kmh) / KMH_PER_MPS


@lru_cache(maxsize=1)
def nedc() -> Cycle:
    """The New European Driving Cycle: 4 x ECE-15 (195 s each) + EUDC (400 s), 1181 samples."""
    time_s, speed_mps = expand_segments(NEDC_SEGMENTS)
    return Cycle("nedc", time_s, speed_mps)


def load(name: str) -> Cycle:
    """The named built-in cycle, one of ``CYCLE_NAMES``."""
    if name == "nedc":
        return nedc()
    if name not in _SHIPPED_FILES:
        raise CycleError(
            f"scenario cycle '{name}': unknown cycle; allowed: {', '.join(CYCLE_NAMES)}"
        )
    return _load_shipped(name)


@lru_cache(maxsize=len(_SHIPPED_FILES))
def _load_shipped(name: str) -> Cycle:
    data_file = resources.files("evpipe") / "data" / "cycles" / _SHIPPED_FILES[name]
    with resources.as_file(data_file) as path:
        cycle = load_csv(path)
    return Cycle(name, cycle.time_s, cycle.speed_mps)


def load_csv(path: str | Path) -> Cycle:
    """Read a user trace: ``time_s`` and ``speed_mps`` or ``speed_kmh``; other columns ignored."""
    label = f"csv cycle '{path}'"
    table = _read_table(label, Path(path))
    speed_col = _speed_column(label, table)
    time_s = _numeric_column(label, table, "time_s")
    speed = _numeric_column(label, table, speed_col)
    _check_trace(label, time_s, speed, speed_col, lambda i: f"line {i + 2}")
    if speed_col == "speed_kmh":
        speed = speed / KMH_PER_MPS
    return Cycle("csv", time_s, speed)


def _read_table(label: str, path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise CycleError(f"{label}: file not found")
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise CycleError(f"{label}: file is empty; expected a header time_s,speed_mps") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CycleError(f"{label}: not a readable CSV file ({reason})") from None
    table.columns = [str(c).strip() for c in table.columns]
    return table


def _speed_column(label: str, table: pd.DataFrame) -> str:
    speed_cols = [c for c in ("speed_mps", "speed_kmh") if c in table.columns]
    if "time_s" not in table.columns or len(speed_cols) != 1:
        found = ", ".join(table.columns) or "none"
        raise CycleError(
            f"{label}: needs column time_s and exactly one of speed_mps, speed_kmh; found: {found}"
        )
    return speed_cols[0]


def _numeric_column(label: str, table: pd.DataFrame, column: str) -> np.ndarray:
    raw = table[column]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        raise CycleError(
            f"{label}: column {column} must hold finite numbers, found {raw.iloc[i]!r} "
            f"at line {i + 2}"
        )
    return values


def _check_trace(
    label: str,
    time_s: np.ndarray,
    speed: np.ndarray,
    speed_col: str,
    locate: Callable[[int], str],
) -> None:
    """Raise CycleError unless the trace has >= 2 finite samples, time from 0 up, speed >= 0."""
    if time_s.size < 2:
        raise CycleError(f"{label}: needs at least 2 samples, found {time_s.size}")
    for column, values in (("time_s", time_s), (speed_col, speed)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise CycleError(f"{label}: {column} must be finite, found NaN/inf at {locate(bad[0])}")
    if time_s[0] != 0:
        raise CycleError(
            f"{label}: time_s must start at 0, found {time_s[0]:g} at {locate(0)} "
            "(traces are not rebased)"
        )
    bad = np.flatnonzero(np.diff(time_s) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise CycleError(
            f"{label}: time_s must be strictly increasing, found {time_s[i]:g} after "
            f"{time_s[i - 1]:g} at {locate(i)}"
        )
    bad = np.flatnonzero(speed < 0)
    if bad.size:
        i = int(bad[0])
        raise CycleError(f"{label}: {speed_col} must be >= 0, found {speed[i]:g} at {locate(i)}")


def _readonly(values: np.ndarray) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array
