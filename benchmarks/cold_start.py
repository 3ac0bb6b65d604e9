"""Cold start: wall time of `python -m evpipe +experiment=paper_default` with numba's cache empty,
then cached, and from process start to the end of the first simulation when cached.

Each run is a fresh process with a temporary numba cache folder (NUMBA_CACHE_DIR) and a temporary
DuckDB file, so the checkout's own cache is neither used nor touched; `--warm` instead runs the
cached cases on the checkout's own cache (filled by `python -m evpipe.warm`) and skips the cold
run. The cached cases run `--repeat` times (median and range): the machine's load moves them.
The first simulation is timed from just before the process is started to the end of its first
`evpipe.simulate` (interpreter exit excluded), with its phases and the process's CPU seconds.
`--variants` also times `python -m evpipe.warm <strategy>` into an empty cache for each strategy
(its compile time). Prints the machine, a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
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
#: Prints the wall clock at each phase's end and the CPU seconds, as one JSON line.
FIRST_SIM = (
    "import time; t = [time.time()]; import evpipe, pandas as pd; t.append(time.time()); "
    "cfg = evpipe.load_config(['+experiment=paper_default']); t.append(time.time()); "
    "evpipe.simulate(cfg, pd.DataFrame([{'ns': 80, 'np': 5, 'emf': 1.0, 'rg': 6.0}])); "
    "t.append(time.time()); import json, resource; r = resource.getrusage(resource.RUSAGE_SELF); "
    "print(json.dumps({'t': t, 'cpu_s': r.ru_utime + r.ru_stime}))")
PHASES = ("interpreter", "import", "config", "simulate")


def timed(args: list[str], cache: Path | None, cwd: Path) -> tuple[float, str, str]:
    """Wall clock before the process starts, and its stdout and stderr. `cache` is numba's
    cache folder (None: the checkout's own)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    start = time.time()
    done = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True)
    if done.returncode:
        sys.exit(f"{' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return start, done.stdout, done.stderr


def whole_run(args: list[str], cache: Path | None, cwd: Path) -> dict:
    """Seconds of one process, start to exit, and its compile notices."""
    start, _, err = timed(args, cache, cwd)
    return {"seconds": time.time() - start, "notices": err.count(NOTICE)}


def first_simulation(cache: Path | None, cwd: Path) -> dict:
    """Seconds from process start to the end of the first simulation, split into phases."""
    start, out, err = timed(["-c", FIRST_SIM], cache, cwd)
    found = json.loads(out.splitlines()[-1])
    ends = [start, *found["t"]]
    phases = {p: ends[i + 1] - ends[i] for i, p in enumerate(PHASES)}
    return {"seconds": ends[-1] - start, "notices": err.count(NOTICE), "cpu_s": found["cpu_s"],
            **phases}


def summary(case: str, runs: list[dict]) -> dict:
    """Median of each figure over the runs, and the range of the seconds."""
    seconds = [r["seconds"] for r in runs]
    row = {"case": case, "runs": len(runs), "range_s": f"{min(seconds):.2f}-{max(seconds):.2f}"}
    for key in runs[0]:
        row[key] = round(statistics.median(r[key] for r in runs), 2)
    row["notices"] = max(r["notices"] for r in runs)
    return row


def measure(variants: bool, repeat: int, warm: bool) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="evpipe-cold-") as tmp:
        tmp = Path(tmp)
        cache = None if warm else tmp / "numba"
        run = ["-m", "evpipe", "+experiment=paper_default"]

        def study(i: int) -> dict:
            return whole_run([*run, f"db.url=duckdb:///{tmp}/bench{i}.duckdb",
                              f"hydra.run.dir={tmp}/run{i}"], cache, tmp)

        if not warm:
            rows.append(summary("paper_default cold", [study(0)]))
        rows.append(summary("paper_default cached", [study(i + 1) for i in range(repeat)]))
        rows.append(summary("first simulation cached",
                            [first_simulation(cache, tmp) for _ in range(repeat)]))
        for name in STRATEGIES if variants else ():
            rows.append(summary(f"warm {name} cold",
                                [whole_run(["-m", "evpipe.warm", name], tmp / name, tmp)]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", action="store_true",
                        help="also time each strategy's compilation into an empty cache")
    parser.add_argument("--repeat", type=int, default=5, help="runs of each cached case")
    parser.add_argument("--warm", action="store_true",
                        help="cached cases on the checkout's own numba cache; no cold run")
    args = parser.parse_args()
    info = machine()
    print(describe(info))
    rows = measure(args.variants, args.repeat, args.warm)
    print(tabulate(rows, headers="keys", tablefmt="github", missingval=""))
    by_case = {r["case"]: r for r in rows}
    if any(r["notices"] for r in rows if "cached" in r["case"]):
        print("warning: a cached case compiled (run `python -m evpipe.warm` first for --warm)")
    first = by_case["first simulation cached"]
    print(json.dumps({"benchmark": "cold_start",
                      "cold_s": by_case.get("paper_default cold", {}).get("seconds"),
                      "cached_s": by_case["paper_default cached"]["seconds"],
                      "first_simulation_cached_s": first["seconds"],
                      "first_simulation_phases_s": {p: first[p] for p in PHASES},
                      "first_simulation_cpu_s": first["cpu_s"], "repeat": args.repeat,
                      "variants_cold_s": {n: by_case[f"warm {n} cold"]["seconds"]
                                          for n in STRATEGIES if f"warm {n} cold" in by_case},
                      "target_cold_s": 20, "target_first_simulation_s": 2,
                      **info, "load_avg_1min_end": round(os.getloadavg()[0], 2)}))


if __name__ == "__main__":
    main()
