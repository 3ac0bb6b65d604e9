"""Parameter declaration and validation shared by every component."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from evpipe.errors import ConfigError


def param(default: float, low: float, high: float, unit: str, doc: str, integer: bool = False,
          none: float | None = None):
    """A numeric parameter with its unit, allowed closed range and one-line doc.

    `none`: the value a config's `null` stands for (e.g. `math.inf` for "no limit"); without it
    null is refused.
    """
    meta = {"low": low, "high": high, "unit": unit, "doc": doc, "integer": integer, "none": none}
    return dataclasses.field(default=default, metadata=meta)


def numeric_fields(cls) -> list[dataclasses.Field]:
    """The fields of a component that carry a numeric range (the kernel's parameters)."""
    return [f for f in dataclasses.fields(cls) if "low" in f.metadata]


def check_value(key: str, value: Any, meta: Mapping) -> float:
    """Return `value` as float if it lies in the declared range, else raise a one-line error."""
    if value is None and meta.get("none") is not None:
        return meta["none"]
    kind = "an integer" if meta["integer"] else "a number"
    low, high = _bound(meta["low"]), _bound(meta["high"])
    allowed = f"must be {kind} in [{low}, {high}] {meta['unit']}".rstrip()
    if meta.get("none") is not None:
        allowed += " or null"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key}={value!r}: {allowed}")
    if meta["integer"] and float(value) != int(value):
        raise ConfigError(f"{key}={value!r}: {allowed}")
    if not meta["low"] <= value <= meta["high"]:
        raise ConfigError(f"{key}={value!r}: {allowed}")
    return float(value)


def _bound(x: float) -> str:
    """A range bound as written: whole numbers in full (4294967295, not 4.29497e+09)."""
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def build_component(cls, section: str, values: Mapping):
    """Instantiate `cls` from a config mapping, validating every key and range."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"{section}.{unknown[0]}: unknown parameter; allowed: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in values.items():
        meta = fields[name].metadata
        if "low" in meta:
            value = check_value(f"{section}.{name}", value, meta)
            value = int(value) if meta["integer"] and math.isfinite(value) else value
        kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        check(section)
    return obj
