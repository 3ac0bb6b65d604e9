"""Time one NEDC of the paper's default design with `motor=pmsm_abc` (and pmsm_phasor for scale).

Run: `.venv/bin/python benchmarks/abc_nedc.py [conf_dir]`. Prints a table and one JSON line.
The first call includes numba compilation (or loading its on-disk cache); the second is the run.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pandas as pd
from hydra import compose, initialize_config_dir
from tabulate import tabulate

import evpipe
from evpipe.sim import abc, params

DEFAULT = {"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}
CONF = Path(__file__).resolve().parent.parent / "evpipe" / "conf"


def _config(conf_dir: Path, motor: str):
    with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
        return compose(config_name="config",
                       overrides=[f"motor={motor}", "scenario=nedc", "performance=[]",
                                  "+performance={}"])


def _time(cfg, designs) -> tuple[float, float, pd.DataFrame]:
    """Wall time of the first and of a second simulate call, and the second's metrics."""
    start = time.perf_counter()
    evpipe.simulate(cfg, designs)
    first = time.perf_counter() - start
    start = time.perf_counter()
    res = evpipe.simulate(cfg, designs)
    return first, time.perf_counter() - start, res.metrics


def main(conf_dir: Path = CONF) -> dict:
    designs = pd.DataFrame([DEFAULT])
    rows, result = [], {"benchmark": "abc_nedc"}
    for motor in ("pmsm_phasor", "pmsm_abc"):
        cfg = _config(conf_dir, motor)
        first, run, metrics = _time(cfg, designs)
        nedc = metrics[metrics.scenario == "nedc"].set_index("metric").value
        rows.append([motor, first, run, nedc["energy_wh_per_km"], nedc["soc_drop"]])
        result[f"{motor}_first_s"] = round(first, 3)
        result[f"{motor}_run_s"] = round(run, 3)
    matrix = params.param_matrix(params.build_model(cfg), designs)  # the kernel's PARAMS layout
    nsub = int(abc.substeps(matrix, cfg.sim.dt_s)[0])
    result.update(substeps_per_dt=nsub, substep_us=round(cfg.sim.dt_s / nsub * 1e6, 2),
                  scenario="nedc")
    print(tabulate(rows, headers=["motor", "first call s", "run s", "NEDC Wh/km", "NEDC SoC drop"],
                   floatfmt=".4g"))
    print(f"pmsm_abc electrical sub-step {result['substep_us']} us ({nsub} per dt)")
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else CONF)
