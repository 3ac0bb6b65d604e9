"""mode=optimize: run (or resume) the study declared in `cfg.problem` with `cfg.optimizer`.

`main(cfg, store) -> run_id` starts a run (or continues `cfg.resume`: a run_id or `latest`),
runs the generations (each one batch evaluation, stored with its statistics; a checkpoint every
`optimizer.checkpoint_every` generations),
marks the final non-dominated feasible set in `pareto`, prints a Table-2-style summary and
finishes the run ('finished', or 'interrupted' / 'failed' when stopped).
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

import evpipe
from evpipe.backends import close_backend, make_backend
from evpipe.errors import ConfigError, StoreError
from evpipe.evaluate import Batch, Evaluator
from evpipe.optimize.algorithms import EVProblem, make_algorithm
from evpipe.optimize.study import StudyState, load_checkpoint, run_generations
from evpipe.optimize.summary import format_table, pareto_table
from evpipe.problem import Problem
from evpipe.runinfo import recorded_run
from evpipe.settings import setting

log = logging.getLogger(__name__)

__all__ = ["EVProblem", "checkpoint_path", "main"]


def checkpoint_path(cfg: DictConfig, run_id: str) -> Path:
    """Where the run's checkpoint lives: `<optimizer.checkpoint_dir>/<run_id>.pkl`."""
    return Path(cfg.optimizer.checkpoint_dir) / f"{run_id}.pkl"


def main(cfg: DictConfig, store, callback: Callable[[int], None] | None = None) -> str:
    """Run or resume the study; `callback(generation)` is called after each generation (after
    its checkpoint, when one is due)."""
    problem = Problem.from_cfg(cfg)
    every = setting("optimizer", cfg.optimizer, "checkpoint_every")
    fingerprint = _fingerprint(cfg, evpipe.model_hash(cfg, problem.names))
    resume = _resolve_resume(cfg, store) if cfg.get("resume") else None
    if resume:
        state = _load_state(cfg, resume, fingerprint)
    else:
        state = _new_state(cfg, problem, fingerprint)
    backend = make_backend(cfg)
    try:
        with recorded_run(store, cfg, mode="optimize", resume=resume) as run_id:
            evaluator = Evaluator(cfg, store, run_id, problem, backend)
            stored = store.stored_generations(run_id)
            state.algorithm.problem.batch = _batch(evaluator, stored[0], state)
            run_generations(state, problem, evaluator, store, run_id,
                            checkpoint_path(cfg, run_id), stored, callback,
                            checkpoint_every=every)
            _finish(state, problem, store, run_id)
    finally:
        close_backend(backend)
    checkpoint_path(cfg, run_id).unlink(missing_ok=True)  # a finished run cannot be resumed
    return run_id


def _fingerprint(cfg: DictConfig, model_hash: str) -> str:
    """What must not change between an interrupted run and its resumption."""
    optimizer = OmegaConf.to_container(cfg.optimizer, resolve=True)
    for key in ("checkpoint_dir", "checkpoint_every"):  # where and how often, not what
        optimizer.pop(key, None)
    text = OmegaConf.to_yaml(
        OmegaConf.create(
            {"problem": cfg.problem, "optimizer": optimizer, "model_hash": model_hash}
        ),
        resolve=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _new_state(cfg: DictConfig, problem: Problem, fingerprint: str) -> StudyState:
    algorithm, n_gen = make_algorithm(cfg.optimizer, problem)
    algorithm.setup(EVProblem(problem), termination=("n_gen", n_gen), verbose=False)
    return StudyState(fingerprint=fingerprint, algorithm=algorithm, n_gen=n_gen)


def _resolve_resume(cfg: DictConfig, store) -> str:
    """The run to continue: `resume=<run_id>` or the latest optimize run of this experiment."""
    if cfg.resume == "latest":
        run_id = store.latest_run(experiment=cfg.name, mode="optimize")
        if run_id is None:
            raise ConfigError(f"resume=latest: no optimize run of experiment {cfg.name!r} stored")
    else:
        run_id = str(cfg.resume)
    run = store.run(run_id)
    if run["status"] == "finished":
        raise ConfigError(f"resume={run_id}: the run is already finished")
    if run["status"] == "running":  # opening the store marked it interrupted if its process died
        raise ConfigError(
            f"resume={run_id}: the run is still running (pid {run['pid']} on {run['hostname']})"
        )
    return run_id


def _load_state(cfg: DictConfig, run_id: str, fingerprint: str) -> StudyState:
    path = checkpoint_path(cfg, run_id)
    if not path.exists():
        raise ConfigError(f"resume={run_id}: no checkpoint at {path} (optimizer.checkpoint_dir)")
    state = load_checkpoint(path)
    if state.fingerprint != fingerprint:
        raise ConfigError(
            f"resume={run_id}: problem, optimizer or model differ from the interrupted run; "
            "resume with the same config"
        )
    log.info("resuming run %s after generation %d of %d", run_id, state.generation, state.n_gen)
    return state


def _batch(evaluator: Evaluator, stored: set[int], state: StudyState):
    """Evaluate a generation, or read it back when an interrupted attempt already stored it."""
    done = state.generation

    def batch(X: pd.DataFrame) -> Batch:
        generation = int(state.algorithm.n_iter)
        if generation not in stored or generation <= done:
            return evaluator.evaluate(X)
        wide = evaluator.stored(generation)
        expected = evaluator.designs(X)
        if not np.array_equal(wide[evaluator.variables].to_numpy(float), expected.to_numpy(float)):
            raise StoreError(
                f"generation {generation}: stored designs differ from the resumed algorithm's"
            )
        log.info("generation %d read back from the database (stored before the stop)", generation)
        return Batch.of_stored(wide)

    return batch


def _finish(state: StudyState, problem: Problem, store, run_id: str) -> None:
    """Store the Pareto set and print the summary."""
    pareto = state.archive
    feasible = bool(pareto["feasible"].all())
    if not feasible:
        log.warning(
            "no feasible design in run %s: pareto holds the least infeasible design %d (cv %.3g)",
            run_id,
            int(pareto["design_id"].iloc[0]),
            float(pareto["constraint_violation"].iloc[0]),
        )
    store.write_pareto(run_id, [int(i) for i in pareto["design_id"]])
    table = pareto_table(problem, pareto)
    print(format_table(table, feasible))
    log.info(
        "run %s: %d evaluations over %d generations, %d Pareto designs",
        run_id,
        state.n_evals,
        state.generation,
        len(pareto),
    )
