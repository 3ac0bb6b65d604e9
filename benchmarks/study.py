"""Wall time of the paper-sized study (NSGA-II, pop 100 x 100 generations) in a fresh DuckDB.

    .venv/bin/python benchmarks/study.py [--pop 100] [--gen 100] [--seed 0] [--optimizer nsga2]

Prints the hypervolume and feasible count every 10 generations, the Table-2 summary, and one
JSON line: {"benchmark": "study", "pop": ..., "n_gen": ..., "evaluations": ..., "wall_s": ...}.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hydra import compose, initialize_config_dir
from tabulate import tabulate

from evpipe.db import Store
from evpipe.optimize import main

CONF = Path(__file__).resolve().parent.parent / "conf"


def run(pop: int, n_gen: int, seed: int, optimizer: str = "nsga2") -> dict:
    """Run the study in a temporary directory and return its statistics."""
    with tempfile.TemporaryDirectory() as tmp:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose(
                "config",
                overrides=[
                    "+experiment=nedc_pareto",
                    f"optimizer={optimizer}",
                    f"db.url=duckdb:///{tmp}/bench.duckdb",
                    f"optimizer.checkpoint_dir={tmp}/checkpoints",
                    f"optimizer.pop_size={pop}",
                    f"optimizer.n_gen={n_gen}",
                    f"seed={seed}",
                ],
            )
        store = Store(cfg.db.url)
        start = time.perf_counter()
        run_id = main(cfg, store)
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
    return {
        "benchmark": "study",
        "optimizer": optimizer,
        "pop": pop,
        "n_gen": n_gen,
        "seed": seed,
        "evaluations": int(gens["n_evals"].sum()),
        "simulated": int(gens["n_new"].sum()),
        "pareto_designs": n_pareto,
        "final_hypervolume": float(gens["hypervolume"].iloc[-1]),
        "wall_s": round(wall_s, 2),
        "ms_per_design": round(1000 * wall_s / max(int(gens["n_evals"].sum()), 1), 2),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pop", type=int, default=100)
    parser.add_argument("--gen", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--optimizer", default="nsga2", help="a conf/optimizer option")
    args = parser.parse_args()
    print(json.dumps(run(args.pop, args.gen, args.seed, args.optimizer)))
