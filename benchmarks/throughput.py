"""Throughput: full evaluations of the paper's study (NEDC + acceleration + max_speed) per second.

`python benchmarks/throughput.py --batch 10000 --json` prints a table, then one JSON line whose
`designs_per_s` is the fast path over designs drawn uniformly from the Table 1 box.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tabulate import tabulate

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hydra import compose, initialize_config_dir  # noqa: E402
from machine import machine  # noqa: E402,F401  (benchmarks/machine.py; re-exported for the others)

import evpipe  # noqa: E402

#: Design boxes: the paper's Table 1 (uniform) and the neighbourhood of its feasible designs.
BOXES = {
    "table1": {"ns": (1, 100), "np": (1, 10), "emf": (0.1, 2.0), "rg": (1.0, 12.0)},
    "feasible": {"ns": (60, 100), "np": (3, 10), "emf": (0.1, 1.2), "rg": (3.0, 6.0)},
}


def config(*overrides: str):
    """The project's composed config (the paper's study: NEDC, acceleration, max_speed)."""
    conf = os.environ.get("EVPIPE_CONF_TMP", str(ROOT / "evpipe" / "conf"))
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def designs(n: int, box: str = "table1", seed: int = 0) -> pd.DataFrame:
    """n random designs, integers for ns and np, uniform in the chosen box."""
    rng = np.random.default_rng(seed)
    b = BOXES[box]
    return pd.DataFrame({"ns": rng.integers(b["ns"][0], b["ns"][1] + 1, n),
                         "np": rng.integers(b["np"][0], b["np"][1] + 1, n),
                         "emf": rng.uniform(*b["emf"], n), "rg": rng.uniform(*b["rg"], n)})


def timed(cfg, table: pd.DataFrame, repeat: int = 1) -> float:
    """Best wall time [s] of evpipe.simulate over `repeat` runs (after a warm-up call)."""
    evpipe.simulate(cfg, table.iloc[:2])
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        evpipe.simulate(cfg, table)
        best = min(best, time.perf_counter() - start)
    return best


def measure(batches: list[int], paths: list[str], boxes: list[str]) -> list[dict]:
    rows = []
    for box in boxes:
        for path in paths:
            cfg = config(f"sim.path={path}")
            for n in batches:
                seconds = timed(cfg, designs(n, box), repeat=3 if n <= 1000 else 1)
                rows.append({"box": box, "path": path, "batch": n, "seconds": round(seconds, 4),
                             "designs_per_s": round(n / seconds, 1)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 100, 1000, 10000])
    parser.add_argument("--path", nargs="+", default=["fast", "forward"],
                        choices=["fast", "forward"])
    parser.add_argument("--box", nargs="+", default=list(BOXES), choices=list(BOXES))
    parser.add_argument("--json", action="store_true", help="print the JSON line at the end")
    args = parser.parse_args()
    rows = measure(args.batch, args.path, args.box)
    print(tabulate(rows, headers="keys", tablefmt="github"))
    head = [r for r in rows if r["box"] == args.box[0] and r["path"] == args.path[0]][-1]
    if args.json:
        print(json.dumps({"benchmark": "throughput", "designs_per_s": head["designs_per_s"],
                          "batch": head["batch"], "path": head["path"], "box": head["box"],
                          "target_designs_per_s": 20000, "rows": rows, **machine()}))


if __name__ == "__main__":
    main()
