"""`python -m evpipe.warm [strategy ...]`: compile the simulation kernels before their first use.

numba compiles each kernel variant on its first use on a machine (minutes on 2 cores) and keeps
it in its on-disk cache (evpipe/_source.py). This simulates one design over short scenarios with
each strategy named (all by default), so that later runs start warm; `make install` runs it. Each
variant's seconds are printed, and whether it compiled or came from the cache.
"""

from __future__ import annotations

import sys
import time

import pandas as pd

from evpipe import _source
from evpipe.config import load_config
from evpipe.sim.api import simulate

#: Config overrides selecting each strategy (the names of the compile notice).
STRATEGIES = {
    "forward": ["sim.path=forward"],
    "fast": ["sim.path=fast"],
    "pmsm_abc": ["sim.path=forward", "motor=pmsm_abc"],
}
#: Short scenarios reaching every kernel a strategy dispatches: a grade hold is tracked (the fast
#: path's quasi-static pass), full demand runs forward. The kernels do not depend on durations.
SHORT = ["scenario=[]", "performance=[grade,acceleration]", "performance.grade.duration_s=2",
         "performance.acceleration.duration_s=2"]
DESIGN = pd.DataFrame([{"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}])


def warm(strategy: str) -> tuple[float, bool]:
    """Simulate the short scenarios with `strategy`: (wall seconds, whether it compiled)."""
    cfg = load_config([*STRATEGIES[strategy], *SHORT])
    start = time.perf_counter()
    simulate(cfg, DESIGN)
    return time.perf_counter() - start, strategy in _source.announced


def main(argv: list[str] | None = None) -> int:
    names = sys.argv[1:] if argv is None else argv
    if names in (["-h"], ["--help"]):
        print(f"usage: python -m evpipe.warm [{' | '.join(STRATEGIES)} ...]\n\n{__doc__}")
        return 0
    unknown = [n for n in names if n not in STRATEGIES]
    if unknown:
        print(f"evpipe.warm: unknown strategy {unknown[0]!r}; choose from "
              f"{', '.join(STRATEGIES)}", file=sys.stderr)
        return 2
    for name in names or STRATEGIES:
        seconds, compiled = warm(name)
        print(f"{name}: {seconds:.1f} s ({'compiled' if compiled else 'cached'})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
