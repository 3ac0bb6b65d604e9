"""Filters applied before a rule: strings like `max_speed.soc_end >= 0.74`."""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Iterable

import pandas as pd

from evpipe.errors import DecisionError

OPS = {">=": operator.ge, "<=": operator.le, ">": operator.gt, "<": operator.lt,
       "==": operator.eq, "!=": operator.ne}
_FILTER = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*(>=|<=|==|!=|>|<)\s*(\S+)\s*$")


def parse_filter(text: str) -> tuple[str, str, float]:
    """(key, op, value) of one filter, or a one-line error saying the allowed form."""
    match = _FILTER.match(str(text))
    try:
        if not match or not math.isfinite(float(match[3])):
            raise ValueError
        return match[1], match[2], float(match[3])
    except ValueError:
        raise DecisionError(
            f"decision filter {text!r}: expected '<key> <op> <number>' with a finite number, op "
            f"one of {', '.join(OPS)}"
        ) from None


def apply_filters(cands: pd.DataFrame, filters: Iterable[str]) -> pd.DataFrame:
    """The candidates passing every filter (NaN values never pass)."""
    for text in filters or ():
        key, op, value = parse_filter(text)
        if key not in cands.columns:
            have = ", ".join(cands.columns)
            raise DecisionError(f"decision filter {text!r}: unknown key {key!r}; available: {have}")
        values = pd.to_numeric(cands[key], errors="coerce")
        cands = cands[(OPS[op](values, value) & values.notna()).to_numpy(dtype=bool)]
    return cands
