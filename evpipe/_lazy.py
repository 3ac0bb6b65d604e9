"""Public names of a package imported on first use (PEP 562), so that importing it stays light."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_names(namespace: dict, api: dict[str, str]) -> tuple[Callable, Callable]:
    """`__getattr__` and `__dir__` for the module of `namespace` (its globals), whose names in
    `api` (name -> the module defining it) are imported when first read."""
    module = namespace["__name__"]

    def __getattr__(name: str):
        if name not in api:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(api[name]), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *api})

    return __getattr__, __dir__
