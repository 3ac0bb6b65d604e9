"""Simulation backends: where the designs of a batch are simulated (`evaluator.kind`).

A backend is a callable `designs -> (status, metrics)`: the per-design status frame
(STATUS_COLUMNS) and the metrics as sorted `<scenario>.<metric>` columns (`SimResult.table`),
both one row per design in order. It never touches the database. Both backends cut a batch into
chunks of at most `evaluator.chunk_size` designs (bounding peak memory) and put the chunks'
results back together with `combine`.

- `serial`: this process, one `evpipe.simulate` call per chunk.
- `dask`: a Dask cluster, one task per chunk (`evpipe.distributed`, imported only when chosen).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import cache
from typing import TYPE_CHECKING

import pandas as pd
from omegaconf import DictConfig

import evpipe
from evpipe.registry import Registry
from evpipe.runinfo import deferred_interrupt
from evpipe.settings import setting

if TYPE_CHECKING:
    from evpipe.sim.api import Simulation

STATUS_COLUMNS = ["status", "failure_reason", "battery_mass_kg"]
Backend = Callable[[pd.DataFrame], tuple[pd.DataFrame, pd.DataFrame]]
#: evaluator.kind -> factory(cfg) -> Backend
BACKENDS = Registry("evaluator.kind")


def simulate_status(sim: Simulation, designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Simulate one chunk: its status frame and metric table (`SimResult.table`)."""
    with deferred_interrupt():
        res = sim(designs)
    return res.designs[STATUS_COLUMNS], res.table()


def chunks(designs: pd.DataFrame, size: int) -> list[pd.DataFrame]:
    """The chunks of at most `size` designs, in order (index reset)."""
    return [designs.iloc[s : s + size].reset_index(drop=True)
            for s in range(0, len(designs), size)]


def combine(parts: Iterable[tuple[pd.DataFrame, pd.DataFrame]]):
    """The chunks' (status, metrics), in order, as one batch's."""
    status, metrics = zip(*parts, strict=True)
    return pd.concat(status, ignore_index=True), pd.concat(metrics, ignore_index=True)


@BACKENDS.register("serial")
def serial_backend(cfg: DictConfig) -> Backend:
    """Simulate in this process, `cfg.evaluator.chunk_size` designs per evpipe.simulate call."""
    size = setting("evaluator", cfg.evaluator, "chunk_size")
    prepared = cache(lambda: evpipe.Simulation.of(cfg))  # validated at the first batch

    def run(designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
        return combine(simulate_status(prepared(), part) for part in chunks(designs, size))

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
