"""Verification of the picks by the paper's three-phase motor model (`cfg.verification`).

Each pick is simulated again over the study's own scenarios with the motor read by another
option of the motor group, by default `pmsm_abc` (the phase currents integrated in time, eqs
7-12 of the paper). The machine stays the study's (limits, EMF, inertia, losses); only the keys
listed in `circuit` come from that option: the reading (`kind`) and the electrical circuit
(R, L, M), since the in-phase voltage of the paper's inverter needs the small reactance of
pmsm_phasor/pmsm_abc to deliver power. The report sets each metric of the fast model (the
study's stored value) against the three-phase one, and flags a pick whose constraints the
three-phase model does not confirm.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tabulate import tabulate

from evpipe.analysis import common
from evpipe.contract import ALIASES
from evpipe.errors import ConfigError
from evpipe.evaluate import Evaluator
from evpipe.runinfo import recorded_run

log = logging.getLogger(__name__)

ANALYSIS = "verification"
IDS = ["pick_design_id", "design_id", "model"]


@dataclass(frozen=True)
class Spec:
    """The validated `cfg.verification`: the motor option and the keys taken from it."""

    motor: str
    circuit: tuple[str, ...]
    max_rank: int

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> Spec:
        spec = OmegaConf.to_container(cfg.verification, resolve=True)
        unknown = sorted(set(spec) - {"motor", "circuit", "max_rank"})
        if unknown:
            raise ConfigError(f"verification.{unknown[0]}: unknown key; allowed: motor, "
                              "circuit, max_rank")
        circuit = spec.get("circuit") or []
        if not isinstance(circuit, list) or not all(isinstance(k, str) for k in circuit):
            raise ConfigError(f"verification.circuit={circuit!r}: must be a list of motor keys")
        max_rank = common.setting("verification", spec, "max_rank", 1, 1, 100)
        return cls(str(spec.get("motor")), tuple(circuit), max_rank)

    def motor_section(self, source: DictConfig) -> dict:
        """The study's motor with the `circuit` keys of the verifying option."""
        option = common.compose_options({"motor": self.motor})["motor"]
        motor = OmegaConf.to_container(source.motor, resolve=True)
        missing = [k for k in self.circuit if k not in option]
        if missing:
            raise ConfigError(f"verification.circuit: {missing[0]!r} is not a key of motor="
                              f"{self.motor}; allowed: {', '.join(option)}")
        return {**motor, **{k: option[k] for k in self.circuit}}


def run(cfg: DictConfig, store, study_id: str) -> str:
    """Simulate the study's picks with the verifying motor; returns the run_id."""
    spec = Spec.from_cfg(cfg)
    source = common.stored_config(store, study_id)
    motor = spec.motor_section(source)
    ver_cfg = common.analysis_config(source, "verify", motor=motor)
    ver_cfg.verification = OmegaConf.to_container(cfg.verification, resolve=True)
    picks = common.load_picks(store, study_id, spec.max_rank)
    X = picks.drop(columns=["design_id", "rules"])
    case = json.dumps({"motor": {k: motor[k] for k in spec.circuit}}, sort_keys=True)
    with recorded_run(store, ver_cfg) as run_id:
        with Evaluator(ver_cfg, store, run_id, variables=list(X.columns)) as evaluator:
            batch = evaluator.evaluate(X)
            with store.session():  # the rows and their links: one open of the database
                wide = evaluator.write(batch)
                store.write_pick_evaluations(run_id, pd.DataFrame({
                    "analysis": ANALYSIS, "source_run_id": study_id,
                    "pick_design_id": picks["design_id"].to_numpy(),
                    "design_id": wide["design_id"].astype("int64").to_numpy(),
                    "case_label": f"motor={spec.motor}", "case_json": case}))
    log.info("verified %d pick(s) of run %s with motor=%s in run %s", len(picks), study_id,
             spec.motor, run_id)
    print(summary_text(store, study_id, run_id, ver_cfg))
    return run_id


