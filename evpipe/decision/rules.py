"""Decision rules: pure functions that rank candidate designs, best first.

Every rule takes a wide DataFrame of candidates (a `design_id` column plus one column per key)
and the objectives, and returns DataFrame(design_id, score) ordered best first. Ties on the
rule's criterion are broken by the objectives in declared order (each in its sense), then by
the lowest design_id, so a rule always gives the same answer for the same candidates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from evpipe.decision.objectives import (
    NoCandidates,
    Objective,
    check_sense,
    column,
    minimised,
    no_nan,
    normalised,
    numbers,
    ranked,
)
from evpipe.errors import DecisionError
from evpipe.registry import Registry

#: rule kinds available to `conf/decision/<rule>.yaml` (`kind: ...`)
KINDS = Registry("decision.<rule>.kind", DecisionError)


@KINDS.register("extreme")
def extreme(cands: pd.DataFrame, objectives: Sequence[Objective], key: str, sense: str = "min"):
    """Best value of one key (score = that value); `key` need not be an objective."""
    f = minimised(cands, objectives)
    values = column(cands, key, f"extreme key {key}")
    return ranked(cands, f, check_sense(f"extreme key {key}", sense) * values, values)


def min_battery_mass(cands: pd.DataFrame, objectives: Sequence[Objective]):
    """The paper's first pick: priority to the lightest battery."""
    return extreme(cands, objectives, "battery_mass_kg", "min")


def min_gear_ratio(cands: pd.DataFrame, objectives: Sequence[Objective]):
    """The paper's second pick: priority to the smallest gearbox (lowest gear ratio)."""
    return extreme(cands, objectives, "rg", "min")


def _weights(objectives: Sequence[Objective], weights: Mapping | None, where: str) -> np.ndarray:
    """Weights in objective order (1 each by default, 0 for objectives not named)."""
    if not weights:
        return np.ones(len(objectives))
    keys = [o.key for o in objectives]
    unknown = sorted(set(weights) - set(keys))
    if unknown:
        allowed = ", ".join(keys)
        raise DecisionError(f"{where}.weights: unknown key {unknown[0]!r}; allowed: {allowed}")
    w = np.array([float(weights.get(k, 0.0)) for k in keys])
    if (w < 0).any() or not np.isfinite(w).all() or w.sum() <= 0:
        raise DecisionError(f"{where}.weights: must be finite, >= 0, not all 0; got {weights}")
    return w / w.sum()


@KINDS.register("weighted_sum")
def weighted_sum(
    cands: pd.DataFrame, objectives: Sequence[Objective], weights: Mapping | None = None
):
    """Lowest weighted sum of objectives min-max normalised over the candidates."""
    f = minimised(cands, objectives)
    score = normalised(f) @ _weights(objectives, weights, "weighted_sum")
    return ranked(cands, f, score, score)


@KINDS.register("topsis")
def topsis(
    cands: pd.DataFrame, objectives: Sequence[Objective], weights: Mapping | None = None
):
    """Highest TOPSIS closeness (vector-normalised, weighted; 1 = at the ideal point)."""
    f = minimised(cands, objectives)
    norm = np.linalg.norm(f, axis=0)
    v = np.divide(f, norm, out=np.zeros_like(f), where=norm > 0) * _weights(
        objectives, weights, "topsis"
    )
    d_best = np.linalg.norm(v - v.min(axis=0), axis=1)
    d_worst = np.linalg.norm(v - v.max(axis=0), axis=1)
    total = d_best + d_worst
    closeness = np.divide(d_worst, total, out=np.zeros_like(total), where=total > 0)
    return ranked(cands, f, -closeness, closeness)


