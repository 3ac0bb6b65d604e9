"""Memory: peak resident set size of a 100,000-design batch without traces (fast path)."""

from __future__ import annotations

import argparse
import json
import resource
import time

from tabulate import tabulate
from throughput import config, designs, machine

import evpipe

TARGET_GB = 2.0


def _peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # kB on Linux


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batch", type=int, default=100_000)
    parser.add_argument("--path", default="fast", choices=["fast", "forward"])
    args = parser.parse_args()
    cfg = config(f"sim.path={args.path}")
    table = designs(args.batch, "table1")
    evpipe.simulate(cfg, table.iloc[:2])
    before = _peak_gb()
    start = time.perf_counter()
    evpipe.simulate(cfg, table)
    seconds = time.perf_counter() - start
    row = {"batch": args.batch, "path": args.path, "peak_rss_gb": round(_peak_gb(), 3),
           "peak_before_gb": round(before, 3), "seconds": round(seconds, 2),
           "designs_per_s": round(args.batch / seconds, 1), "target_gb": TARGET_GB}
    print(tabulate([row], headers="keys", tablefmt="github"))
    print(json.dumps({"benchmark": "memory", **row, **machine()}))


if __name__ == "__main__":
    main()
