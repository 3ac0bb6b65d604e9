"""The digest of evpipe's physics source, numba's on-disk cache keyed by it, and its vector width.

numba's `cache=True` invalidates a function when its own file changes, but not when a function
it calls from another module does (the kernels call the components' functions), so a stale
compiled kernel could survive an edit. Keying the cache folder by the digest of every physics
source file makes any such edit start a fresh cache. The same digest enters `model_hash`, so the
results cache follows the physics too.

The forward kernel runs designs in SIMD lanes. LLVM's tuning for recent Intel cores prefers
256-bit vectors; on AVX-512 machines evpipe asks for 512-bit ones (8 designs per instruction,
~1.4x faster kernels, measured) by compiling for the host's features minus `prefer-256-bit`.
A user's own NUMBA_CPU_FEATURES or NUMBA_CPU_NAME is left alone.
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


def configure_numba() -> None:
    """Keyed cache folder and wide vectors (each unless the user chose their own), then reload."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(_cache_folder())
    _prefer_wide_vectors()
    import numba

    numba.config.reload_config()


def _cache_folder() -> Path:
    """The cache folder named by the physics digest, in the package or the user's cache."""
    folder = PACKAGE / "__pycache__" / f"numba-{physics_digest()[:16]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only install: fall back to the user's cache folder
        folder = Path.home() / ".cache" / "evpipe" / f"numba-{physics_digest()[:16]}"
        folder.mkdir(parents=True, exist_ok=True)
    return folder


def _prefer_wide_vectors() -> None:
    """Let LLVM use 512-bit vectors where the CPU has AVX-512 (see the module docstring)."""
    if "NUMBA_CPU_FEATURES" in os.environ or "NUMBA_CPU_NAME" in os.environ:
        return
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features().flatten()
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
