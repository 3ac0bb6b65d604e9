"""The generation loop of a study: batched evaluation, archive, hypervolume, checkpoint.

One generation: ask the algorithm, evaluate the population in one batch (simulated, nothing
written yet), tell the algorithm. Telling calls the algorithm's pymoo callback, `StudyRecorder`,
which stages the batch and the generation's statistics and updates the archive of non-dominated
feasible designs and its hypervolume. Staged generations are stored together, in one database
session: before each checkpoint, once they have waited FLUSH_S, and when the loop ends or stops
(opening a DuckDB file and checkpointing it on close costs about as much as the writes).

The checkpoint (dill) holds the whole `StudyState`, including the algorithm and its random
generator; it is written before the first generation and after every `checkpoint_every`-th one,
after storing the generations it covers. A resumed study continues from it and replays the
generations stored after it from the database (nothing is simulated or stored twice), so it ends
exactly where an uninterrupted one does. A killed study (SIGKILL) loses the generations it had
not stored yet; its resumption simulates them again.
"""

from __future__ import annotations

import logging
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import dill
import numpy as np
import pandas as pd
from pymoo.core.algorithm import Algorithm
from pymoo.core.callback import Callback
from pymoo.indicators.hv import HV
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from evpipe.db.store import utc_now
from evpipe.errors import ConfigError
from evpipe.evaluate import unique_rows
from evpipe.heap import frozen
from evpipe.problem import Problem
from evpipe.progress import study_line
from evpipe.runinfo import deferred_interrupt

log = logging.getLogger(__name__)

HV_REF = 1.1  # reference point in normalised objectives (1 = worst of the first population)
FLUSH_S = 5.0  # longest wait of a staged generation for the database (a killed run loses it)


@dataclass
class StudyState:
    """Everything a checkpoint holds; `generation` is the last completed generation."""

    fingerprint: str
    algorithm: Algorithm
    n_gen: int
    generation: int = 0
    n_evals: int = 0
    n_feasible: int = 0  # feasible evaluations so far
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
    """Read a state written by save_checkpoint; ConfigError (one line) for a file that is not
    one (damaged, truncated, or something else under the checkpoint's name)."""
    try:
        with open(path, "rb") as f:
            state = dill.load(f)
    except Exception as exc:  # unpickling garbage fails in many ways (EOF, bad opcode, imports)
        message = str(exc).strip().splitlines()
        raise _unreadable(path, f"{type(exc).__name__}: {message[0] if message else ''}") from None
    if not isinstance(state, StudyState):
        raise _unreadable(path, f"it holds a {type(state).__name__}")
    return state


def _unreadable(path: Path, why: str) -> ConfigError:
    return ConfigError(
        f"resume: checkpoint {path} is not a readable evpipe checkpoint ({why}); start a new "
        "run instead (the evaluation cache reuses every design already stored)"
    )


def update_archive(archive: pd.DataFrame | None, wide: pd.DataFrame, problem: Problem):
    """Non-dominated feasible designs of everything evaluated so far (first evaluation kept).

    Without any feasible design, the archive is the single least infeasible one (lowest
    constraint violation, then lowest design_id).
    """
    if archive is not None and archive["feasible"].all():  # no infeasible design can enter
        wide = wide[wide["feasible"].to_numpy(dtype=bool)]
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


