"""`select_and_trace`: apply the decision rules to a run's front, store the picks and traces."""

from __future__ import annotations

import logging

import pandas as pd
from omegaconf import DictConfig

import evpipe
from evpipe.decision import select
from evpipe.report.data import load_wide, mark_front, objectives_of, varied

log = logging.getLogger(__name__)


def select_and_trace(cfg: DictConfig, store, run_id: str) -> pd.DataFrame:
    """Run every rule of `cfg.decision` on the run's Pareto set (or, when the run stored none,
    its non-dominated feasible designs), store the selections, then simulate each selected
    design with traces and store them. Returns `select`'s frame (rules without a candidate
    have design_id NA and the reason in `message`)."""
    objectives = objectives_of(cfg)
    with store.session():  # a stored Pareto set is all that is read of the designs
        wide, variables = load_wide(store, run_id, store.pareto_ids(run_id) or None)
        wide, _ = mark_front(store, run_id, wide, objectives)
    picks = select(cfg, wide[wide["front"]], objectives)
    chosen = picks.dropna(subset=["design_id"])
    if chosen.empty:
        return picks
    store.write_selections(run_id, chosen[["rule", "design_id", "rank"]])
    ids = sorted({int(i) for i in chosen["design_id"]})
    X = wide.set_index("design_id").loc[ids, varied(cfg, variables)].reset_index(drop=True)
    res = evpipe.simulate(cfg, X, traces=True)
    with store.session():
        for row, design_id in enumerate(ids):
            status = res.designs.loc[row, "status"]
            if status != "ok":
                log.warning("design %d failed when traced: %s", design_id,
                            res.designs.loc[row, "failure_reason"])
            trace = res.traces[res.traces["row"] == row]
            store.write_traces(design_id, trace)
    log.info("selected %d design(s) by %d rule(s); picks and traces stored in %s", len(ids),
             chosen["rule"].nunique(), store.db.label)
    return picks
