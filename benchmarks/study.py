"""Wall time of the paper-sized study (NSGA-II, pop 100 x 100 generations) with its report.

    .venv/bin/python benchmarks/study.py [--pop 100] [--gen 100] [--seed 0] [--optimizer nsga2]
                                         [--db file|memory] [--no-report]

What `make run` does after composing the config, in a temporary directory: open a fresh
results store (a DuckDB file, or `--db memory`), run the study, then `select_and_trace` and
`write_report` (the report goes into the temporary directory); the modules are imported before
any clock starts. Prints the machine (cores, CPU, vector features, load), the hypervolume and
feasible count every 10 generations, the time of each part (wall and CPU time), and one JSON
line: {"benchmark": "study", ..., "wall_s": ..., "study_s": ..., "select_trace_s": ...,
"report_s": ..., "report_cpu_s": ..., "machine": {...}}; `wall_s` is the whole thing.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time

from machine import describe, machine  # benchmarks/machine.py, beside this script
from tabulate import tabulate

import evpipe
import evpipe.report.write  # noqa: F401  (imports are not timed: evpipe.report loads on first use)
from evpipe import report
from evpipe.db import Store
from evpipe.optimize import main


def _config(tmp: str, pop: int, n_gen: int, seed: int, optimizer: str, db: str):
    url = "duckdb:///:memory:" if db == "memory" else f"duckdb:///{tmp}/bench.duckdb"
    return evpipe.load_config([
        "+experiment=nedc_pareto",
        f"optimizer={optimizer}",
        f"db.url={url}",
        f"optimizer.checkpoint_dir={tmp}/checkpoints",
        f"optimizer.pop_size={pop}",
        f"optimizer.n_gen={n_gen}",
        f"seed={seed}",
    ])


def _timed(parts: dict[str, float], name: str, fn, *args):
    """Call fn(*args); parts[name] is its wall time, parts[name + "_cpu"] the CPU time of this
    process and of the child processes it waited for (the report's figure helper): a figure that
    shows the work even when other processes share the cores."""
    start, cpu = time.perf_counter(), _cpu_s()
    out = fn(*args)
    parts[name] = round(time.perf_counter() - start, 2)
    parts[name.removesuffix("_s") + "_cpu_s"] = round(_cpu_s() - cpu, 2)
    return out


def _number(value) -> float | None:
    """A float, or None for a missing value (no feasible design yet: no hypervolume)."""
    return None if value is None or value != value else float(value)


def _cpu_s() -> float:
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def run(pop: int, n_gen: int, seed: int, optimizer: str = "nsga2", db: str = "file",
        with_report: bool = True) -> dict:
    """Run the study (and its report) in a temporary directory and return its statistics."""
    parts: dict[str, float] = {}
    before = machine()
    print(describe(before), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = _config(tmp, pop, n_gen, seed, optimizer, db)
        start = time.perf_counter()
        store = _timed(parts, "open_s", Store, cfg.db.url)
        run_id = _timed(parts, "study_s", main, cfg, store)
        if with_report:
            _timed(parts, "select_trace_s", report.select_and_trace, cfg, store, run_id)
            _timed(parts, "report_s", report.write_report, store, run_id, f"{tmp}/reports")
        wall_s = time.perf_counter() - start
        gens = store.read_sql(
            "SELECT generation, n_evals, n_new, n_feasible, hypervolume FROM generations "
            "WHERE run_id = :r ORDER BY generation",
            {"r": run_id},
        )
        n_pareto = len(store.read_sql("SELECT * FROM pareto WHERE run_id = :r", {"r": run_id}))
        store.close()
    shown = gens[(gens["generation"] % 10 == 0) | (gens["generation"] == 1)]
    print(tabulate(shown, headers="keys", showindex=False, floatfmt=("g", "g", "g", "g", ".4f")))
    names = [k for k in parts if not k.endswith("_cpu_s")]
    print(tabulate([(k.removesuffix("_s"), parts[k], parts[k.removesuffix("_s") + "_cpu_s"])
                    for k in names] + [("whole", round(wall_s, 2), "")],
                   headers=["part", "wall time (s)", "CPU time (s)"]))
    after = machine()
    print(f"1-min load before {before['load_avg_1min']}, after {after['load_avg_1min']} "
          f"(figures taken while the machine is busy are noisy)")
    evaluations = int(gens["n_evals"].sum())
    return {
        "benchmark": "study",
        "optimizer": optimizer,
        "db": db,
        "pop": pop,
        "n_gen": n_gen,
        "seed": seed,
        "evaluations": evaluations,
        "simulated": int(gens["n_new"].sum()),
        "pareto_designs": n_pareto,
        "final_hypervolume": _number(gens["hypervolume"].iloc[-1]),
        "wall_s": round(wall_s, 2),
        **parts,
        "ms_per_design": round(1000 * parts["study_s"] / max(evaluations, 1), 2),
        "machine": {**before, "load_avg_1min_after": after["load_avg_1min"]},
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop", type=int, default=100)
    parser.add_argument("--gen", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--optimizer", default="nsga2", help="a conf/optimizer option")
    parser.add_argument("--db", choices=("file", "memory"), default="file",
                        help="results store: a DuckDB file in the temporary directory, or memory")
    parser.add_argument("--no-report", action="store_true",
                        help="the study alone (no selections, traces or report)")
    args = parser.parse_args()
    print(json.dumps(run(args.pop, args.gen, args.seed, args.optimizer, args.db,
                         not args.no_report)))
