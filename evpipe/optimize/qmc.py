"""Space-filling designs of experiments: Latin hypercube (`lhs`) and scrambled Sobol' (`sobol`)
points from scipy.stats.qmc, evaluated like the grid, `batch_size` points per generation.

The unit-cube points map linearly onto each variable's bounds; an integer variable takes
floor(low + u (high - low + 1)), so every integer of its range has the same share of the points.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig
from scipy.stats import qmc

from evpipe.errors import ConfigError
from evpipe.problem import Problem
from evpipe.settings import setting


def _engine(opt: DictConfig, d: int, n: int) -> qmc.QMCEngine:
    optimization = setting("optimizer", opt, "optimization")
    if opt.kind == "lhs":
        return qmc.LatinHypercube(d, optimization=optimization, rng=int(opt.seed))
    if n & (n - 1):
        raise ConfigError(f"optimizer.n_samples={n}: Sobol' points need a power of 2 (their "
                          "balance holds only there), e.g. 1024")
    return qmc.Sobol(d, optimization=optimization, rng=int(opt.seed))


def points(opt: DictConfig, problem: Problem, n: int) -> np.ndarray:
    """`n` points of the `optimizer.kind` design in the variables' bounds (n x n_var)."""
    unit = _engine(opt, len(problem.variables), n).random(n)
    columns = []
    for j, v in enumerate(problem.variables):
        if v.type == "int":
            columns.append(np.minimum(np.floor(v.low + unit[:, j] * (v.high - v.low + 1)), v.high))
        else:
            columns.append(v.low + unit[:, j] * (v.high - v.low))
    return np.column_stack(columns)

