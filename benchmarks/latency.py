"""Latency: wall time of one design's full evaluation (the paper's default design, its study)."""

from __future__ import annotations

import json
import statistics
import time

import pandas as pd
from tabulate import tabulate
from throughput import config, machine

import evpipe

REPEAT = 30


def main() -> None:
    design = pd.DataFrame([{"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}])
    rows = []
    for path in ("fast", "forward"):
        cfg = config(f"sim.path={path}")
        evpipe.simulate(cfg, design)
        times = []
        for _ in range(REPEAT):
            start = time.perf_counter()
            evpipe.simulate(cfg, design)
            times.append(time.perf_counter() - start)
        rows.append({"path": path, "median_ms": round(1000 * statistics.median(times), 2),
                     "min_ms": round(1000 * min(times), 2)})
    print(tabulate(rows, headers="keys", tablefmt="github"))
    print(json.dumps({"benchmark": "latency", "design": "paper_default", "rows": rows,
                      **machine()}))


if __name__ == "__main__":
    main()
