"""Wall time of the analyses against their budgets: robustness of the default picks, Sobol'
indices of the paper's study, verification of the picks by the three-phase model.

    .venv/bin/python benchmarks/analyses.py [--only robustness sensitivity verification]
                                            [--pop 100] [--gen 100]

In a temporary directory with a fresh DuckDB file: the paper's study (`+experiment=nedc_pareto`,
NSGA-II pop x gen, its six decision rules) gives the default picks, untimed. Then, timed:
- robustness: `robustness=default` (3 masses x 3 Cd x 3 Crr = 27 cases per pick, over NEDC, the
  two tests and wltc3b, udds, us06, grade), budget 5 s;
- sensitivity: `+experiment=paper_sensitivity` (Sobol', 7 parameters, N = 1024: 16,384
  evaluations of the paper's study), budget 30 s;
- verification: `verification=abc` (each pick over NEDC and the two tests with pmsm_abc, after
  a warm-up call that loads the compiled kernel), budget 20 s for five picks.
Each is the whole analysis (config, evaluation, database writes, summary); `simulate_s` is the
part of its wall time spent in evpipe.simulate, `cpu_s` the CPU time of all its threads (on a
shared machine wall time grows with the load; cpu_s / cores bounds it from below). Prints a
table, the machine (CPU, vector features, load) and one JSON line.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

from tabulate import tabulate

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import describe, machine  # noqa: E402
from throughput import config  # noqa: E402

import evpipe  # noqa: E402
from evpipe import report  # noqa: E402
from evpipe.analysis import common, robustness, sensitivity, verification  # noqa: E402
from evpipe.db import Store  # noqa: E402
from evpipe.optimize import main as study  # noqa: E402

BUDGET_S = {"robustness": 5.0, "sensitivity": 30.0, "verification": 20.0}


class SimulateClock:
    """Time spent inside evpipe.simulate while active."""

    def __init__(self):
        self.seconds, self.calls = 0.0, 0

    @contextlib.contextmanager
    def active(self):
        real = evpipe.simulate

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start
                self.calls += 1

        evpipe.simulate = timed  # the Evaluator's backend calls evpipe.simulate
        try:
            yield self
        finally:
            evpipe.simulate = real


def timed(name: str, fn, *args) -> dict:
    """Run one analysis with its output captured; its wall and simulate times."""
    clock = SimulateClock()
    with clock.active(), contextlib.redirect_stdout(io.StringIO()) as out:
        start, cpu = time.perf_counter(), time.process_time()
        run_id = fn(*args)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return {"analysis": name, "run_id": run_id, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "simulate_s": round(clock.seconds, 2), "simulate_calls": clock.calls,
            "budget_s": BUDGET_S[name], "summary": out.getvalue()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", default=list(BUDGET_S), choices=list(BUDGET_S))
    parser.add_argument("--pop", type=int, default=100)
    parser.add_argument("--gen", type=int, default=100)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        overrides = ("+experiment=nedc_pareto", f"db.url=duckdb:///{tmp}/bench.duckdb",
                     f"optimizer.checkpoint_dir={tmp}/ck", f"optimizer.pop_size={args.pop}",
                     f"optimizer.n_gen={args.gen}")
        cfg = config(*overrides)
        store = Store.from_config(cfg.db)
        with contextlib.redirect_stdout(io.StringIO()):
            run_id = study(cfg, store)
            report.select_and_trace(cfg, store, run_id)
        n_picks = len(common.load_picks(store, run_id, 1))
        if "robustness" in args.only:
            rows.append(timed("robustness", robustness.run, cfg, store, run_id))
        if "sensitivity" in args.only:
            sens = config("+experiment=paper_sensitivity", f"db.url={cfg.db.url}")
            rows.append(timed("sensitivity", sensitivity.run, sens, store))
        if "verification" in args.only:
            warm = time.perf_counter()
            abc = config("motor=pmsm_abc", "scenario=[]", "+scenario={}",
                         "performance=[acceleration]", "performance.acceleration.duration_s=1")
            evpipe.simulate(abc, common.load_picks(store, run_id, 1).iloc[:1][["ns", "np", "emf",
                                                                                 "rg"]])
            warm_s = time.perf_counter() - warm
            rows.append(timed("verification", verification.run, cfg, store, run_id))
            rows[-1]["warm_up_s"] = round(warm_s, 2)
        store.close()
    for row in rows:
        print(row.pop("summary"))
    info = machine()
    print(tabulate(rows, headers="keys"))
    print(f"picks: {n_picks} (the default rules' distinct rank-1 designs of a {args.pop} x "
          f"{args.gen} study); {describe(info)}")
    print(json.dumps({"benchmark": "analyses", "picks": n_picks, "rows": rows, **info}))


if __name__ == "__main__":
    main()
