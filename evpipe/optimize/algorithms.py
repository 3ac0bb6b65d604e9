"""pymoo side of a study: the vectorised Problem, the integer repair and the algorithms.

`make_algorithm(opt, problem)` builds the algorithm named by `optimizer.kind` (a builder of
`ALGORITHMS`: nsga2, nsga3, ctaea, random, grid, lhs, sobol) and returns it with the number of
generations it runs.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from pymoo.algorithms.moo.ctaea import CTAEA
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.moo.nsga3 import NSGA3
from pymoo.core.algorithm import Algorithm
from pymoo.core.population import Population
from pymoo.core.problem import Problem as PymooProblem
from pymoo.core.repair import Repair
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.sampling.rnd import FloatRandomSampling
from pymoo.util.optimum import filter_optimum
from pymoo.util.ref_dirs import get_reference_directions

from evpipe.components.base import check_value
from evpipe.errors import ConfigError
from evpipe.evaluate import Batch, Evaluator
from evpipe.optimize import qmc
from evpipe.problem import Problem
from evpipe.registry import Registry
from evpipe.settings import LEVELS, setting

MAX_GRID_POINTS = 1_000_000
MAX_REF_DIRS = 10_000


class EVProblem(PymooProblem):
    """Vectorised pymoo Problem: a whole population is one `batch(X) -> Batch` call.

    `EVProblem.from_cfg(cfg)` simulates in memory (nothing stored), for pymoo's own `minimize`;
    a study attaches the batch function of its Evaluator at run time (left out of checkpoints).
    `last` is the Batch of the last population (`last.wide`: its variables and metrics).
    """

    def __init__(self, problem: Problem, batch: Callable[[pd.DataFrame], Batch] | None = None):
        super().__init__(
            n_var=len(problem.variables),
            n_obj=len(problem.objective_specs),
            n_ieq_constr=len(problem.constraint_names),
            xl=np.array([v.low for v in problem.variables]),
            xu=np.array([v.high for v in problem.variables]),
            exclude_from_serialization=["batch", "last"],
        )
        self.study = problem
        self.batch = batch
        self.last: Batch | None = None

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> EVProblem:
        """The study of `cfg.problem`, each population simulated by `cfg.evaluator`'s backend."""
        problem = Problem.from_cfg(cfg)
        return cls(problem, Evaluator(cfg, problem=problem).evaluate)

    @property
    def repair(self) -> IntegerRepair:
        """The repair that rounds the integer variables (give it to the algorithm)."""
        return IntegerRepair([i for i, v in enumerate(self.study.variables) if v.type == "int"])

    def _evaluate(self, X, out, *args, **kwargs):
        batch = self.batch(pd.DataFrame(X, columns=self.study.names))
        out["F"] = self.study.objectives(batch.wide)
        out["G"] = self.study.constraints(batch.wide)
        self.last = batch


class IntegerRepair(Repair):
    """Round only the integer variables to the nearest integer inside their bounds."""

    def __init__(self, indices: list[int]):
        super().__init__()
        self.indices = list(indices)

    def _do(self, problem, X, **kwargs):
        if not self.indices:
            return X
        X = np.array(X, dtype=float)
        i = self.indices
        X[:, i] = np.clip(np.rint(X[:, i]), problem.xl[i], problem.xu[i])
        return X


class _Archiving(Algorithm):
    """Base of the sampling algorithms: the population is the running non-dominated set."""

    def _initialize_infill(self):
        return self._infill()

    def _initialize_advance(self, infills=None, **kwargs):
        self.pop = filter_optimum(infills, least_infeasible=True)

    def _advance(self, infills=None, **kwargs):
        self.pop = filter_optimum(Population.merge(self.pop, infills), least_infeasible=True)


class RandomSearch(_Archiving):
    """`pop_size` uniformly random designs per generation (integers rounded by the repair)."""

    def __init__(self, pop_size: int, repair: Repair, **kwargs):
        super().__init__(**kwargs)
        self.pop_size, self.repair = pop_size, repair

    def _infill(self):
        pop = FloatRandomSampling().do(self.problem, self.pop_size, random_state=self.random_state)
        return self.repair.do(self.problem, pop)


class GridSearch(_Archiving):
    """Fixed points (a full-factorial grid, a Latin hypercube, Sobol' points), evaluated
    `batch_size` points per generation."""

    def __init__(self, points: np.ndarray, batch_size: int, **kwargs):
        super().__init__(**kwargs)
        self.points, self.batch_size, self.cursor = points, batch_size, 0

    def _infill(self):
        chunk = self.points[self.cursor : self.cursor + self.batch_size]
        self.cursor += len(chunk)
        return Population.new("X", chunk)


