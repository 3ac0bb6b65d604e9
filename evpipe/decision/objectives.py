"""Objectives, candidate matrices and the deterministic ordering every rule shares."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from evpipe.errors import DecisionError
from evpipe.problem import SENSES, Objective

#: Scores closer than this count as a tie (then the tie-break applies).
SCORE_TIE = 1e-12


class NoCandidates(LookupError):
    """No design is left for a rule to choose from (one-line message, meant to be recorded)."""


def objective_key(entry: Mapping) -> str:
    """The wide-column key of an objective/constraint entry ({key} or {scenario, metric})."""
    if entry.get("key"):
        return str(entry["key"])
    if entry.get("scenario") and entry.get("metric"):
        return f"{entry['scenario']}.{entry['metric']}"
    if entry.get("metric"):
        return str(entry["metric"])
    raise DecisionError(f"objective {dict(entry)!r}: needs 'key' or 'scenario' and 'metric'")


def parse_objectives(entries: Iterable) -> list[Objective]:
    """Objectives from config entries ({key, sense} or {scenario, metric, sense}) or Objectives."""
    out = []
    for entry in entries:
        if isinstance(entry, Objective):
            out.append(entry)
            continue
        key, sense = objective_key(entry), str(entry.get("sense", "min"))
        check_sense(f"objective {key}", sense)
        out.append(Objective(key, sense))
    if not out:
        raise DecisionError("objectives: empty; declare at least one {key, sense}")
    return out


def check_sense(where: str, sense: str) -> float:
    """The sign of `sense`, or a one-line error naming `where`."""
    if sense not in SENSES:
        raise DecisionError(f"{where}: sense={sense!r}; allowed: {', '.join(SENSES)}")
    return Objective("", sense).sign


def column(cands: pd.DataFrame, key: str, where: str) -> np.ndarray:
    """Column `key` of the candidates as floats; a one-line error if it is missing or NaN."""
    return no_nan(numbers(cands, key, where), key, where)


def numbers(cands: pd.DataFrame, key: str, where: str) -> np.ndarray:
    """Column `key` as floats (NaN where not a number); a one-line error if it is missing."""
    if key not in cands.columns:
        raise DecisionError(f"{where}: unknown key {key!r}; available: {', '.join(cands.columns)}")
    return pd.to_numeric(cands[key], errors="coerce").to_numpy(dtype=float)


def no_nan(values: np.ndarray, key: str, where: str) -> np.ndarray:
    """`values` unchanged; a one-line error if any is NaN."""
    if np.isnan(values).any():
        raise DecisionError(f"{where}: {key!r} has NaN values; drop failed designs first")
    return values


def minimised(cands: pd.DataFrame, objectives: Sequence[Objective]) -> np.ndarray:
    """The n x m matrix of objectives, each multiplied by its sign so lower is always better."""
    if cands.empty:
        raise NoCandidates("no candidate designs")
    cols = [o.sign * column(cands, o.key, "objective") for o in objectives]
    return np.column_stack(cols)


def normalised(f: np.ndarray) -> np.ndarray:
    """Scale each column to [0, 1] over the candidates; a constant column becomes 0."""
    low, span = f.min(axis=0), np.ptp(f, axis=0)
    return np.divide(f - low, span, out=np.zeros_like(f), where=span > 0)


def ranked(cands: pd.DataFrame, f: np.ndarray, primary: np.ndarray, score: np.ndarray):
    """Candidates ordered by `primary` (lower first), then each objective in declared order
    (already minimised in `f`), then lowest design_id. Returns DataFrame(design_id, score)."""
    ids = cands["design_id"].to_numpy()
    tied = np.round(np.asarray(primary, dtype=float) / SCORE_TIE) * SCORE_TIE
    keys = [ids, *[f[:, j] for j in reversed(range(f.shape[1]))], tied]
    order = np.lexsort(keys)
    return pd.DataFrame({"design_id": ids[order], "score": np.asarray(score, dtype=float)[order]})
