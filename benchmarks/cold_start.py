"""Cold start: wall time of `python -m evpipe +experiment=paper_default` with numba's cache empty,
then cached, and from process start to the first simulation when cached.

Each run is a fresh process with a temporary numba cache folder (NUMBA_CACHE_DIR) and a temporary
DuckDB file, so the checkout's own cache is neither used nor touched. `--variants` also times
`python -m evpipe.warm <strategy>` into an empty cache for each strategy (its compile time).
Prints the machine, a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tabulate import tabulate

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from machine import describe, machine  # noqa: E402  (benchmarks/machine.py)

from evpipe.warm import STRATEGIES  # noqa: E402

NOTICE = "evpipe: compiling the simulation kernel"
FIRST_SIM = ("import time; t = time.perf_counter(); import evpipe, pandas as pd; "
             "evpipe.simulate(evpipe.load_config(['+experiment=paper_default']), "
             "pd.DataFrame([{'ns': 80, 'np': 5, 'emf': 1.0, 'rg': 6.0}]))")


def timed(args: list[str], cache: Path, cwd: Path) -> tuple[float, int]:
    """Wall seconds of one process run with `cache` as numba's cache, and its notice lines."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True)
    seconds = time.perf_counter() - start
    if done.returncode:
        sys.exit(f"{' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return seconds, done.stderr.count(NOTICE)


def measure(variants: bool) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="evpipe-cold-") as tmp:
        tmp = Path(tmp)
        run = ["-m", "evpipe", "+experiment=paper_default"]
        for i, case in enumerate(("cold", "cached")):
            seconds, notices = timed([*run, f"db.url=duckdb:///{tmp}/bench{i}.duckdb",
                                      f"hydra.run.dir={tmp}/run{i}"], tmp / "numba", tmp)
            rows.append({"case": f"paper_default {case}", "seconds": seconds,
                         "notices": notices})
        seconds, notices = timed(["-c", FIRST_SIM], tmp / "numba", tmp)
        rows.append({"case": "first simulation cached", "seconds": seconds, "notices": notices})
        for name in STRATEGIES if variants else ():
            seconds, notices = timed(["-m", "evpipe.warm", name], tmp / name, tmp)
            rows.append({"case": f"warm {name} cold", "seconds": seconds, "notices": notices})
    return [{**r, "seconds": round(r["seconds"], 2)} for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", action="store_true",
                        help="also time each strategy's compilation into an empty cache")
    args = parser.parse_args()
    info = machine()
    print(describe(info))
    rows = measure(args.variants)
    print(tabulate(rows, headers="keys", tablefmt="github"))
    seconds = {r["case"]: r["seconds"] for r in rows}
    print(json.dumps({"benchmark": "cold_start", "cold_s": seconds["paper_default cold"],
                      "cached_s": seconds["paper_default cached"],
                      "first_simulation_cached_s": seconds["first simulation cached"],
                      "variants_cold_s": {n: seconds[f"warm {n} cold"] for n in STRATEGIES
                                          if f"warm {n} cold" in seconds},
                      "target_cold_s": 20, "target_first_simulation_s": 2, **info}))


if __name__ == "__main__":
    main()
