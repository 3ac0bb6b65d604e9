"""The digest of evpipe's physics source, and numba's on-disk cache keyed by it.

numba's `cache=True` invalidates a function when its own file changes, but not when a function
it calls from another module does (the kernels call the components' functions), so a stale
compiled kernel could survive an edit. Keying the cache folder by the digest of every physics
source file makes any such edit start a fresh cache. The same digest enters `model_hash`, so the
results cache follows the physics too.
"""

import hashlib
import os
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
PHYSICS = ("sim", "components", "scenarios")


@cache
def physics_digest() -> str:
    """sha256 over the physics modules' source, in a fixed order."""
    h = hashlib.sha256()
    for sub in PHYSICS:
        for path in sorted((PACKAGE / sub).glob("*.py")):
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def use_keyed_numba_cache() -> None:
    """Point numba's cache at a folder named by the physics digest (unless the user set one)."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    folder = PACKAGE / "__pycache__" / f"numba-{physics_digest()[:16]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only install: fall back to the user's cache folder
        folder = Path.home() / ".cache" / "evpipe" / f"numba-{physics_digest()[:16]}"
        folder.mkdir(parents=True, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    import numba

    numba.config.reload_config()
