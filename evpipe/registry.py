"""`Registry`: the named kinds of one concept (optimizer kinds, rule kinds, backends, modes).

A registry maps a config value to what it selects. Looking up an unknown name raises the
concept's one-line error listing the names the registry holds, so the list of allowed values is
never typed twice. An entry may be given as "module:attribute" and is then imported on first use
(a mode's module is loaded only when that mode runs).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from evpipe.errors import ConfigError, EvpipeError


class Registry(Mapping[str, Any]):
    """Name -> entry for the config key `key`; unknown names raise `error` (one line)."""

    def __init__(self, key: str, error: type[EvpipeError] = ConfigError):
        self.key, self.error = key, error
        self._entries: dict[str, Any] = {}

    def register(self, name: str, entry: Any = None) -> Callable:
        """Add `entry` under `name`; without an entry, a decorator that adds what it decorates."""
        if name in self._entries:
            raise ValueError(f"{self.key}: {name!r} is registered already")
        if entry is not None:
            self._entries[name] = entry
            return entry

        def add(obj):
            self._entries[name] = obj
            return obj

        return add

    def lookup(self, name: Any, where: str | None = None) -> Any:
        """The entry of `name`, or the one-line error naming `where` (default: the key)."""
        if not isinstance(name, str) or name not in self._entries:
            raise self.error(f"{where or self.key}: unknown {name!r}; allowed: {', '.join(self)}")
        return self[name]

    def __getitem__(self, name: str) -> Any:
        entry = self._entries[name]
        if isinstance(entry, str):
            module, _, attribute = entry.partition(":")
            entry = self._entries[name] = getattr(importlib.import_module(module), attribute)
        return entry

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.key!r}: {', '.join(self)})"
