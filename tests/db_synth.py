"""Synthetic designs/metrics batches for the database tests (no simulation needed)."""

from pathlib import Path

import numpy as np
import pandas as pd

CELL_MASS_KG = 0.496
PAIRS = (("nedc", "energy_wh_per_km"), ("nedc", "soc_end"), ("acceleration", "t_0_100_s"))


def batch(n: int, seed: int = 0, model_hash: str = "m0", offset: int = 0):
    """(designs_wide, metrics_long) for n ok designs with distinct np values."""
    rng = np.random.default_rng(seed)
    ns = rng.integers(80, 120, n)
    np_ = np.arange(offset + 1, offset + n + 1)
    designs = pd.DataFrame(
        {
            "ns": ns,
            "np": np_,
            "emf": rng.uniform(0.2, 0.9, n),
            "rg": rng.uniform(4.0, 12.0, n),
            "params": [None] * n,
            "model_hash": model_hash,
            "status": "ok",
            "failure_reason": None,
            "battery_mass_kg": ns * np_ * CELL_MASS_KG,
            "feasible": rng.random(n) > 0.3,
            "constraint_violation": rng.uniform(0.0, 1.0, n),
            "cached_from": None,
        }
    )
    rows = [(r, sc, m, float(rng.normal(100.0, 10.0))) for r in range(n) for sc, m in PAIRS]
    metrics = pd.DataFrame(rows, columns=["row", "scenario", "metric", "value"])
    return designs, metrics


def run_kwargs(experiment: str = "exp", mode: str = "optimize") -> dict:
    return dict(
        experiment=experiment,
        mode=mode,
        seed=1,
        config_yaml="name: exp\n",
        config_hash="cfg0",
        overrides=["seed=1"],
        output_dir="runs/exp/x",
    )


def two_studies(store) -> list[str]:
    """Two finished runs, each with a failed design and a Pareto front; returns their run_ids."""
    run_ids = []
    for k, experiment in enumerate(("study_nedc", "study_wltc")):
        run_id = store.start_run(**run_kwargs(experiment))
        designs, metrics = batch(4, seed=k, model_hash=f"m{k}")
        designs["feasible"] = designs["feasible"].astype(object)
        designs.loc[0, "feasible"] = True
        designs.loc[3, ["status", "failure_reason", "feasible"]] = ["failed", "no solution", False]
        ids = store.write_designs(run_id, designs, metrics[metrics["row"] != 3], generation=0)
        store.write_pareto(run_id, ids[:2])
        store.finish_run(run_id)
        run_ids.append(run_id)
    return run_ids


def two_studies_db(path: Path) -> Path:
    """A DuckDB file at `path` holding `two_studies`."""
    from evpipe.db import Store

    with Store(str(path)) as store:
        two_studies(store)
    return path
