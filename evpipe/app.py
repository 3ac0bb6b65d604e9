"""The command line: `evpipe [+experiment=NAME] [overrides]` (Hydra; also `python -m evpipe`).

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
from evpipe.components.base import ConfigError
from evpipe.contract import MODES
from evpipe.db import Store, StoreError
from evpipe.decision import DecisionError, validate_rules
from evpipe.evaluate import Evaluator
from evpipe.problem import Problem
from evpipe.runinfo import run_record
from evpipe.scenarios.cycles import CycleError

#: Errors in the user's input or environment: shown as one line, exit status 2.
USER_ERRORS = (ConfigError, CycleError, DecisionError, StoreError)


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
    run_id = store.start_run(**run_record(cfg))
    try:
        with Evaluator(cfg, store, run_id, variables=list(X.columns)) as evaluator:
            wide = evaluator(X)
    except KeyboardInterrupt:
        store.finish_run(run_id, "interrupted")
        raise
    except BaseException:
        store.finish_run(run_id, "failed")
        raise
    store.finish_run(run_id, "finished")
    write_outputs(wide, labels, out_dir)
    print(f"run {run_id} ({cfg.name}): {len(wide)} designs -> {out_dir}")
    print(summary_table(wide, labels))
    return run_id


def run(cfg: DictConfig) -> str:
    """Validate everything, then dispatch on `mode`. Returns the run_id."""
    if cfg.mode not in MODES:
        raise ConfigError(f"mode={cfg.mode!r}: must be one of {', '.join(MODES)}")
    evpipe.validate(cfg)
    Problem.from_cfg(cfg)
    if cfg.mode == "optimize" and cfg.report:
        validate_rules(cfg)
    store = Store.from_config(cfg.db)
    out_dir = Path(_output_dir())
    if cfg.mode == "simulate":
        return run_simulate(cfg, store, out_dir)
    if cfg.mode == "calibrate":
        from evpipe import calibrate

        return calibrate.main(cfg, store)
    if cfg.mode == "reproduce":
        from evpipe import reproduce

        return reproduce.main(cfg, store)
    from evpipe import optimize

    run_id = optimize.main(cfg, store)
    if cfg.report:
        from evpipe import report

        report.select_and_trace(cfg, store, run_id)
        print(f"report: {report.write_report(store, run_id)}")
    return run_id


def _output_dir() -> str:
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get().runtime.output_dir if HydraConfig.initialized() else "."


@hydra.main(config_path="pkg://evpipe.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Hydra entry point: one-line errors for bad input, exit status 2."""
    try:
        run(cfg)
    except USER_ERRORS as exc:
        print(f"evpipe: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("evpipe: interrupted; the run is stored as 'interrupted' (resume=<run_id>)",
              file=sys.stderr)
        sys.exit(130)
