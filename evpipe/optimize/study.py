"""The generation loop of a study: batched evaluation, archive, hypervolume, checkpoint.

One generation: ask the algorithm, evaluate the population in one batch (stored in one
transaction), update the archive of non-dominated feasible designs and store the generation's
statistics (in the batch's database session), tell the algorithm. The checkpoint (dill) holds the
whole `StudyState`, including the algorithm and its random generator; it is written before the
first generation and after every `checkpoint_every`-th one. A resumed study continues from it and
replays the generations stored after it from the database (nothing is simulated or stored twice),
so it ends exactly where an uninterrupted one does.
"""

from __future__ import annotations

import logging
import os
import pickle
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import dill
import numpy as np
import pandas as pd
from pymoo.core.algorithm import Algorithm
from pymoo.indicators.hv import HV
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from tqdm import tqdm

from evpipe.evaluate import unique_rows
from evpipe.problem import Problem

log = logging.getLogger(__name__)

HV_REF = 1.1  # reference point in normalised objectives (1 = worst of the first population)


@dataclass
class StudyState:
    """Everything a checkpoint holds; `generation` is the last completed generation."""

    fingerprint: str
    algorithm: Algorithm
    n_gen: int
    generation: int = 0
    n_evals: int = 0
    archive: pd.DataFrame | None = None
    hv_ideal: np.ndarray | None = None
    hv_scale: np.ndarray | None = None
    hypervolume: list = field(default_factory=list)


def save_checkpoint(state: StudyState, path: Path) -> None:
    """Write the state atomically (a half-written checkpoint never replaces a good one).

    The C pickler is some 30x faster than dill's pure-Python one; dill serialises what it cannot
    (lambdas or local classes of a custom algorithm). dill reads both.
    """
    try:
        data = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, AttributeError, TypeError):
        data = dill.dumps(state)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> StudyState:
    """Read a state written by save_checkpoint."""
    with open(path, "rb") as f:
        return dill.load(f)


def update_archive(archive: pd.DataFrame | None, wide: pd.DataFrame, problem: Problem):
    """Non-dominated feasible designs of everything evaluated so far (first evaluation kept).

    Without any feasible design, the archive is the single least infeasible one (lowest
    constraint violation, then lowest design_id).
    """
    pool = wide if archive is None else pd.concat([archive, wide], ignore_index=True)
    first = unique_rows(pool[problem.names])[0]
    feasible = first[pool["feasible"].to_numpy(dtype=bool)[first]]
    if not len(feasible):
        least = pool.iloc[first].sort_values(["constraint_violation", "design_id"]).head(1)
        return least.reset_index(drop=True)
    F = problem.objectives(pool.iloc[feasible])
    front = NonDominatedSorting().do(F, only_non_dominated_front=True)
    return pool.iloc[feasible[np.sort(front)]].reset_index(drop=True)


def hypervolume(state: StudyState, problem: Problem) -> float | None:
    """HV of the archive's feasible front in objectives normalised by the first population."""
    archive = state.archive
    if state.hv_ideal is None or archive is None or not archive["feasible"].all():
        return None
    F = (problem.objectives(archive) - state.hv_ideal) / state.hv_scale
    return float(HV(ref_point=np.full(F.shape[1], HV_REF))(F))


def fix_normalisation(state: StudyState, wide: pd.DataFrame, problem: Problem) -> None:
    """Fix ideal and scale from the first generation with valid designs (kept for the run)."""
    if state.hv_ideal is not None:
        return
    valid = problem.valid(wide)
    if not valid.any():
        return
    F = problem.objectives(wide[valid])
    span = F.max(axis=0) - F.min(axis=0)
    state.hv_ideal, state.hv_scale = F.min(axis=0), np.where(span > 0, span, 1.0)
    bounds = ", ".join(
        f"{o.key} [{lo:.4g}, {lo + sc:.4g}]"
        for o, lo, sc in zip(problem.objective_specs, state.hv_ideal, state.hv_scale, strict=True)
    )
    log.info("hypervolume normalisation (minimisation form): %s", bounds)


def quiet() -> bool:
    """No progress bar when stdout is not a terminal or in CI."""
    return not sys.stdout.isatty() or bool(os.environ.get("CI"))


def run_generations(
    state: StudyState,
    problem: Problem,
    store,
    run_id: str,
    checkpoint: Path,
    stored_generations: set[int],
    callback: Callable[[int], None] | None = None,
    checkpoint_every: int = 1,
) -> StudyState:
    """Run the remaining generations of `state`; checkpoint at the start of a new study and
    after every `checkpoint_every`-th generation."""
    algorithm = state.algorithm
    bar = tqdm(
        total=state.n_gen, initial=state.generation, unit="gen", disable=quiet(), desc=run_id
    )
    if state.generation == 0:
        save_checkpoint(state, checkpoint)  # a stop in the first generations can be resumed
    with bar:
        while algorithm.has_next():
            pop = algorithm.ask()
            if pop is None:
                break
            generation = int(algorithm.n_iter)
            record = partial(_record, state, problem, generation, store, run_id,
                             generation not in stored_generations)
            algorithm.evaluator.eval(algorithm.problem, pop, generation=generation,
                                     after_store=record)
            wide = algorithm.problem.last
            algorithm.tell(infills=pop)
            _log_shortfall(algorithm, generation, len(wide))
            n_feasible = int(wide["feasible"].sum())
            if generation % checkpoint_every == 0:
                save_checkpoint(state, checkpoint)
            hv = state.hypervolume[-1]
            bar.set_postfix(
                evals=state.n_evals,
                feasible=f"{n_feasible}/{len(wide)}",
                hv="-" if hv is None else f"{hv:.4g}",
            )
            bar.update(1)
            if callback is not None:
                callback(generation)
    return state


def _log_shortfall(algorithm: Algorithm, generation: int, n: int) -> None:
    """Say so when a generation has fewer evaluations than the algorithm's population."""
    expected = getattr(algorithm, "pop_size" if generation == 1 else "n_offsprings", None)
    if expected and n < expected:
        log.info(
            "generation %d: %d evaluations instead of %d (duplicate designs eliminated)",
            generation,
            n,
            expected,
        )


def _record(state: StudyState, problem: Problem, generation: int, store, run_id: str,
            write: bool, wide: pd.DataFrame) -> None:
    """Account a stored generation: archive, hypervolume and (when `write`) its generations row.

    Runs right after the batch is stored, in the same database session.
    """
    state.generation = generation
    state.n_evals += len(wide)
    state.archive = update_archive(state.archive, wide, problem)
    fix_normalisation(state, wide, problem)
    state.hypervolume.append(hypervolume(state, problem))
    if write:
        store.write_generation(run_id, generation, len(wide), int((~wide["cached"]).sum()),
                               int(wide["feasible"].sum()), state.hypervolume[-1])
