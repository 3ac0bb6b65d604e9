"""Evaluate batches of designs: evaluation cache, pluggable simulation backend, one write per batch.

`Evaluator(cfg, store, run_id)(X, generation)` returns one row per design of X (same order) with
design_id, the variables, status, failure_reason, battery_mass_kg, feasible, constraint_violation,
cached and every `<scenario>.<metric>`. Designs already in the database with the same variables
and model_hash are read back instead of simulated; duplicates inside a batch are simulated once.
Every row of X is stored (reused ones with `cached_from`), so each evaluation of a run is a row.

The two halves can be called apart: `evaluate(X)` simulates (no database write) and returns a
`Batch`; `write(batch, generation)` stores it in one transaction, inside the caller's database
session if one is open. `stage(batch, generation)` defers the write: `flush()` stores every staged
batch in one transaction (a study stores several generations per open of the database). Without a
store, an Evaluator only simulates (no cache, nothing written).

The cache is looked up in memory: an Evaluator reads the keys stored under its model_hash once,
at its first lookup, and adds every batch it writes. A design that another process stores after
that read is simulated again (with the same numbers) instead of reused. The results of the
designs it wrote are kept too, so reusing one of them (a study meeting a design again) reads
nothing back from the database.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd
from omegaconf import DictConfig

import evpipe
from evpipe.backends import STATUS_COLUMNS, Backend, close_backend, make_backend
from evpipe.contract import ALIASES, INTEGER_ALIASES
from evpipe.db.identity import CacheIndex, design_keys, key_tuples
from evpipe.errors import ConfigError
from evpipe.problem import Problem
from evpipe.runinfo import deferred_interrupt

log = logging.getLogger(__name__)


def wide_metrics(metrics: pd.DataFrame, n: int) -> pd.DataFrame:
    """Long metrics (row, scenario, metric, value) to n rows of sorted `<scenario>.<metric>`."""
    if metrics.empty:
        return pd.DataFrame(index=range(n))
    scenario, scenarios = pd.factorize(metrics["scenario"].astype(str))
    metric, names = pd.factorize(metrics["metric"].astype(str))
    pairs, codes = np.unique(scenario * len(names) + metric, return_inverse=True)
    keys = [f"{scenarios[p // len(names)]}.{names[p % len(names)]}" for p in pairs]
    order = np.argsort(keys, kind="stable")  # columns sorted by `<scenario>.<metric>`
    codes = np.argsort(order)[codes]
    names = [keys[i] for i in order]
    table = np.full((n, len(names)), np.nan)
    table[metrics["row"].to_numpy("int64"), codes] = metrics["value"].to_numpy("float64")
    return pd.DataFrame(table, columns=list(names))


#: the wide columns between the variables and the metrics
_OUTCOME = (*STATUS_COLUMNS, "feasible", "constraint_violation", "cached")


@dataclass
class Batch:
    """Evaluated rows of X: their wide results, with design_id once `stored` (or staged).

    `cached_from` is the design each row reuses (NA: simulated), `keys` their cache keys (None
    without the cache) and `metric_columns` the `<scenario>.<metric>` columns of `wide`.
    """

    wide: pd.DataFrame
    metric_columns: list[str]
    cached_from: pd.Series | None = None
    keys: list[tuple] | None = None
    stored: bool = False

    @classmethod
    def of_stored(cls, wide: pd.DataFrame) -> Batch:
        """A batch read back from the database (nothing left to store)."""
        return cls(wide, [], stored=True)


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
        store=None,
        run_id: str | None = None,
        problem: Problem | None = None,
        backend: Backend | None = None,
        variables: list[str] | None = None,
    ):
        self.store, self.run_id = store, run_id
        self.problem = problem or Problem.from_cfg(cfg)
        self.variables = list(variables) if variables is not None else self.problem.names
        declared_int = {v.name for v in self.problem.variables if v.type == "int"}
        self.int_variables = [v for v in self.variables if v in declared_int | {*INTEGER_ALIASES}]
        self.dotted = [v for v in self.variables if v not in ALIASES]
        self.model_hash = evpipe.model_hash(cfg, list(dict.fromkeys([*self.variables, *ALIASES])))
        self.use_cache = store is not None and bool(cfg.db.get("cache", True))
        self.backend = backend or make_backend(cfg)
        self.fixed = _fixed_aliases(cfg, self.variables)
        self._index: CacheIndex | None = None  # read from the store at the first lookup
        self._written: dict[int, tuple[pd.DataFrame, int]] = {}  # design_id -> (results, row)
        self._pending: list[tuple[Batch, int | None]] = []  # staged (batch, generation)
        self._next_id: int | None = None  # the design_id the sequence gives next, once known

    def close(self) -> None:
        """Release the backend's resources (a Dask LocalCluster); the Evaluator stays usable."""
        close_backend(self.backend)

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __call__(self, X: pd.DataFrame, generation: int | None = None) -> pd.DataFrame:
        """Evaluate and store the rows of X (one transaction); their wide results."""
        return self.write(self.evaluate(X), generation)

    def evaluate(self, X: pd.DataFrame) -> Batch:
        """Simulate the distinct rows of X the cache lacks and read back the others (nothing is
        written); the simulation holds no database lock."""
        X = self.designs(X)
        first, inverse = unique_rows(X)
        unique = X.iloc[first].reset_index(drop=True)
        keys = self._cache_keys(X) if self.use_cache else None
        hits = self._cache_hits(None if keys is None else [keys[i] for i in first], len(unique))
        results = self._combine(hits, self._simulate(unique, hits))
        cached_from = hits.iloc[inverse].reset_index(drop=True)
        wide = self._wide(X, results.iloc[inverse], cached_from)
        if len(unique) < len(X):
            log.debug("%d of %d designs are duplicates in this batch: simulated once",
                      len(X) - len(unique), len(X))
        log.debug("reused %d of %d from cache", int(hits.notna().sum()), len(unique))
        metric_columns = [c for c in results.columns if c not in STATUS_COLUMNS]
        return Batch(wide, metric_columns, cached_from, keys)

    def write(self, batch: Batch, generation: int | None = None) -> pd.DataFrame:
        """Store a batch in one transaction (unless it is stored already) and remember its cache
        keys; its wide rows with their new design_ids. Staged batches are stored first (they
        hold the ids the sequence gives next)."""
        if batch.stored:
            return batch.wide
        self.flush()
        with deferred_interrupt():
            ids = self._insert([(batch, generation)])
        return self._remember(batch, ids)

    def stage(self, batch: Batch, generation: int | None = None) -> pd.DataFrame:
        """`write` deferred: the batch waits in memory for `flush`, which stores every staged
        batch in one transaction. Its rows get the design_ids the database's sequence gives
        next (known after a first `write`, which is what stage does until then)."""
        if batch.stored:
            return batch.wide
        if self._next_id is None:
            return self.write(batch, generation)
        self._pending.append((batch, generation))
        return self._remember(batch, list(range(self._next_id, self._next_id + len(batch.wide))))

    @property
    def staged(self) -> int:
        """How many staged batches wait for `flush`."""
        return len(self._pending)

    def flush(self) -> dict[int, int]:
        """Store the staged batches in one transaction. Returns {staged id: stored id} of the
        design_ids that changed (empty unless another process took ids meanwhile); the cache
        and the staged rows follow them."""
        if not self._pending:
            return {}
        staged = np.concatenate([b.wide["design_id"].to_numpy("int64") for b, _ in self._pending])
        with deferred_interrupt(), self.store.session():
            ids = self.store.new_design_ids(len(staged))
            moved = {int(a): int(b) for a, b in zip(staged, ids, strict=True) if a != b}
            if moved:
                self._renumber(moved)
            self._insert(self._pending, ids)
        self._pending = []
        self._next_id = ids[-1] + 1
        return moved

    def _insert(self, batches: list[tuple[Batch, int | None]],
                design_ids: list[int] | None = None) -> list[int]:
        """Store batches (each with its generation) in one transaction; their design_ids. The
        batches are joined first: one designs frame and one long metrics frame for all."""
        wide = pd.concat([b.wide for b, _ in batches], ignore_index=True)
        cached_from = pd.concat([b.cached_from for b, _ in batches], ignore_index=True)
        metric_columns = sorted({c for b, _ in batches for c in b.metric_columns})
        generations = [g for b, g in batches for _ in range(len(b.wide))]
        return self.store.write_designs(self.run_id, self._store_frame(wide, cached_from),
                                        _long_metrics(wide[metric_columns]),
                                        generation=generations, design_ids=design_ids)

    def _remember(self, batch: Batch, ids: list[int]) -> pd.DataFrame:
        """Give a written or staged batch its design_ids; index its keys and keep its results
        (a later reuse reads them from memory)."""
        if self._index is not None:
            self._index.add(batch.keys, ids, batch.wide["status"])
            results = batch.wide[[*STATUS_COLUMNS, *batch.metric_columns]]
            self._written.update((i, (results, row)) for row, i in enumerate(ids))
        if ids:
            self._next_id = ids[-1] + 1
        wide = batch.wide.copy()
        wide.insert(0, "design_id", pd.array(ids, dtype="Int64"))
        batch.wide, batch.stored = wide, True
        return wide

    def _renumber(self, moved: dict[int, int]) -> None:
        """Follow staged designs whose design_id changed: staged rows, reuse links, cache."""
        def follow(ids: pd.Series) -> pd.Series:
            return ids.map(lambda i: moved.get(int(i), i) if pd.notna(i) else i).astype("Int64")

        for batch, _ in self._pending:
            batch.wide["design_id"] = follow(batch.wide["design_id"])
            batch.cached_from = follow(batch.cached_from)
        if self._index is not None:
            self._index.renumber(moved)
        self._written = {moved.get(i, i): v for i, v in self._written.items()}

    def _wide(self, X: pd.DataFrame, results: pd.DataFrame, cached_from: pd.Series):
        """Rows of X with their results, fixed aliases, feasibility and whether reused."""
        wide = pd.concat([X, results.reset_index(drop=True)], axis=1).assign(**self.fixed)
        wide["constraint_violation"] = self.problem.violation(wide)
        wide["feasible"] = self.problem.satisfied(wide["constraint_violation"])
        wide["cached"] = cached_from.notna().to_numpy()
        return self._order(wide)

    def designs(self, X: pd.DataFrame) -> pd.DataFrame:
        """X restricted to the variables as floats, int variables rounded to int64."""
        missing = [v for v in self.variables if v not in X.columns]
        if missing:
            raise ConfigError(f"designs: missing variable columns {missing}; need {self.variables}")
        values = X[self.variables].to_numpy(dtype=float)
        return pd.DataFrame({
            name: np.rint(column).astype("int64") if name in self.int_variables else column
            for name, column in zip(self.variables, values.T, strict=True)
        }, index=pd.RangeIndex(len(X)))

    def stored(self, generation: int) -> pd.DataFrame | None:
        """The wide rows already stored for this run and generation (None if there are none)."""
        with self.store.session():
            designs = self.store.designs(self.run_id, generation=generation)
            if designs.empty:
                return None
            back = self._read_back(designs["design_id"].tolist())
        designs = designs[["design_id", *ALIASES, "params_json", "feasible",
                           "constraint_violation", "cached_from"]]
        params = [json.loads(p or "{}") for p in designs.pop("params_json")]
        for name in self.dotted:
            designs[name] = [p[name] for p in params]
        wide = pd.concat([designs, back], axis=1)
        wide["design_id"] = wide["design_id"].astype("Int64")
        wide["feasible"] = wide["feasible"].astype(bool)
        wide["cached"] = wide.pop("cached_from").notna()
        return self._order(wide)

    def _cache_keys(self, X: pd.DataFrame) -> list[tuple]:
        """The cache key of each row of X (designs with the fixed aliases)."""
        return key_tuples(design_keys(self._keys(X.assign(**self.fixed))))

    def _cache_hits(self, keys: list[tuple] | None, n: int) -> pd.Series:
        """design_id of the stored design to reuse for each of the n unique designs with these
        cache keys (NA: simulate it; all NA without the cache, keys None)."""
        if keys is None:
            return pd.Series(pd.NA, index=range(n), dtype="Int64")
        if self._index is None:
            self._index = self.store.cache_index(self.model_hash)
        return pd.Series(self._index.lookup(keys), dtype="Int64")

    def _simulate(self, unique: pd.DataFrame, hits: pd.Series) -> pd.DataFrame | None:
        """Status and metrics of the unique designs the cache lacks, on their positions in
        `unique` (None when every design is cached). No database access."""
        miss = hits.isna().to_numpy()
        if not miss.any():
            return None
        status, metrics = self.backend(unique[miss].reset_index(drop=True))
        simulated = pd.concat([status.reset_index(drop=True), metrics], axis=1)
        return simulated.set_index(np.flatnonzero(miss))

    def _combine(self, hits: pd.Series, simulated: pd.DataFrame | None) -> pd.DataFrame:
        """Results of every unique design: read back from the cache, or simulated."""
        hit = hits.notna().to_numpy()
        parts = []
        if hit.any():
            parts.append(self._read_back(hits[hit].tolist()).set_index(np.flatnonzero(hit)))
        if simulated is not None:
            parts.append(simulated)
        return _normalise(parts[0] if len(parts) == 1 else pd.concat(parts).sort_index())

    def _read_back(self, ids: list[int]) -> pd.DataFrame:
        """Stored status and metrics of design ids, as wide rows in the order of ids."""
        if all(i in self._written for i in ids):
            return self._remembered(ids)
        with self.store.session():
            designs = self.store.designs(design_ids=ids)[["design_id", *STATUS_COLUMNS]]
            metrics = self.store.metrics_for(ids)
        designs = designs.set_index("design_id").loc[ids].reset_index(drop=True)
        position = {int(d): i for i, d in enumerate(ids)}
        metrics["row"] = metrics["design_id"].map(position)
        return _normalise(pd.concat([designs, wide_metrics(metrics, len(ids))], axis=1))

    def _remembered(self, ids: list[int]) -> pd.DataFrame:
        """`_read_back` of designs this Evaluator wrote, from memory: the same frame (metric
        columns sorted; a metric without any value among the ids is absent, as it is unstored)."""
        rows = pd.concat([results.iloc[[row]] for results, row in map(self._written.get, ids)],
                         ignore_index=True)
        metrics = rows.drop(columns=STATUS_COLUMNS).dropna(axis=1, how="all")
        return _normalise(pd.concat([rows[STATUS_COLUMNS], metrics[sorted(metrics.columns)]],
                                    axis=1))

    def _keys(self, wide: pd.DataFrame) -> pd.DataFrame:
        """The identifying columns of designs: ns, np, emf, rg and params (dotted variables)."""
        return pd.DataFrame(self._key_columns(wide), index=wide.index)

    def _key_columns(self, wide: pd.DataFrame) -> dict:
        """`_keys` as columns by name (a frame is built once, by the caller)."""
        columns = {alias: wide[alias] for alias in ALIASES}
        columns["params"] = (
            [{k: _plain(v) for k, v in row.items()} for row in wide[self.dotted].to_dict("records")]
            if self.dotted
            else None
        )
        return columns

    def _store_frame(self, wide: pd.DataFrame, cached_from: pd.Series) -> pd.DataFrame:
        """The designs frame Store.write_designs expects (dotted variables go to params)."""
        columns = self._key_columns(wide)
        for column in (*STATUS_COLUMNS, "feasible", "constraint_violation"):
            columns[column] = wide[column]
        columns["model_hash"] = self.model_hash
        columns["cached_from"] = cached_from.to_numpy()
        return pd.DataFrame(columns, index=wide.index)

    def _order(self, wide: pd.DataFrame) -> pd.DataFrame:
        """Columns in a fixed order: ids, variables, status, feasibility, sorted metrics."""
        head = ["design_id", *dict.fromkeys([*self.variables, *ALIASES]), *_OUTCOME]
        head = [c for c in head if c in wide.columns]  # design_id: once stored
        return wide[head + sorted(c for c in wide.columns if c not in head)]


