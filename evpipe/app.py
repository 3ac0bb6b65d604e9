"""The command line: `evpipe [+experiment=NAME] [overrides]` (Hydra; also `python -m evpipe`).

mode=simulate evaluates `design.points`; mode=optimize runs the study declared in `problem` and
`optimizer`; mode=calibrate fits unspecified parameters (`calibration`); mode=reproduce compares
with the paper; mode=robustness|verify analyse the picks of a stored `study`, mode=sensitivity
computes sensitivity indices (evpipe.analysis). All record their runs and every evaluated design
in the results store (`db.url`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
import pandas as pd
from omegaconf import DictConfig
from tabulate import tabulate

import evpipe
from evpipe import analysis
from evpipe.contract import ALIASES
from evpipe.db import Store
from evpipe.errors import EvpipeError
from evpipe.evaluate import Evaluator
from evpipe.outputs import write_outputs, write_stored_outputs
from evpipe.problem import Problem, design_points
from evpipe.progress import steps_line
from evpipe.registry import Registry
from evpipe.runinfo import output_dir, recorded_run
from evpipe.settings import check_config


def summary_table(wide: pd.DataFrame, labels: list[str]) -> str:
    """Metrics as rows, designs as columns: readable in a terminal."""
    metric_cols = [c for c in wide.columns if "." in c]
    rows = [*ALIASES, "battery_mass_kg", "status", *metric_cols]
    table = wide[[c for c in rows if c in wide.columns]].T.map(_cell)
    table.columns = labels
    return tabulate(table, headers="keys", colalign=["left"] + ["right"] * len(labels))


def _cell(value) -> str:
    return f"{value:.5g}" if isinstance(value, float) else str(value)


def run_simulate(cfg: DictConfig, store, out_dir: Path | None) -> str:
    """Evaluate the design points, store them, write the contract CSVs and print a table."""
    points = design_points(cfg, store)
    X, labels = pd.DataFrame(list(points.values())), list(points)
    with recorded_run(store, cfg) as run_id:
        with Evaluator(cfg, store, run_id, variables=list(X.columns)) as evaluator:
            wide = evaluator(X)
    if out_dir is not None:
        write_outputs(wide, labels, out_dir, variables=list(X.columns))
    print(f"run {run_id} ({cfg.name}): {len(wide)} designs -> {out_dir or 'the database'}")
    print(summary_table(wide, labels))
    return run_id


def run_optimize(cfg: DictConfig, store, out_dir: Path | None) -> str:
    """Run (or resume) the study and write its contract CSVs, then its decision rules and
    report when `report` is true."""
    from evpipe import optimize

    run_id = optimize.main(cfg, store)
    if out_dir is not None:
        write_stored_outputs(store, run_id, out_dir)
    if cfg.report:
        print(f"report: {write_report(cfg, store, run_id)}")
    return run_id


def write_report(cfg: DictConfig, store, run_id: str) -> Path:
    """Apply the decision rules, trace the picks and write the run's report, on one progress
    line; the path of index.html."""
    from evpipe import report

    with steps_line("report", 3) as line:
        line.set_postfix_str("decision rules and traces of the picks")
        report.select_and_trace(cfg, store, run_id)
        line.update()
        line.set_postfix_str("analyses of the picks")
        analysis.after_study(cfg, store, run_id)
        line.update()
        line.set_postfix_str("tables and figures")
        index = report.write_report(store, run_id)
        line.update()
    return index


#: mode -> runner(cfg, store, out_dir) -> run_id; a mode's module is imported when it runs
RUNNERS = Registry("mode")
RUNNERS.register("simulate", run_simulate)
RUNNERS.register("optimize", run_optimize)
RUNNERS.register("calibrate", "evpipe.calibrate:main")
RUNNERS.register("reproduce", "evpipe.paper:main")
for _mode in analysis.MODES:  # robustness, verify (the picks of `study`), sensitivity
    RUNNERS.register(_mode, analysis.run_mode)


def run(cfg: DictConfig) -> str:
    """Validate everything, then run the runner of `mode`. Returns the run_id."""
    runner = RUNNERS.lookup(cfg.mode)
    check_config(cfg)
    evpipe.validate(cfg)
    Problem.from_cfg(cfg)
    if cfg.mode == "optimize" and cfg.report:
        from evpipe.decision import validate_rules

        validate_rules(cfg)
    analysis.validate(cfg)
    store = Store.from_config(cfg.db)
    return runner(cfg, store, output_dir())


@hydra.main(config_path="pkg://evpipe.conf", config_name="config", version_base="1.3")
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
