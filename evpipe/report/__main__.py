"""`python -m evpipe.report run=<run_id|latest> [db=<url or path>] [out=reports] [name=<experiment>]
[select=auto|never]`: write a run's report from the database. `sweep=<multirun dir|latest>`
instead of `run=` writes one page comparing the jobs of a multirun sweep (evpipe.report.sweep).

`select=auto` (default) first applies the run's decision rules and simulates the picks' traces
when the run has no stored selections (e.g. a study run with report=false or interrupted);
`select=never` only reads. `name` restricts `run=latest` to one experiment.
"""

from __future__ import annotations

import logging
import sys

from omegaconf import OmegaConf

from evpipe.db import DEFAULT_URL, Store, StoreError
from evpipe.decision import DecisionError
from evpipe.report import sweep
from evpipe.report.trace import select_and_trace
from evpipe.report.write import write_report

USAGE = ("python -m evpipe.report run=<run_id|latest>|sweep=<multirun dir|latest> "
         "[db=<url or path>] [out=reports] [name=<experiment>] [select=auto|never]")
ALLOWED = {"run": None, "sweep": None, "db": DEFAULT_URL, "out": "reports", "name": None,
           "select": "auto"}


def parse(argv: list[str]) -> dict:
    """key=value arguments, with a one-line error for anything else."""
    args = dict(ALLOWED)
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in ALLOWED:
            raise SystemExit(f"error: unknown argument {arg!r}; allowed: {', '.join(ALLOWED)}"
                             f"\nusage: {USAGE}")
        args[key] = value
    if bool(args["run"]) == bool(args["sweep"]):
        raise SystemExit(f"error: give one of run=<run_id|latest> or sweep=<dir|latest>"
                         f"\nusage: {USAGE}")
    if args["select"] not in ("auto", "never"):
        raise SystemExit(f"error: select={args['select']!r}; allowed: auto, never")
    return args


def resolve_run(store: Store, run: str, name: str | None) -> str:
    """The run_id for `run` (`latest`: the newest run, of experiment `name` if given)."""
    if run != "latest":
        store.run(run)  # raises StoreError for an unknown run_id
        return run
    found = store.latest_run(experiment=name)
    if found is None:
        raise StoreError("no runs in the database" + (f" for experiment {name!r}" if name else ""))
    return found


def run_plan(store: Store, args: dict):
    """`run=`: the run to report, and the run itself if it still needs its picks."""
    run_id = resolve_run(store, args["run"], args["name"])
    picked = not store.read_sql(
        "SELECT design_id FROM selections WHERE run_id = :r", {"r": run_id}
    ).empty
    cfg = OmegaConf.create(store.run(run_id)["config_yaml"])
    return run_id, [] if picked else [(run_id, cfg)]


def sweep_plan(store: Store, args: dict):
    """`sweep=`: the sweep folder to report, and its jobs that still need their picks."""
    sweep_dir = sweep.resolve_sweep(store, args["sweep"], args["name"])
    jobs = sweep.load_jobs(store, sweep_dir)
    todo = jobs[(jobs["picked"] == 0) & (jobs["designs"] > 0)]
    return sweep_dir, list(zip(todo["run_id"], todo["cfg"], strict=True))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse(sys.argv[1:] if argv is None else argv)
    plan, write = (sweep_plan, sweep.write_sweep_report) if args["sweep"] else (
        run_plan, write_report)
    try:
        with Store(args["db"], read_only=True) as store:  # never creates a database by typo
            target, todo = plan(store, args)
        if args["select"] == "auto" and todo:
            with Store(args["db"]) as store:
                for run_id, cfg in todo:
                    select_and_trace(cfg, store, run_id)
        with Store(args["db"], read_only=True) as store:
            path = write(store, target, args["out"])
    except (StoreError, DecisionError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