def load_pairs(store, study_id: str, run_id: str) -> pd.DataFrame:
    """One row per pick and model ('fast': the study's row, the verifying run's otherwise):
    pick_design_id, design_id, model, status, feasible and every wide column."""
    links = store.pick_evaluations(study_id, ANALYSIS)
    links = links[links["run_id"] == run_id]
    fast = common.designs_wide(store, links["pick_design_id"]).assign(
        pick_design_id=lambda w: w["design_id"], model="fast")
    label = dict(zip(links["design_id"], links["case_label"], strict=True))
    pick_of = dict(zip(links["design_id"], links["pick_design_id"], strict=True))
    other = common.designs_wide(store, links["design_id"]).assign(
        pick_design_id=lambda w: w["design_id"].map(pick_of),
        model=lambda w: w["design_id"].map(label))
    return pd.concat([fast, other], ignore_index=True).sort_values(["pick_design_id", "model"])


def verdicts(pairs: pd.DataFrame, constraints) -> pd.DataFrame:
    """Per pick: feasible in each model, and the constraints the verifying model does not
    confirm (with its margin, in the constraint's unit)."""
    m = common.margins(pairs, constraints, IDS)
    rows = []
    for pick, group in pairs.groupby("pick_design_id", sort=True):
        fast = group[group["model"] == "fast"].iloc[0]
        for _, other in group[group["model"] != "fast"].iterrows():
            mine = m[(m["design_id"] == other["design_id"]) & (m["model"] == other["model"])]
            broken = mine[~(mine["margin"] >= 0)]
            if other["status"] != "ok":
                verdict = f"not confirmed: {other['failure_reason']}"
            elif broken.empty:
                verdict = "confirmed"
            else:
                verdict = "NOT confirmed: " + ", ".join(
                    f"{k} (margin {v:.4g})" for k, v in zip(broken["constraint"],
                                                            broken["margin"], strict=True))
            rows.append({"pick": pick, "model": other["model"],
                         "feasible (fast)": bool(fast["feasible"]),
                         "feasible (verifying)": bool(other["feasible"]), "verdict": verdict})
    return pd.DataFrame(rows)


def differences(pairs: pd.DataFrame) -> pd.DataFrame:
    """Per pick and metric: fast value, verifying value, difference and relative difference."""
    keys = sorted(c for c in pairs.columns if "." in c and c not in ALIASES)
    rows = []
    for pick, group in pairs.groupby("pick_design_id", sort=True):
        fast = group[group["model"] == "fast"].iloc[0]
        for _, other in group[group["model"] != "fast"].iterrows():
            for key in keys:
                a, b = float(fast[key]), float(other[key])
                if pd.isna(a) and pd.isna(b):
                    continue
                rows.append({"pick": pick, "metric": key, "fast": a, other["model"]: b,
                             "difference": b - a,
                             "relative": (b - a) / abs(a) if a else float("nan")})
    return pd.DataFrame(rows)


def summary_text(store, study_id: str, run_id: str | None = None,
                 cfg: DictConfig | None = None) -> str:
    """The verdicts and the largest relative difference per metric of a verification run of the
    study (default: the latest), as text; `cfg` is that run's config when the caller has it."""
    run_id = run_id or common.latest_run(store, study_id, ANALYSIS)
    cfg = cfg if cfg is not None else common.stored_config(store, run_id)
    pairs = load_pairs(store, study_id, run_id)
    table = verdicts(pairs, common.judged_constraints(cfg))
    diff = differences(pairs)
    worst = (diff.assign(abs_relative=diff["relative"].abs())
             .groupby("metric")["abs_relative"].max().reset_index())
    return (f"Verification of the picks of run {study_id} (run {run_id})\n"
            + tabulate(table, headers="keys", showindex=False) + "\n\n"
            + tabulate(worst, headers=["metric", "largest |relative difference|"],
                       showindex=False, floatfmt=".3g"))
