"""The digest of evpipe's physics source, numba's on-disk cache keyed by it, and its vector width.

numba's `cache=True` invalidates a function when its own file changes, but not when a function
it calls from another module does (the kernels call the components' functions), so a stale
compiled kernel could survive an edit. Keying the cache folder by the digest of every physics
source file makes any such edit start a fresh cache. The same digest enters `model_hash`, so the
results cache follows the physics too. The folder lives in the package's `__pycache__`, or in the
user's cache folder where the package is read-only (a wheel installed by another user); making a
new one removes the folders of older digests beside it, so caches do not pile up.

numba compiles a kernel on its first use on a machine; while it does, one line on stderr names
the kernel and how long its compilation usually takes (`compile_notice`). The fast strategy uses
two kernels, its quasi-static pass and the forward kernel, and each gets its own line, so the
notice says seconds where only the quasi-static pass is missing. `python -m evpipe.warm`
compiles ahead.

The forward kernel runs designs in SIMD lanes. LLVM's tuning for recent Intel cores prefers
256-bit vectors; on AVX-512 machines evpipe asks for 512-bit ones (8 designs per instruction,
~1.4x faster kernels, measured) by compiling for the host's features minus `prefer-256-bit`.
A user's own NUMBA_CPU_FEATURES or NUMBA_CPU_NAME is left alone.

The kernels' OpenMP threads sleep while they wait for work (OMP_WAIT_POLICY=PASSIVE) instead of
spinning: where other processes share the cores, a spinning thread holds the core that the
thread it waits for needs. A 100 x 100 study at load 2-3 on a 2-core machine took 22 s spinning
and 7-8 s sleeping (measured alternated); on a quiet machine the wall time is the same.
"""

import hashlib
import os
import re
import shutil
import sys
import tempfile
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
PHYSICS = ("sim", "components", "scenarios")
_CACHE_NAME = re.compile(r"numba-[0-9a-f]{16}")
#: Seconds each kernel's first compilation usually takes on a 2-core AMD EPYC with AVX2 (docs
#: "Performance"; after the forward kernel, in the same process, fast and pmsm_abc take ~15 s).
COMPILE_S = {"forward": 290, "fast": 60, "pmsm_abc": 35}
#: The kernel each module's compiled functions belong to (other evpipe modules: the callees of
#: a kernel, or helpers of the strategy being dispatched).
KERNEL_OF = {"evpipe.sim.kernel": "forward", "evpipe.sim.fast": "fast",
             "evpipe.sim.abc": "pmsm_abc"}
announced: set[str] = set()  # the strategies this process has compiled evpipe code for
_variant = [""]  # the strategy being dispatched
_said: set[str] = set()  # the kernels the notice has named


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
    """Keyed cache folder, wide vectors and sleeping worker threads (each unless the user chose
    their own), as environment variables: numba reads them when it is imported, and reloads them
    here when it was imported before evpipe; OpenMP reads its own when the first parallel kernel
    starts its threads."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(_cache_folder())
    _prefer_wide_vectors()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.reload_config()


def _cache_folder(package: Path = PACKAGE) -> Path:
    """The cache folder named by the physics digest: the first writable of the package's
    `__pycache__`, the user's cache folder and the temp folder."""
    name = f"numba-{physics_digest()[:16]}"
    parents = (package / "__pycache__", user_cache(), Path(tempfile.gettempdir()) / "evpipe")
    for parent in parents:
        if _make(parent / name):
            return parent / name
    return parents[-1] / name


def user_cache() -> Path:
    """evpipe's folder in the user's cache: $XDG_CACHE_HOME/evpipe, else ~/.cache/evpipe."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    return (Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache") / "evpipe"


def _make(folder: Path) -> bool:
    """Whether `folder` exists writable (made now if absent, pruning older digests beside it)."""
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        folder.mkdir()
    except FileExistsError:
        pass
    except OSError:
        return False
    else:
        _prune(folder)
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _prune(keep: Path) -> None:
    """Remove the cache folders of other digests beside `keep`."""
    for old in keep.parent.iterdir():
        if old != keep and old.is_dir() and _CACHE_NAME.fullmatch(old.name):
            shutil.rmtree(old, ignore_errors=True)


def _prefer_wide_vectors() -> None:
    """Let LLVM use 512-bit vectors where the CPU has AVX-512 (see the module docstring)."""
    if "NUMBA_CPU_FEATURES" in os.environ or "NUMBA_CPU_NAME" in os.environ:
        return
    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features().flatten()
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"


def compile_notice(variant: str) -> None:
    """Name the strategy about to be dispatched: if numba has to compile evpipe code for it (not
    in the on-disk cache), one line on stderr names the kernel, once per kernel and process."""
    _variant[0] = variant
    _listen()


def usual(variant: str) -> str:
    """How long the variant's first compilation usually takes, for the notice."""
    seconds = COMPILE_S.get(variant)
    if seconds is None:
        return "a few minutes"
    return f"~{seconds} s" if seconds < 100 else f"~{seconds / 60:.0f} min"


@cache
def _listen() -> None:
    """Register, once, the listener numba calls when it compiles (after a cache miss only).

    Only a compilation numba starts from Python counts: the callees compiled inside it belong to
    the same kernel."""
    from numba.core import event

    depth = [0]

    class Notice(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            depth[0] += 1
            func = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
            module = getattr(func, "__module__", None) or ""
            variant = _variant[0]
            if depth[0] > 1 or not variant or not module.startswith("evpipe."):
                return
            kernel = KERNEL_OF.get(module, variant)
            announced.add(variant)
            if kernel not in _said:
                _said.add(kernel)
                print(f"evpipe: compiling the simulation kernel ({kernel}) for this machine, "
                      f"once; usually {usual(kernel)}", file=sys.stderr, flush=True)

        def on_end(self, ev: event.Event) -> None:
            depth[0] -= 1

    event.register("numba:compile", Notice())
