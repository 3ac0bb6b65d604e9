"""Simulation backends: where the designs of a batch are simulated (`evaluator.kind`).

A backend is a callable `designs -> (status, metrics)`: the per-design status frame
(STATUS_COLUMNS, in row order) and the long metrics with `row` positional in `designs`. It never
touches the database. Both backends cut a batch into chunks of at most `evaluator.chunk_size`
designs (bounding peak memory) and put the chunks' results back together with `combine`.

- `serial`: this process, one `evpipe.simulate` call per chunk.
- `dask`: a Dask cluster, one task per chunk (`evpipe.distributed`, imported only when chosen).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import pandas as pd
from omegaconf import DictConfig

import evpipe
from evpipe.registry import Registry
from evpipe.runinfo import deferred_interrupt
from evpipe.settings import setting

STATUS_COLUMNS = ["status", "failure_reason", "battery_mass_kg"]
Backend = Callable[[pd.DataFrame], tuple[pd.DataFrame, pd.DataFrame]]
#: evaluator.kind -> factory(cfg) -> Backend
BACKENDS = Registry("evaluator.kind")


def simulate_status(cfg: DictConfig, designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Simulate one chunk: its status frame and long metrics (`row` positional in the chunk)."""
    with deferred_interrupt():
        res = evpipe.simulate(cfg, designs)
    return res.designs[STATUS_COLUMNS], res.metrics


def chunks(designs: pd.DataFrame, size: int) -> tuple[range, list[pd.DataFrame]]:
    """The start row of each chunk of at most `size` designs, and the chunks (index reset)."""
    starts = range(0, len(designs), size)
    return starts, [designs.iloc[s : s + size].reset_index(drop=True) for s in starts]


def combine(starts: Iterable[int], parts: Iterable[tuple[pd.DataFrame, pd.DataFrame]]):
    """The chunks' (status, metrics) as one batch's, metric rows shifted by their chunk start."""
    status, metrics = [], []
    for start, (s, m) in zip(starts, parts, strict=True):
        status.append(s)
        metrics.append(m.assign(row=m["row"] + start))
    return pd.concat(status, ignore_index=True), pd.concat(metrics, ignore_index=True)


@BACKENDS.register("serial")
def serial_backend(cfg: DictConfig) -> Backend:
    """Simulate in this process, `cfg.evaluator.chunk_size` designs per evpipe.simulate call."""
    size = setting("evaluator", cfg.evaluator, "chunk_size")

    def run(designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
        starts, parts = chunks(designs, size)
        return combine(starts, (simulate_status(cfg, part) for part in parts))

    return run


BACKENDS.register("dask", "evpipe.distributed:DaskBackend")


def make_backend(cfg: DictConfig) -> Backend:
    """The simulation backend named by `cfg.evaluator.kind`."""
    return BACKENDS.lookup(cfg.evaluator.get("kind"))(cfg)


def close_backend(backend: Backend) -> None:
    """Release what a backend holds (the dask one: its client and LocalCluster)."""
    close = getattr(backend, "close", None)
    if close is not None:
        close()
