"""Evaluate batches of designs: evaluation cache, pluggable simulation backend, one write per batch.

`Evaluator(cfg, store, run_id)(X, generation)` returns one row per design of X (same order) with
design_id, the variables, status, failure_reason, battery_mass_kg, feasible, constraint_violation,
cached and every `<scenario>.<metric>`. Designs already in the database with the same variables
and model_hash are read back instead of simulated; duplicates inside a batch are simulated once.
Every row of X is stored (reused ones with `cached_from`), so each evaluation of a run is a row.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

import evpipe
from evpipe.components.base import ConfigError
from evpipe.contract import ALIASES
from evpipe.problem import Problem

log = logging.getLogger(__name__)

STATUS_COLUMNS = ["status", "failure_reason", "battery_mass_kg"]
# backend(designs) -> (per-design status frame in row order, long metrics with positional `row`)
Backend = Callable[[pd.DataFrame], tuple[pd.DataFrame, pd.DataFrame]]


def serial_backend(cfg: DictConfig) -> Backend:
    """Simulate in this process, `cfg.evaluator.chunk_size` designs per evpipe.simulate call."""
    chunk = int(cfg.evaluator.chunk_size)
    if chunk < 1:
        raise ConfigError(f"evaluator.chunk_size: must be >= 1, got {chunk}")

    def run(designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
        parts, metrics = [], []
        for start in range(0, len(designs), chunk):
            res = evpipe.simulate(cfg, designs.iloc[start : start + chunk].reset_index(drop=True))
            parts.append(res.designs[STATUS_COLUMNS])
            metrics.append(res.metrics.assign(row=res.metrics["row"] + start))
        return pd.concat(parts, ignore_index=True), pd.concat(metrics, ignore_index=True)

    return run


def dask_backend(cfg: DictConfig) -> Backend:
    """Simulate on a Dask cluster (evpipe.distributed, imported only when chosen)."""
    from evpipe.distributed import DaskBackend

    return DaskBackend(cfg)


def close_backend(backend: Backend) -> None:
    """Release what a backend holds (the dask one: its client and LocalCluster)."""
    close = getattr(backend, "close", None)
    if close is not None:
        close()


BACKENDS: dict[str, Callable[[DictConfig], Backend]] = {
    "serial": serial_backend,
    "dask": dask_backend,
}


def make_backend(cfg: DictConfig) -> Backend:
    """The simulation backend named by `cfg.evaluator.kind`."""
    kind = cfg.evaluator.get("kind")
    if kind not in BACKENDS:
        raise ConfigError(f"evaluator.kind: unknown {kind!r}; allowed: {sorted(BACKENDS)}")
    return BACKENDS[kind](cfg)


def wide_metrics(metrics: pd.DataFrame, n: int) -> pd.DataFrame:
    """Long metrics (row, scenario, metric, value) to n rows of sorted `<scenario>.<metric>`."""
    if metrics.empty:
        return pd.DataFrame(index=range(n))
    keyed = metrics.assign(key=metrics["scenario"] + "." + metrics["metric"])
    wide = keyed.pivot(index="row", columns="key", values="value").astype(float)
    wide = wide.reindex(index=range(n), columns=sorted(wide.columns))
    wide.columns.name = None
    return wide


class Evaluator:
    """Evaluate design batches for one run of the store (see the module docstring).

    `variables` are the columns every X has (default: the problem's variables). The aliases
    ns, np, emf, rg are always design columns (taken from the config when X lacks them), so the
    model_hash excludes them and the cache matches designs across studies that vary different
    subsets of them.
    """

    def __init__(
        self,
        cfg: DictConfig,
        store,
        run_id: str,
        problem: Problem | None = None,
        backend: Backend | None = None,
        variables: list[str] | None = None,
    ):
        self.store, self.run_id = store, run_id
        self.problem = problem or Problem.from_cfg(cfg)
        self.variables = list(variables) if variables is not None else self.problem.names
        declared_int = {v.name for v in self.problem.variables if v.type == "int"}
        self.int_variables = [v for v in self.variables if v in declared_int | {"ns", "np"}]
        self.dotted = [v for v in self.variables if v not in ALIASES]
        self.model_hash = evpipe.model_hash(cfg, list(dict.fromkeys([*self.variables, *ALIASES])))
        self.use_cache = bool(cfg.db.get("cache", True))
        self.backend = backend or make_backend(cfg)
        self.fixed = {
            alias: OmegaConf.select(cfg, path)
            for alias, path in ALIASES.items()
            if alias not in self.variables
        }

    def close(self) -> None:
        """Release the backend's resources (a Dask LocalCluster); the Evaluator stays usable."""
        close_backend(self.backend)

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, X: pd.DataFrame, generation: int | None = None) -> pd.DataFrame:
        """Evaluate, store in one transaction and return the wide results of the rows of X."""
        X = self.designs(X)
        unique, inverse = self._unique(X)
        results, cached_from = self._lookup(unique)
        metric_columns = [c for c in results.columns if c not in STATUS_COLUMNS]
        wide = pd.concat([X, results.iloc[inverse].reset_index(drop=True)], axis=1)
        wide = wide.assign(**self.fixed)
        wide["feasible"] = self.problem.feasible(wide)
        wide["constraint_violation"] = self.problem.violation(wide)
        wide["cached_from"] = cached_from.iloc[inverse].reset_index(drop=True)
        ids = self.store.write_designs(
            self.run_id,
            self._store_frame(wide),
            _long_metrics(wide[metric_columns]),
            generation=generation,
        )
        wide.insert(0, "design_id", pd.array(ids, dtype="Int64"))
        wide["cached"] = wide.pop("cached_from").notna()
        if len(unique) < len(X):
            log.info(
                "%d of %d designs are duplicates in this batch: simulated once",
                len(X) - len(unique),
                len(X),
            )
        log.info("reused %d of %d from cache", int(cached_from.notna().sum()), len(unique))
        return self._order(wide)

    def designs(self, X: pd.DataFrame) -> pd.DataFrame:
        """X restricted to the variables as floats, int variables rounded to int64."""
        missing = [v for v in self.variables if v not in X.columns]
        if missing:
            raise ConfigError(f"designs: missing variable columns {missing}; need {self.variables}")
        X = X[self.variables].reset_index(drop=True).astype(float)
        for name in self.int_variables:
            X[name] = np.rint(X[name]).astype("int64")
        return X

    def stored(self, generation: int) -> pd.DataFrame | None:
        """The wide rows already stored for this run and generation (None if there are none)."""
        designs = self.store.read_sql(
            "SELECT design_id, ns, np, emf, rg, params_json, feasible, constraint_violation, "
            "cached_from FROM designs WHERE run_id = :run_id AND generation = :gen "
            "ORDER BY design_id",
            {"run_id": self.run_id, "gen": int(generation)},
        )
        if designs.empty:
            return None
        params = [json.loads(p or "{}") for p in designs.pop("params_json")]
        for name in self.dotted:
            designs[name] = [p[name] for p in params]
        wide = pd.concat([designs, self._read_back(designs["design_id"].tolist())], axis=1)
        wide["design_id"] = wide["design_id"].astype("Int64")
        wide["feasible"] = wide["feasible"].astype(bool)
        wide["cached"] = wide.pop("cached_from").notna()
        return self._order(wide)

    def _unique(self, X: pd.DataFrame) -> tuple[pd.DataFrame, np.ndarray]:
        """Unique rows of X (first occurrence order) and each row's index into them."""
        codes = X.groupby(self.variables, sort=False).ngroup().to_numpy()
        first = pd.Series(np.arange(len(X))).groupby(codes).first().to_numpy()
        return X.iloc[first].reset_index(drop=True), codes

    def _lookup(self, unique: pd.DataFrame) -> tuple[pd.DataFrame, pd.Series]:
        """Results of the unique designs (cache first, then simulation) and their cache origin."""
        hits = pd.Series(pd.NA, index=range(len(unique)), dtype="Int64")
        if self.use_cache:
            keys = self._keys(unique.assign(**self.fixed))
            hits = self.store.cached(self.model_hash, keys)["design_id"].reset_index(drop=True)
        hit = hits.notna().to_numpy()
        parts = []
        if hit.any():
            parts.append(self._read_back(hits[hit].tolist()).set_index(np.flatnonzero(hit)))
        if (~hit).any():
            status, metrics = self.backend(unique[~hit].reset_index(drop=True))
            simulated = pd.concat(
                [status.reset_index(drop=True), wide_metrics(metrics, int((~hit).sum()))], axis=1
            )
            parts.append(simulated.set_index(np.flatnonzero(~hit)))
        return _normalise(pd.concat(parts).sort_index()), hits

    def _read_back(self, ids: list[int]) -> pd.DataFrame:
        """Stored status and metrics of design ids, as wide rows in the order of ids."""
        id_list = ", ".join(str(int(i)) for i in ids)
        designs = self.store.read_sql(
            f"SELECT design_id, {', '.join(STATUS_COLUMNS)} FROM designs "
            f"WHERE design_id IN ({id_list})"
        )
        designs = designs.set_index("design_id").loc[ids].reset_index(drop=True)
        metrics = self.store.metrics_for(ids)
        position = {int(d): i for i, d in enumerate(ids)}
        metrics["row"] = metrics["design_id"].map(position)
        return _normalise(pd.concat([designs, wide_metrics(metrics, len(ids))], axis=1))

    def _keys(self, wide: pd.DataFrame) -> pd.DataFrame:
        """The identifying columns of designs: ns, np, emf, rg and params (dotted variables)."""
        keys = wide[list(ALIASES)].copy()
        keys["params"] = (
            [{k: _plain(v) for k, v in row.items()} for row in wide[self.dotted].to_dict("records")]
            if self.dotted
            else None
        )
        return keys

    def _store_frame(self, wide: pd.DataFrame) -> pd.DataFrame:
        """The designs frame Store.write_designs expects (dotted variables go to params)."""
        frame = self._keys(wide)
        for column in (*STATUS_COLUMNS, "feasible", "constraint_violation"):
            frame[column] = wide[column]
        frame["model_hash"] = self.model_hash
        frame["cached_from"] = wide["cached_from"]
        return frame

    def _order(self, wide: pd.DataFrame) -> pd.DataFrame:
        """Columns in a fixed order: ids, variables, status, feasibility, sorted metrics."""
        head = ["design_id", *dict.fromkeys([*self.variables, *ALIASES])]
        head += [*STATUS_COLUMNS, "feasible", "constraint_violation", "cached"]
        return wide[head + sorted(c for c in wide.columns if c not in head)]


def _normalise(results: pd.DataFrame) -> pd.DataFrame:
    """Same dtypes whether read back or simulated: floats, and None for no failure reason."""
    results = results.copy()
    results["battery_mass_kg"] = results["battery_mass_kg"].astype(float)
    reason = results["failure_reason"].astype(object)
    results["failure_reason"] = reason.where(reason.notna(), None)
    return results


def _long_metrics(wide: pd.DataFrame) -> pd.DataFrame:
    """Wide `<scenario>.<metric>` columns back to long rows (row, scenario, metric, value)."""
    long = (
        wide.rename_axis("row")
        .reset_index()
        .melt(id_vars="row", var_name="key", value_name="value")
    )
    long[["scenario", "metric"]] = long.pop("key").str.split(".", n=1, expand=True)
    return long[["row", "scenario", "metric", "value"]].sort_values(
        ["row", "scenario", "metric"], ignore_index=True
    )


def _plain(value):
    """A numpy scalar as the Python number JSON can hold."""
    return value.item() if isinstance(value, np.generic) else value
