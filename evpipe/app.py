"""The command line: `python -m evpipe [+experiment=NAME] [overrides]` (Hydra).

mode=simulate evaluates `design.points`; mode=optimize runs the study declared in `problem` and
`optimizer`; mode=calibrate fits unspecified parameters (`calibration`); mode=reproduce compares
with the paper. All record their runs and every evaluated design in the results store (`db.url`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tabulate import tabulate

import evpipe
from evpipe.db import Store
from evpipe.decision import validate_rules
from evpipe.errors import ConfigError, EvpipeError
from evpipe.evaluate import Evaluator
from evpipe.problem import Problem
from evpipe.registry import Registry
from evpipe.runinfo import output_dir, recorded_run

#: The config tree ships inside the package (a checkout and a wheel alike).
CONF_DIR = Path(__file__).resolve().parent / "conf"


def design_points(cfg: DictConfig) -> tuple[pd.DataFrame, list[str]]:
    """The configured design points as a variables table, plus their labels."""
    points = OmegaConf.to_container(cfg.design.points, resolve=True) or []
    if not points:
        raise ConfigError("design.points: empty; give at least one {ns, np, emf, rg} point")
    labels = [str(p.pop("label", f"design_{i}")) for i, p in enumerate(points)]
    return pd.DataFrame(points), labels


def summary_table(wide: pd.DataFrame, labels: list[str]) -> str:
    """Metrics as rows, designs as columns: readable in a terminal."""
    metric_cols = [c for c in wide.columns if "." in c]
    rows = ["ns", "np", "emf", "rg", "battery_mass_kg", "status", *metric_cols]
    table = wide[[c for c in rows if c in wide.columns]].T.map(_cell)
    table.columns = labels
    return tabulate(table, headers="keys", colalign=["left"] + ["right"] * len(labels))


def _cell(value) -> str:
    return f"{value:.5g}" if isinstance(value, float) else str(value)


def write_outputs(wide: pd.DataFrame, labels: list[str], out_dir: Path) -> None:
    """designs.csv and metrics.csv (the output contract) in the run directory."""
    designs = wide[["design_id", "ns", "np", "emf", "rg", "battery_mass_kg", "status",
                    "failure_reason"]].copy()
    designs.insert(1, "label", labels)
    designs.to_csv(out_dir / "designs.csv", index=False)
    metric_cols = [c for c in wide.columns if "." in c]
    long = wide.melt(id_vars=["design_id"], value_vars=metric_cols, var_name="key")
    long[["scenario", "metric"]] = long["key"].str.split(".", n=1, expand=True)
    long[["design_id", "scenario", "metric", "value"]].to_csv(out_dir / "metrics.csv", index=False)


def run_simulate(cfg: DictConfig, store, out_dir: Path) -> str:
    """Evaluate the design points, store them, write the contract CSVs and print a table."""
    X, labels = design_points(cfg)
    with recorded_run(store, cfg) as run_id:
        with Evaluator(cfg, store, run_id, variables=list(X.columns)) as evaluator:
            wide = evaluator(X)
    write_outputs(wide, labels, out_dir)
    print(f"run {run_id} ({cfg.name}): {len(wide)} designs -> {out_dir}")
    print(summary_table(wide, labels))
    return run_id


def run_optimize(cfg: DictConfig, store, out_dir: Path) -> str:
    """Run (or resume) the study, then its decision rules and report when `report` is true."""
    from evpipe import optimize

    run_id = optimize.main(cfg, store)
    if cfg.report:
        from evpipe import report

        report.select_and_trace(cfg, store, run_id)
        print(f"report: {report.write_report(store, run_id)}")
    return run_id


#: mode -> runner(cfg, store, out_dir) -> run_id; a mode's module is imported when it runs
RUNNERS = Registry("mode")
RUNNERS.register("simulate", run_simulate)
RUNNERS.register("optimize", run_optimize)
RUNNERS.register("calibrate", "evpipe.calibrate:main")
RUNNERS.register("reproduce", "evpipe.reproduce:main")


def run(cfg: DictConfig) -> str:
    """Validate everything, then run the runner of `mode`. Returns the run_id."""
    runner = RUNNERS.lookup(cfg.mode)
    evpipe.validate(cfg)
    Problem.from_cfg(cfg)
    if cfg.mode == "optimize" and cfg.report:
        validate_rules(cfg)
    store = Store.from_config(cfg.db)
    return runner(cfg, store, output_dir() or Path("."))


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Hydra entry point: one-line errors for bad input, exit status 2."""
    try:
        run(cfg)
    except EvpipeError as exc:
        print(f"evpipe: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:  # the run's status is logged where it is stored (recorded_run)
        print("evpipe: interrupted", file=sys.stderr)
        sys.exit(130)
