"""Design identity: which stored design a new evaluation may reuse.

A design is identified by its design variables (the aliases of `evpipe.contract.ALIASES` as
columns, every other varied parameter in canonical `params_json`) under one `model_hash`. When
several stored designs share a key, the cache reuses an ok design over a failed one, then the
oldest (lowest design_id): `preference` says so, once, and `CacheIndex` applies it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from evpipe.contract import ALIASES, INTEGER_ALIASES

#: the columns of a design's cache key
DESIGN_KEYS = (*ALIASES, "params_json")


def params_json(params) -> str:
    """Canonical JSON of the non-alias design variables (sorted keys), '{}' when there are none.

    Canonical so that the evaluation cache can compare it as text.
    """
    if params is None or (isinstance(params, float) and math.isnan(params)):
        return "{}"
    if isinstance(params, str):
        params = json.loads(params)
    if not isinstance(params, Mapping):
        raise ValueError(f"designs.params must be a dict of dotted path -> value, got {params!r}")
    clean = {str(k): v.item() if isinstance(v, np.generic) else v for k, v in params.items()}
    return json.dumps(clean, sort_keys=True, separators=(",", ":"))


def _integers(values: pd.Series, name: str) -> pd.Series:
    if isinstance(values.dtype, np.dtype) and values.dtype.kind in "iu":
        return values.astype("int64")  # already whole numbers (the evaluator's case)
    numeric = pd.to_numeric(values, errors="coerce")
    bad = numeric.isna() | (numeric != numeric.round())
    if bad.any():
        raise ValueError(f"designs.{name} must be whole numbers, got {values[bad].iloc[0]!r}")
    return numeric.astype("int64")


def design_keys(frame: pd.DataFrame) -> pd.DataFrame:
    """The cache key columns (DESIGN_KEYS) of a designs/variables frame; its `params` column
    (a dict of the other varied parameters per row) becomes params_json."""
    missing = [c for c in ALIASES if c not in frame.columns]
    if missing:
        raise ValueError(f"designs frame lacks column(s) {missing}; needs {', '.join(ALIASES)}")
    params = frame["params"] if "params" in frame.columns else pd.Series(None, index=frame.index)
    keys = {
        a: _integers(frame[a], a) if a in INTEGER_ALIASES
        else pd.to_numeric(frame[a]).astype("float64")
        for a in ALIASES
    }
    keys["params_json"] = pd.Series([params_json(p) for p in params], index=frame.index,
                                    dtype=object)
    return pd.DataFrame(keys, index=frame.index)


def key_tuples(keys: pd.DataFrame) -> list[tuple]:
    """The cache key of each row of a DESIGN_KEYS frame, as a tuple of Python values."""
    return list(zip(*(keys[c].tolist() for c in DESIGN_KEYS), strict=True))


def preference(status: str, design_id: int) -> tuple[bool, int]:
    """Sort key of a stored design for the cache: an ok design first, then the oldest."""
    return status != "ok", int(design_id)


class CacheIndex:
    """Design key -> the stored design the cache reuses for it (by `preference`)."""

    def __init__(self) -> None:
        self._best: dict[tuple, tuple[bool, int]] = {}

    def add(self, keys: Iterable[tuple], design_ids: Iterable[int],
            statuses: Iterable[str]) -> None:
        """Index stored designs: their keys, ids and statuses."""
        for key, design_id, status in zip(keys, design_ids, statuses, strict=True):
            candidate = preference(status, design_id)
            known = self._best.get(key)
            if known is None or candidate < known:
                self._best[key] = candidate

    def renumber(self, moved: Mapping[int, int]) -> None:
        """Follow designs whose design_id changed ({old: new}, order kept)."""
        for key, (bad, design_id) in self._best.items():
            if design_id in moved:
                self._best[key] = (bad, moved[design_id])

    def lookup(self, keys: Iterable[tuple]) -> list[int | None]:
        """The design_id to reuse for each key (None: never stored)."""
        return [None if (found := self._best.get(k)) is None else found[1] for k in keys]