class StudyRecorder(Callback):
    """pymoo callback of a study: after each generation, stage its batch and its statistics
    for the database, then account it in the study state (archive, hypervolume).

    `evaluator.stage(batch, generation)` stages the batch the problem evaluated last; `flush`
    stores the staged generations and their statistics in one database session (the loop calls
    it before each checkpoint, after FLUSH_S and at the end). A generation in `stored_stats`
    already has its statistics row. A checkpoint pickles the recorder as a plain pymoo Callback
    (it holds the database); a resumed study attaches a new one.
    """

    def __init__(self, state: StudyState, problem: Problem, evaluator, store, run_id: str,
                 stored_stats: set[int]):
        super().__init__()
        self.state, self.problem, self.evaluator = state, problem, evaluator
        self.store, self.run_id, self.stored_stats = store, run_id, stored_stats
        self.stats: list[tuple] = []  # generations rows not stored yet
        self.flushed_s = time.monotonic()

    def notify(self, algorithm: Algorithm) -> None:
        generation = int(algorithm.n_iter)
        wide = self.evaluator.stage(algorithm.problem.last, generation)
        hv = _account(self.state, self.problem, generation, wide)
        if generation not in self.stored_stats:
            self.stats.append((generation, len(wide), int((~wide["cached"]).sum()),
                               int(wide["feasible"].sum()), hv, utc_now()))
        _log_shortfall(algorithm, generation, len(wide))

    def due(self) -> bool:
        """Whether the staged generations have waited FLUSH_S."""
        return time.monotonic() - self.flushed_s >= FLUSH_S

    def flush(self) -> None:
        """Store the staged generations and their statistics in one database session."""
        if not (self.stats or self.evaluator.staged):
            return
        with deferred_interrupt(), self.store.session():
            moved = self.evaluator.flush()
            self.store.write_generations(self.run_id, self.stats)
        self.stats, self.flushed_s = [], time.monotonic()
        archive = self.state.archive
        if moved and archive is not None:  # another process took the ids staged rows expected
            archive["design_id"] = archive["design_id"].map(
                lambda i: moved.get(int(i), i)).astype("Int64")

    def __reduce__(self):
        return Callback, ()


def _account(state: StudyState, problem: Problem, generation: int, wide: pd.DataFrame):
    """Add a stored generation to the state: counts, archive, hypervolume (returned)."""
    state.generation = generation
    state.n_evals += len(wide)
    state.n_feasible += int(wide["feasible"].sum())
    state.archive = update_archive(state.archive, wide, problem)
    fix_normalisation(state, wide, problem)
    state.hypervolume.append(hypervolume(state, problem))
    return state.hypervolume[-1]


def run_generations(
    state: StudyState,
    problem: Problem,
    evaluator,
    store,
    run_id: str,
    checkpoint: Path,
    stored_generations: tuple[set[int], set[int]] = (set(), set()),
    callback: Callable[[int], None] | None = None,
    checkpoint_every: int = 1,
) -> StudyState:
    """Run the remaining generations of `state`, evaluating with `evaluator` (its `evaluate`
    unless the problem already has a batch function); checkpoint at the start of a new study and
    after every `checkpoint_every`-th generation; `callback(generation)` after each one.
    `stored_generations`: those that already have designs / statistics in the database."""
    algorithm = state.algorithm
    if algorithm.problem.batch is None:
        algorithm.problem.batch = evaluator.evaluate
    recorder = algorithm.callback = StudyRecorder(state, problem, evaluator, store, run_id,
                                                  stored_generations[1])
    if state.generation == 0:
        save_checkpoint(state, checkpoint)  # a stop in the first generations can be resumed
    with frozen(), study_line(state, run_id) as progress:
        try:
            while algorithm.has_next():
                pop = algorithm.ask()
                if pop is None:
                    break
                generation = int(algorithm.n_iter)
                algorithm.evaluator.eval(algorithm.problem, pop)
                algorithm.tell(infills=pop)  # StudyRecorder stages and accounts the generation
                if generation % checkpoint_every == 0:
                    recorder.flush()  # the checkpoint's generations are in the database
                    save_checkpoint(state, checkpoint)
                elif recorder.due():
                    recorder.flush()
                progress.update()
                if callback is not None:
                    callback(generation)
        finally:
            recorder.flush()  # every completed generation, also when stopped
    return state


def _log_shortfall(algorithm: Algorithm, generation: int, n: int) -> None:
    """Say so when a generation has fewer evaluations than the algorithm's population."""
    expected = getattr(algorithm, "pop_size" if generation == 1 else "n_offsprings", None)
    if expected and n < expected:
        log.debug(
            "generation %d: %d evaluations instead of %d (duplicate designs eliminated)",
            generation,
            n,
            expected,
        )
