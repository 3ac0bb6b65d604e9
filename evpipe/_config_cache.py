"""The composed-config cache: Hydra composes evpipe's config tree in 0.5-1 s, the same config
unpickled loads in ~10 ms, so `load_config` keeps each composition it makes.

An entry is keyed by sha256 of every file under the config tree (path and bytes), the config
name, the overrides in order, the versions of hydra-core, omegaconf, evpipe and Python, and the
installed Hydra plugins; it holds the composed DictConfig pickled (interpolations unresolved,
flags kept), in `user_cache()/config`, written atomically; the newest `KEEP` entries are kept.
An entry that cannot be read is recomposed. Nothing is cached with EVPIPE_CONFIG_CACHE=0, with
an override of `hydra.searchpath`, when the process has put configs of its own into Hydra's
ConfigStore, or when the composition read a config source other than evpipe's tree and Hydra's
own package (whose files the hydra-core version stands for).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from evpipe._source import user_cache

KEEP = 64  # entries kept, ~25 kB each
SUFFIX = ".pickle"
STALE_S = 600  # a write takes milliseconds: an older temporary file was left by a killed one


def folder() -> Path:
    """Where the entries live: evpipe's folder in the user's cache (shared with numba's cache
    of a read-only install)."""
    return user_cache() / "config"


def usable(overrides: Sequence[str]) -> bool:
    """Whether a composition with these overrides may come from, and go to, the cache."""
    if os.environ.get("EVPIPE_CONFIG_CACHE") == "0":
        return False
    if any("hydra.searchpath" in o for o in overrides):
        return False
    store = sys.modules.get("hydra.core.config_store")  # absent: nothing was registered
    return store is None or set(store.ConfigStore.instance().repo) <= {
        "hydra", "_dummy_empty_config_.yaml"}


def key(conf_dir: Path, config_name: str, overrides: Sequence[str]) -> str:
    """sha256 of everything a composition depends on (module docstring)."""
    import importlib.metadata

    import omegaconf

    import evpipe

    h = hashlib.sha256()
    for part in (str(conf_dir), config_name, *overrides, importlib.metadata.version("hydra-core"),
                 omegaconf.__version__, evpipe.__version__, sys.version, *_plugins()):
        h.update(part.encode() + b"\0")
    for path in sorted(conf_dir.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            data = path.read_bytes()
            h.update(f"{path.relative_to(conf_dir)}\0{len(data)}\0".encode() + data)
    return h.hexdigest()


def _plugins() -> list[str]:
    """The installed Hydra plugins, with their files' times: a plugin may add config sources."""
    spec = importlib.util.find_spec("hydra_plugins")
    found = []
    for place in (spec.submodule_search_locations or []) if spec else []:
        try:
            with os.scandir(place) as entries:
                found += [f"{e.path}:{e.stat(follow_symlinks=False).st_mtime_ns}"
                          for e in entries]
        except OSError:  # a search location that is gone adds no plugin
            pass
    return sorted(found)


def read(name: str) -> DictConfig | None:
    """The cached config of key `name`, or None when absent or unreadable."""
    path = folder() / (name + SUFFIX)
    try:
        cfg = pickle.loads(path.read_bytes())
    except Exception:  # absent, truncated, or written by another library version
        return None
    if not isinstance(cfg, DictConfig):
        return None
    try:
        os.utime(path)  # the newest are kept: a hit counts as new
    except OSError:
        pass
    return cfg


def write(name: str, cfg: DictConfig) -> None:
    """Store `cfg` under key `name` atomically, then prune to the newest `KEEP`; a cache folder
    that cannot be written leaves the config uncached."""
    place = folder()
    try:
        place.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=place, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as out:
                pickle.dump(cfg, out, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, place / (name + SUFFIX))
        except BaseException:
            os.unlink(tmp)
            raise
        _prune(place)
    except OSError:
        pass


def _prune(place: Path) -> None:
    """Remove all but the newest `KEEP` entries, and partial writes older than `STALE_S`."""
    entries, now_ns = [], time.time_ns()
    for path in place.iterdir():
        try:
            mtime_ns = path.stat().st_mtime_ns
        except FileNotFoundError:  # pruned by another process meanwhile
            continue
        if path.suffix == SUFFIX:
            entries.append((mtime_ns, path))
        elif path.suffix == ".tmp" and now_ns - mtime_ns > STALE_S * 1e9:
            path.unlink(missing_ok=True)  # its writer was killed
    for _, path in sorted(entries, reverse=True)[KEEP:]:
        path.unlink(missing_ok=True)


def only_known_sources(sources: Sequence[tuple[str, str]], conf_dir: Path) -> bool:
    """Whether a composition's config sources (scheme, path) are only evpipe's tree, Hydra's own
    package and the ConfigStore: the ones the key covers."""
    known = {("pkg", "hydra.conf"), ("file", str(conf_dir)), ("structured", "")}
    return set(sources) <= known