@KINDS.register("knee")
def knee(cands: pd.DataFrame, objectives: Sequence[Objective]):
    """Largest distance below the hyperplane through the individual best designs (Das 1999),
    in normalised objectives (score = that distance). When those designs do not span a plane
    with positive normal, the plane sum(f) = 1 is used instead."""
    f = minimised(cands, objectives)
    n = normalised(f)
    corners = [ranked(cands, f, n[:, j], n[:, j])["design_id"].iloc[0] for j in range(f.shape[1])]
    rows = cands["design_id"].to_numpy()
    e = np.vstack([n[np.flatnonzero(rows == c)[0]] for c in corners])
    w, *_ = np.linalg.lstsq(e, np.ones(len(corners)), rcond=None)
    if not np.isfinite(w).all() or (w <= 0).any() or np.linalg.matrix_rank(e) < len(corners):
        w = np.ones(f.shape[1])
    distance = (1.0 - n @ w) / np.linalg.norm(w)
    return ranked(cands, f, -distance, distance)


def _level(entry: Mapping, objectives: Sequence[Objective]) -> tuple[str, float, float, float]:
    """(key, sign, abs_tol, rel_tol) of a lexicographic level; sense defaults to the objective's."""
    key = entry.get("key")
    if not key:
        raise DecisionError(f"lexicographic.order entry {dict(entry)!r}: needs 'key'")
    known = {o.key: o.sense for o in objectives}
    sense = entry.get("sense", known.get(key))
    if sense is None:
        raise DecisionError(f"lexicographic.order {key}: not an objective; give 'sense' (min|max)")
    abs_tol, rel_tol = float(entry.get("abs_tol", 0.0)), float(entry.get("rel_tol", 0.0))
    if abs_tol < 0 or rel_tol < 0:
        raise DecisionError(f"lexicographic.order {key}: abs_tol and rel_tol must be >= 0")
    return key, check_sense(f"lexicographic.order {key}", sense), abs_tol, rel_tol


def _lexi_pick(alive: np.ndarray, ids: np.ndarray, objectives, levels, values) -> int:
    """Position of the design one pass picks among the `alive` positions: keep the designs
    within tolerance of the best at each level, then take the best on the levels in order."""
    keep = alive
    for key, sign, abs_tol, rel_tol in levels:
        v = sign * values(key, f"lexicographic.order {key}", keep)
        best = v.min()
        keep = keep[v <= best + max(abs_tol, rel_tol * abs(best))]
    f = np.column_stack([o.sign * values(o.key, "objective", keep) for o in objectives])
    primary = np.column_stack([s * values(k, k, keep) for k, s, _, _ in levels])
    order = np.lexsort([ids[keep], *f.T[::-1], *primary.T[::-1]])
    return keep[order[0]]


def _column_values(cands: pd.DataFrame):
    """values(key, where, rows): column `key` at positions `rows`, checked like `column` (each
    column is converted once, so a rule's many passes stay cheap)."""
    converted: dict[str, np.ndarray] = {}

    def values(key: str, where: str, rows: np.ndarray) -> np.ndarray:
        if key not in converted:
            converted[key] = numbers(cands, key, where)
        return no_nan(converted[key][rows], key, where)

    return values


@KINDS.register("lexicographic")
def lexicographic(cands: pd.DataFrame, objectives: Sequence[Objective], order: Sequence[Mapping]):
    """Objectives in priority order, each with a tolerance: at every level keep the designs
    within max(abs_tol, rel_tol * |best|) of the best, then take the best on the levels in order.
    Rank k is the pick among the candidates left after removing ranks 1..k-1.
    Score = the first level's value."""
    if not order:
        raise DecisionError("lexicographic.order: empty; list {key, abs_tol, rel_tol} entries")
    levels = [_level(e, objectives) for e in order]
    if cands.empty:
        raise NoCandidates("no candidate designs")
    ids, values = cands["design_id"].to_numpy(), _column_values(cands)
    alive, picks = np.arange(len(cands)), []
    while len(alive):
        picks.append(ids[_lexi_pick(alive, ids, objectives, levels, values)])
        alive = alive[ids[alive] != picks[-1]]
    by_id = cands.set_index("design_id")[levels[0][0]]
    return pd.DataFrame({"design_id": picks, "score": by_id.loc[picks].to_numpy(dtype=float)})

