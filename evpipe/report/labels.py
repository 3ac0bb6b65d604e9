"""Human-readable names, units, number formats and rule colours shared by figures and tables."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

#: name -> (label, unit) for per-design quantities and config paths.
NAMES = {
    "ns": ("cells in series Ns", "–"),
    "np": ("parallel strings Np", "–"),
    "emf": ("EMF constant", "N·m/A"),
    "rg": ("gear ratio Rg", "–"),
    "battery_mass_kg": ("battery mass", "kg"),
    "constraint_violation": ("constraint violation", "–"),
}
#: metric-name suffix -> unit (longest first).
SUFFIXES = (
    ("_wh_per_km", "Wh/km"),
    ("_rad_s", "rad/s"),
    ("_kmh", "km/h"),
    ("_kw", "kW"),
    ("_kg", "kg"),
    ("_km", "km"),
    ("_nm", "N·m"),
    ("_a", "A"),
    ("_s", "s"),
)
#: colours for rules in declared order (matplotlib's tab10 without its grey).
RULE_COLOURS = ("#d62728", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
                "#17becf", "#1f77b4")
PARETO_COLOUR, FEASIBLE_COLOUR, INFEASIBLE_COLOUR = "#1f3a93", "#9ecae1", "#bdbdbd"
BELOW_COLOUR = "#636363"  # Pareto designs that did not reach a test's reference speed


def _split(key: str) -> tuple[str, str]:
    """(scenario or '', name) of a key."""
    scenario, _, name = key.rpartition(".")
    return scenario, name


def unit(key: str) -> str:
    """Unit of a wide key, from its name (`_kmh` -> km/h ...); '–' when dimensionless."""
    _, name = _split(key)
    if key in NAMES:
        return NAMES[key][1]
    return next((u for suffix, u in SUFFIXES if name.endswith(suffix)), "–")


def label(key: str) -> str:
    """Axis label with unit, e.g. 'max_speed: peak power (kW)'."""
    if key in NAMES:
        name, u = NAMES[key]
        return f"{name} ({u})"
    scenario, name = _split(key)
    stem = next((name[: -len(s)] for s, _ in SUFFIXES if name.endswith(s)), name)
    text = stem.replace("_", " ").replace("soc", "SoC").strip()
    return f"{scenario}: {text} ({unit(key)})" if scenario else f"{text} ({unit(key)})"


def fmt(value) -> str:
    """A table cell: integers as such, floats to 4 significant digits, blanks for missing."""
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return f"{value:.0f}" if abs(value) >= 1e4 else f"{value:.4g}"
    return str(value)


def rule_colours(rules: Sequence[str]) -> dict[str, str]:
    """A fixed colour per rule in declared order (same rule, same colour, in every figure)."""
    return {rule: RULE_COLOURS[i % len(RULE_COLOURS)] for i, rule in enumerate(rules)}