def grid_points(problem: Problem, levels) -> np.ndarray:
    """Full-factorial points: `levels` per variable (an int or a {name: int} mapping).

    Integer variables take at most every integer of their range.
    """
    axes = []
    for v in problem.variables:
        n = levels.get(v.name) if OmegaConf.is_dict(levels) or isinstance(levels, dict) else levels
        check_value(f"optimizer.levels[{v.name}]", n, LEVELS)
        axis = np.linspace(v.low, v.high, n)
        axes.append(np.unique(np.rint(axis)) if v.type == "int" else axis)
    total = math.prod(len(a) for a in axes)
    if total > MAX_GRID_POINTS:
        raise ConfigError(f"optimizer.levels: {total} grid points, at most {MAX_GRID_POINTS}")
    return np.array(list(itertools.product(*axes)), dtype=float)


def _operators(opt: DictConfig) -> dict:
    """SBX crossover and polynomial mutation, their keyword arguments from the config."""
    return {
        "crossover": SBX(**OmegaConf.to_container(opt.crossover)),
        "mutation": PM(**OmegaConf.to_container(opt.mutation)),
    }


def _ref_dirs(opt: DictConfig, n_obj: int) -> np.ndarray:
    """Das-Dennis reference directions; refused beyond MAX_REF_DIRS (the algorithms keep a
    square matrix of them)."""
    partitions = setting("optimizer", opt, "n_partitions")
    n = math.comb(partitions + n_obj - 1, n_obj - 1)
    if n > MAX_REF_DIRS:
        raise ConfigError(
            f"optimizer.n_partitions={partitions}: {n} reference directions for {n_obj} "
            f"objectives, at most {MAX_REF_DIRS}; use fewer partitions"
        )
    return get_reference_directions("das-dennis", n_obj, n_partitions=partitions)


#: optimizer.kind -> builder(opt, problem, repair) -> (algorithm, n_gen)
ALGORITHMS = Registry("optimizer.kind")


def make_algorithm(opt: DictConfig, problem: Problem) -> tuple[Algorithm, int]:
    """The pymoo algorithm of `optimizer.kind`, seeded with `optimizer.seed`, and its n_gen."""
    build = ALGORITHMS.lookup(opt.get("kind"))
    return build(opt, problem, EVProblem(problem).repair)


@ALGORITHMS.register("nsga2")
def _nsga2(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    algorithm = NSGA2(pop_size=setting("optimizer", opt, "pop_size"), repair=repair,
                      eliminate_duplicates=bool(opt.eliminate_duplicates), **_operators(opt),
                      seed=int(opt.seed))
    return algorithm, setting("optimizer", opt, "n_gen")


@ALGORITHMS.register("nsga3")
def _nsga3(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    ref_dirs = _ref_dirs(opt, len(problem.objective_specs))
    algorithm = NSGA3(ref_dirs=ref_dirs,
                      pop_size=max(setting("optimizer", opt, "pop_size"), len(ref_dirs)),
                      repair=repair, eliminate_duplicates=bool(opt.eliminate_duplicates),
                      **_operators(opt), seed=int(opt.seed))
    return algorithm, setting("optimizer", opt, "n_gen")


@ALGORITHMS.register("ctaea")
def _ctaea(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    ref_dirs = _ref_dirs(opt, len(problem.objective_specs))
    algorithm = CTAEA(ref_dirs=ref_dirs, repair=repair, **_operators(opt), seed=int(opt.seed))
    return algorithm, setting("optimizer", opt, "n_gen")


@ALGORITHMS.register("random")
def _random(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    algorithm = RandomSearch(setting("optimizer", opt, "pop_size"), repair, seed=int(opt.seed))
    return algorithm, setting("optimizer", opt, "n_gen")


@ALGORITHMS.register("grid")
def _grid(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    points = grid_points(problem, opt.levels)
    batch = setting("optimizer", opt, "batch_size")
    return GridSearch(points, batch, seed=int(opt.seed)), math.ceil(len(points) / batch)


@ALGORITHMS.register("sobol")
@ALGORITHMS.register("lhs")
def _space_filling(opt: DictConfig, problem: Problem, repair: Repair) -> tuple[Algorithm, int]:
    """A Latin hypercube or Sobol' design of experiments (evpipe.optimize.qmc)."""
    points = qmc.points(opt, problem, setting("optimizer", opt, "n_samples"))
    batch = setting("optimizer", opt, "batch_size")
    return GridSearch(points, batch, seed=int(opt.seed)), math.ceil(len(points) / batch)
