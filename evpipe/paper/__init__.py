"""The paper case study: `python -m evpipe +experiment=paper_reproduction` (`mode=reproduce`).

Runs the paper's named designs (stored as a `simulate` run, with traces) and the NSGA-II study
(`evpipe.optimize.main`, its own `optimize` run), then writes `<out_root>/<run_id>/` with
`verdicts.csv`, `report.md` and the paper's Figs 14-21 redrawn with its values marked.

- `facts`: the paper's numbers, typed (the data sits in the experiment's `reproduction.paper`);
- `verdicts`: each number against evpipe's, pass / fail / not reproducible;
- `scans` and `evidence`: evpipe's own case on the numbers it misses, from counterfactual scans;
- `figures`: Figs 14-21 on the report toolkit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, open_dict
from tabulate import tabulate

import evpipe
from evpipe.errors import ConfigError
from evpipe.evaluate import Evaluator
from evpipe.outputs import write_outputs
from evpipe.paper.evidence import ModelWitness
from evpipe.paper.facts import PaperFacts, named_designs
from evpipe.paper.figures import figures
from evpipe.paper.verdicts import VERDICTS, verdict_table
from evpipe.problem import Problem
from evpipe.report.data import Table
from evpipe.report.document import FigureRef, Heading, Para, markdown
from evpipe.runinfo import recorded_run
from evpipe.scenarios import cycles


def main(cfg: DictConfig, store, out_dir: Path | None = None) -> str:
    """Run everything, write the report (and the run's contract CSVs into `out_dir` when
    given); return the run_id of the paper-designs run."""
    designs = named_designs(cfg)
    problem = Problem.from_cfg(cfg)
    with recorded_run(store, cfg, mode="simulate") as run_id:
        X = pd.DataFrame(list(designs.values()))
        with Evaluator(cfg, store, run_id, problem) as evaluator:
            wide = evaluator(X).set_index(pd.Index(list(designs)))
        traces = evpipe.simulate(cfg, X, traces=True).traces
        for row, design_id in enumerate(wide.design_id):
            store.write_traces(int(design_id), traces[traces.row == row])
        traces = traces.assign(label=np.array(list(designs))[traces.row])
        study_id = run_study(cfg, store)
        front = pareto_front(store, study_id)
        paper = PaperFacts.from_cfg(cfg, problem)
        table = verdict_table(paper, wide, front, cycles.nedc().duration_s,
                              ModelWitness(cfg, designs, wide, front, problem, paper))
        out = Path(cfg.reproduction.out_root) / run_id
        out.mkdir(parents=True, exist_ok=True)
        write(out, table, figures(out, traces, front, wide, paper), run_id, study_id)
    if out_dir is not None:
        write_outputs(wide.reset_index(drop=True), list(designs), out_dir)
    print(tabulate(table.drop(columns="reason"), headers="keys", showindex=False))
    print(f"report: {out / 'report.md'}")
    return run_id


def run_study(cfg: DictConfig, store) -> str:
    """The NSGA-II study's run_id: `reproduction.study_run`, or a new optimize run."""
    given = cfg.reproduction.get("study_run")
    if given:
        if store.run(str(given))["mode"] != "optimize":
            raise ConfigError(f"reproduction.study_run={given}: not an optimize run")
        return str(given)
    from evpipe import optimize

    study = cfg.copy()
    with open_dict(study):
        study.mode = "optimize"
        study.resume = None
    return optimize.main(study, store)


def pareto_front(store, run_id: str) -> pd.DataFrame:
    """The study's Pareto designs, one wide row each (variables, mass, feasibility, metrics)."""
    designs = store.designs(run_id)
    designs = designs[designs.design_id.isin(store.pareto_ids(run_id))]
    wide = store.metrics(run_id, wide=True)
    return designs.merge(wide, on="design_id", how="left").reset_index(drop=True)


def write(out: Path, table: pd.DataFrame, figs: list[FigureRef], run_id: str,
          study_id: str) -> None:
    """verdicts.csv and report.md (the table, the evidence, the figures)."""
    table.to_csv(out / "verdicts.csv", index=False)
    counts = table.verdict.value_counts()
    blocks = [
        Heading(1, f"Reproduction of the paper: run {run_id}"),
        Para(f"Paper designs: run `{run_id}`; NSGA-II study: run `{study_id}` (both in the "
             "database). " + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS) + "."),
        Table("verdicts", "Verdicts", "", table),
        *figs,
    ]
    (out / "report.md").write_text(markdown(blocks))
