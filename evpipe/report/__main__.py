"""`evpipe-report run=<run_id|latest> [db=<url or path>] [out=<folder>] [name=<experiment>]
[select=auto|never]`: write a run's report from the database. `sweep=<multirun dir|latest>`
instead of `run=` writes one page comparing the jobs of a multirun sweep, `compare=A,B,...` (or
`run=A,B,...`) one page comparing the given runs side by side (evpipe.report.sweep).

`run=latest` is the newest optimisation run (of experiment `name` if given), or the newest run
of any mode when there is none; the command says which run it picked. `out` is the report's
folder (default `reports/<experiment>/<run_id>`, `reports/sweeps/<sweep>` for a sweep).
`select=auto` (default) first applies the run's decision rules and simulates the picks' traces
when the run has no stored selections (e.g. a study run with report=false or interrupted), and
says that it wrote them into the database; `select=never` only reads. `svg=true` writes every
figure as SVG too. Messages go to stderr, the path of index.html to stdout.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

from omegaconf import OmegaConf

from evpipe.analysis.report import shown_run
from evpipe.db import DEFAULT_URL, Store, StoreError
from evpipe.decision import DecisionError
from evpipe.report import sweep
from evpipe.report.trace import select_and_trace
from evpipe.report.write import write_report

USAGE = ("evpipe-report run=<run_id|latest>|sweep=<multirun dir|latest>|"
         "compare=<run_id>,<run_id>[,...] [db=<url or path>] [out=<folder>] [name=<experiment>] "
         "[select=auto|never] [svg=false|true]")
ALLOWED = {"run": None, "sweep": None, "compare": None, "db": DEFAULT_URL, "out": None,
           "name": None, "select": "auto", "svg": "false"}


def parse(argv: list[str]) -> dict:
    """key=value arguments; anything else is refused in one line (exit status 2)."""
    if any(arg in ("-h", "--help") for arg in argv):
        print(__doc__.strip())
        raise SystemExit(0)
    args = dict(ALLOWED)
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key not in ALLOWED:
            refuse(f"unknown argument {arg!r}; allowed: {', '.join(f'{k}=' for k in ALLOWED)}")
        args[key] = value
    if args["run"] and "," in args["run"]:
        args["compare"], args["run"] = args["run"], None
    if sum(bool(args[k]) for k in ("run", "sweep", "compare")) != 1:
        refuse("give one of run=<run_id|latest>, sweep=<multirun dir|latest> or "
               "compare=<run_id>,<run_id>")
    if args["select"] not in ("auto", "never"):
        refuse(f"select={args['select']!r}; allowed: auto, never")
    if args["svg"] not in ("false", "true"):
        refuse(f"svg={args['svg']!r}; allowed: false, true")
    check_out(args["out"])
    return args


def check_out(out: str | None) -> None:
    """`out` (default: reports/) must be a folder, or a path a folder can be made at, before
    anything (picks included) is written."""
    path = Path(out or "reports")
    existing = next(p for p in (path, *path.parents) if p.exists())  # '.' or '/' at last
    if not existing.is_dir():
        refuse(f"out={out or 'reports'}: {existing} is a file; give the folder for the report "
               "(made if missing)")
    if not os.access(existing, os.W_OK):
        refuse(f"out={out or 'reports'}: cannot write in {existing}")


def refuse(message: str) -> None:
    """A one-line error for bad input, exit status 2."""
    print(f"evpipe-report: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def resolve_run(store: Store, run: str, name: str | None) -> str:
    """The run_id for `run`; `latest`: the newest optimisation run (of experiment `name` if
    given), else the newest run of any mode. Says on stderr which run `latest` picked."""
    if run != "latest":
        store.run(run)  # raises StoreError for an unknown run_id
        return run
    found = store.latest_run(experiment=name, mode="optimize") or store.latest_run(
        experiment=name)
    if found is None:
        raise StoreError("no runs in the database" + (f" for experiment {name!r}" if name else ""))
    rec = store.run(found)
    note(f"run=latest: {found} (experiment {rec['experiment']}, mode {rec['mode']}, "
         f"{rec['status']}, started {rec['started_at']:%Y-%m-%d %H:%M:%S} UTC)")
    return found


def note(message: str) -> None:
    print(f"evpipe-report: {message}", file=sys.stderr)


def run_plan(store: Store, args: dict):
    """`run=`: the run to report, and the run itself if it still needs its picks."""
    run_id = shown_run(store, resolve_run(store, args["run"], args["name"]))
    picked = not store.read_sql(
        "SELECT design_id FROM selections WHERE run_id = :r", {"r": run_id}
    ).empty
    run = store.run(run_id)
    needs = not picked and run["mode"] != "sensitivity"  # sensitivity samples are not a study
    return run_id, [(run_id, OmegaConf.create(run["config_yaml"]))] if needs else []


def _unpicked(store: Store, runs: sweep.RunSet) -> list:
    """The runs of a set that have designs but no stored picks, with their configs."""
    jobs = sweep.load_jobs(store, runs)
    todo = jobs[(jobs["picked"] == 0) & (jobs["designs"] > 0)]
    return list(zip(todo["run_id"], todo["cfg"], strict=True))


def sweep_plan(store: Store, args: dict):
    """`sweep=`: the sweep folder to report, and its jobs that still need their picks."""
    sweep_dir = sweep.resolve_sweep(store, args["sweep"], args["name"])
    return sweep_dir, _unpicked(store, sweep.RunSet.sweep(sweep_dir))


def compare_plan(store: Store, args: dict):
    """`compare=`: the runs to compare, and those that still need their picks."""
    run_ids = sweep.resolve_runs(store, args["compare"])
    return run_ids, _unpicked(store, sweep.RunSet.runs(run_ids))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = parse(sys.argv[1:] if argv is None else argv)
    plan, write = (
        (sweep_plan, sweep.write_sweep_report) if args["sweep"] else
        (compare_plan, sweep.write_compare_report) if args["compare"] else
        (run_plan, write_report))
    try:
        with Store(args["db"], read_only=True) as store:  # never creates a database by typo
            target, todo = plan(store, args)
        if args["select"] == "auto" and todo:
            with Store(args["db"]) as store:
                for run_id, cfg in todo:
                    picks = select_and_trace(cfg, store, run_id).dropna(subset=["design_id"])
                    note(f"run {run_id} had no stored picks: applied its decision rules; "
                         + (f"wrote {len(picks)} pick(s) and their traces into {store.db.label}"
                            " (select=never only reads)" if len(picks) else
                            "no rule found a candidate; nothing was written"))
        with Store(args["db"], read_only=True) as store:
            path = write(store, target, out_dir=args["out"], svg=args["svg"] == "true")
    except (StoreError, DecisionError) as exc:
        print(f"evpipe-report: error: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