def unique_rows(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Positions of the first occurrence of each distinct row (in order), and each row's index
    into them."""
    index: dict[tuple, int] = {}
    first, codes = [], np.empty(len(frame), dtype=np.int64)
    for i, row in enumerate(frame.itertuples(index=False, name=None)):  # () without variables
        code = index.setdefault(row, len(first))
        if code == len(first):
            first.append(i)
        codes[i] = code
    return np.array(first, dtype=np.int64), codes


def _normalise(results: pd.DataFrame) -> pd.DataFrame:
    """Same dtypes whether read back or simulated: floats, and None for no failure reason."""
    results = results.copy()
    results["battery_mass_kg"] = results["battery_mass_kg"].astype(float)
    reason = results["failure_reason"].astype(object)
    results["failure_reason"] = reason.where(reason.notna(), None)
    return results


def _long_metrics(wide: pd.DataFrame) -> pd.DataFrame:
    """Wide `<scenario>.<metric>` columns back to long rows (row, scenario, metric, value),
    ordered by row, scenario, metric."""
    pairs = sorted((*str(c).split(".", 1), c) for c in wide.columns)
    n, k = len(wide), len(pairs)
    values = wide[[c for _, _, c in pairs]].to_numpy("float64")

    def repeated(names: list[str]) -> pd.Categorical:  # codes, not n * k Python strings
        codes, uniques = pd.factorize(np.array(names, dtype=object))
        return pd.Categorical.from_codes(np.tile(codes, n), categories=uniques.astype(str))

    return pd.DataFrame(
        {
            "row": np.repeat(np.arange(n), k),
            "scenario": repeated([p[0] for p in pairs]),
            "metric": repeated([p[1] for p in pairs]),
            "value": values.ravel(),
        }
    )


def _fixed_aliases(cfg: DictConfig, variables: list[str]) -> dict[str, float]:
    """The config's value of each alias that is not a design variable (its component's default
    where the config leaves it out, as for an energy store's ns and np, which it does not use)."""
    model = evpipe.validate(cfg)[0]
    return {alias: model.value(path) for alias, path in ALIASES.items() if alias not in variables}


def _plain(value):
    """A numpy scalar as the Python number JSON can hold."""
    return value.item() if isinstance(value, np.generic) else value
