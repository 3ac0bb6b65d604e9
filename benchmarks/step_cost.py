"""Cost of the forward kernel per design and step, on one core, for each scenario of the study.

    .venv/bin/python benchmarks/step_cost.py [--designs 1024] [--box table1]

Prints a table and one JSON line: {"benchmark": "step_cost", "ns_per_design_step": {...}}.
Standstill steps that the kernel jumps over count as steps (the cost is per simulated second).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # before numba starts its thread pool

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

from tabulate import tabulate  # noqa: E402
from throughput import BOXES, config, designs, machine  # noqa: E402

from evpipe.sim import api  # noqa: E402
from evpipe.sim import kernel as K  # noqa: E402
from evpipe.sim.params import param_matrix  # noqa: E402


def measure(n: int, box: str, repeat: int = 3) -> list[dict]:
    """Best-of-`repeat` forward-kernel time per design step for each scenario."""
    model, scens = api.validate(config("sim.path=forward"))
    params = param_matrix(model, designs(n, box))
    soc_pts, ocv_pts = model.ocv_table
    rows = []
    for s in scens:
        args = (params, model.motor_kind, s.speed_ref_mps, s.dt_s, s.grade_rad, s.speed_init_mps,
                s.full_demand, soc_pts, ocv_pts, 0, 1, model.tables, model.tabled)
        K.simulate_batch(*args)  # compile or load the cache
        best = min(_timed(args) for _ in range(repeat))
        steps = n * (len(s.speed_ref_mps) - 1)
        rows.append({"scenario": s.name, "designs": n, "seconds": round(best, 4),
                     "ns_per_design_step": round(best * 1e9 / steps, 2)})
    return rows


def _timed(args) -> float:
    start = time.perf_counter()
    K.simulate_batch(*args)
    return time.perf_counter() - start


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=1024)
    parser.add_argument("--box", default="table1", choices=list(BOXES))
    args = parser.parse_args()
    rows = measure(args.designs, args.box)
    print(tabulate(rows, headers="keys", tablefmt="github"))
    print(json.dumps({"benchmark": "step_cost", "box": args.box, "threads": 1,
                      "ns_per_design_step": {r["scenario"]: r["ns_per_design_step"]
                                             for r in rows}, **machine()}))
