"""Run every rule declared in `cfg.decision` over a set of candidate designs."""

from __future__ import annotations

import inspect
import logging
from collections.abc import Mapping, Sequence

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from evpipe.decision.filters import apply_filters, parse_filter
from evpipe.decision.objectives import NoCandidates, Objective, parse_objectives
from evpipe.decision.rules import KINDS
from evpipe.errors import DecisionError

log = logging.getLogger(__name__)

#: keys every rule accepts besides its kind's own parameters.
COMMON = ("kind", "filters", "top")
COLUMNS = ["rule", "kind", "rank", "design_id", "score", "message"]


def declared_rules(cfg: DictConfig | Mapping) -> dict[str, dict]:
    """`cfg.decision` as plain dicts in declared order ({} when absent)."""
    decision = cfg.get("decision") if cfg is not None else None
    if not decision:
        return {}
    if isinstance(decision, DictConfig):
        decision = OmegaConf.to_container(decision, resolve=True)
    return {str(name): dict(spec or {}) for name, spec in decision.items()}


def candidates(wide: pd.DataFrame, objectives: Sequence[Objective], filters=()) -> pd.DataFrame:
    """Feasible designs (if there is a `feasible` column) with all objectives known, filtered."""
    missing = [o.key for o in objectives if o.key not in wide.columns]
    if missing:
        have = ", ".join(wide.columns)
        raise DecisionError(f"objective {missing[0]!r}: not a column; have {have}")
    cands = wide
    if "feasible" in cands.columns:
        cands = cands[cands["feasible"].fillna(False).astype(bool).to_numpy()]
    cands = cands.dropna(subset=[o.key for o in objectives])
    return apply_filters(cands, filters)


def _params(name: str, spec: Mapping) -> tuple:
    """(rule function, its parameters, top, filters) of one declared rule, validated."""
    kind = spec.get("kind")
    func = KINDS.lookup(kind, f"decision.{name}.kind")
    allowed = list(inspect.signature(func).parameters)[2:]
    params = {k: v for k, v in spec.items() if k not in COMMON}
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise DecisionError(
            f"decision.{name}.{unknown[0]}: unknown parameter for kind {kind}; "
            f"allowed: {', '.join([*COMMON, *allowed])}"
        )
    top = spec.get("top", 1)
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise DecisionError(f"decision.{name}.top={top!r}: must be an integer >= 1")
    return func, params, top, list(spec.get("filters") or [])


def validate_rules(cfg: DictConfig | Mapping) -> None:
    """Check every declared rule's kind, parameters, top and filter syntax before a study runs,
    so a typo fails at start-up instead of after the optimisation (one-line DecisionError)."""
    for name, spec in declared_rules(cfg).items():
        _, _, _, filters = _params(name, spec)
        for text in filters:
            parse_filter(text)


def run_rule(name: str, spec: Mapping, wide: pd.DataFrame, objectives) -> pd.DataFrame:
    """The top-ranked designs of one rule; NoCandidates (one line) if none is left to choose."""
    objectives = parse_objectives(objectives)
    func, params, top, filters = _params(name, spec)
    cands = candidates(wide, objectives, filters)
    if cands.empty:
        n_feasible = len(candidates(wide, objectives))
        raise NoCandidates(
            f"decision rule {name!r}: no candidate left ({len(wide)} designs, "
            f"{n_feasible} feasible with known objectives, 0 pass filters {filters})"
        )
    ranking = func(cands, objectives, **params).head(top)
    ranks = range(1, len(ranking) + 1)
    return ranking.assign(rule=name, kind=spec["kind"], rank=ranks, message=None)


def select(cfg: DictConfig | Mapping, wide: pd.DataFrame, objectives) -> pd.DataFrame:
    """Run every rule in `cfg.decision`: DataFrame(rule, kind, rank, design_id, score, message).

    A rule left without candidates gives one row with design_id and rank NA and the reason in
    `message` (also logged), so a study never fails at the decision step."""
    frames = []
    for name, spec in declared_rules(cfg).items():
        try:
            frames.append(run_rule(name, spec, wide, objectives))
        except NoCandidates as exc:
            log.warning("%s", exc)
            row = {"rule": name, "kind": spec.get("kind"), "message": str(exc)}
            frames.append(pd.DataFrame([row]))
    if not frames:
        return pd.DataFrame(columns=COLUMNS)
    out = pd.concat(frames, ignore_index=True).reindex(columns=COLUMNS)
    return out.astype({"rank": "Int64", "design_id": "Int64", "score": float})
