"""The `dask` evaluator backend: simulate a batch of designs on a Dask cluster.

The driver (the process running the study) splits each batch into chunks, one Dask task per
chunk; each worker runs `evpipe.simulate` on the resolved config it receives as a plain container
and returns status and metrics. Only the driver touches the results database. Every simulated
design is independent of the others in its batch, so the results are bit-identical to the serial
backend's. Each task also returns the worker's `evpipe.model_hash` of that config, so a worker
whose evpipe code simulates differently from the driver's stops the study with a one-line error
instead of storing other numbers.

`evaluator.address` names the scheduler of a running cluster; empty or null starts a
LocalCluster of `evaluator.n_workers` single-threaded worker processes on first use. The backend
closes what it opened on `close()`, when it is garbage-collected, or at interpreter exit.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import math
import weakref

import pandas as pd
from omegaconf import DictConfig, OmegaConf

import evpipe
from evpipe.backends import chunks, combine, simulate_status
from evpipe.errors import ConfigError
from evpipe.settings import setting
from evpipe.sim.api import Simulation

log = logging.getLogger(__name__)

#: per worker: token -> (its Simulation, model_hash)
_worker_configs: dict[str, tuple[Simulation, str]] = {}


def simulate_chunk(token: str, config: dict, designs: pd.DataFrame):
    """Worker task: simulate `designs` under the config container; return the worker's model
    hash, the per-design status frame and the metric table (`SimResult.table`)."""
    entry = _worker_configs.get(token)
    if entry is None:  # one OmegaConf build per config and worker, not per task
        cfg = OmegaConf.create(config)
        entry = (Simulation.of(cfg), evpipe.model_hash(cfg))
        _worker_configs.clear()
        _worker_configs[token] = entry
    sim, model_hash = entry
    return model_hash, *simulate_status(sim, designs)


class DaskBackend:
    """Callable backend (designs -> status frame, metric table) running on a Dask cluster."""

    def __init__(self, cfg: DictConfig):
        if importlib.util.find_spec("distributed") is None:
            raise ConfigError("evaluator=dask: Dask is not installed; pip install 'evpipe[dask]'")
        ev = cfg.evaluator
        self.address = str(ev.get("address") or "")
        self.n_workers = setting("evaluator", ev, "n_workers")
        self.chunk_size = setting("evaluator", ev, "chunk_size")
        self.timeout_s = setting("evaluator", ev, "timeout_s")
        self.config = OmegaConf.to_container(cfg, resolve=True)
        text = json.dumps(self.config, sort_keys=True, default=str)
        self.token = hashlib.sha256(text.encode()).hexdigest()[:16]
        self.model_hash = evpipe.model_hash(cfg)
        self.client = self.cluster = None
        self._finalizer = None

    def __call__(self, designs: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Simulate in chunks spread evenly over the cluster's threads, results in row order."""
        client = self._connect()
        threads = max(sum(client.nthreads().values()), 1)
        size = min(self.chunk_size, max(math.ceil(len(designs) / threads), 1))
        futures = [client.submit(simulate_chunk, self.token, self.config, part, pure=False)
                   for part in chunks(designs, size)]
        results = client.gather(futures)
        for model_hash, _, _ in results:
            if model_hash != self.model_hash:
                raise ConfigError(
                    f"evaluator=dask: a worker simulates another model (model_hash "
                    f"{model_hash}, driver {self.model_hash}); install the driver's evpipe "
                    "version on every worker"
                )
        return combine((status, table) for _, status, table in results)

    def _connect(self):
        """The client, connecting (or starting the LocalCluster) on first use."""
        if self.client is None:
            self.client = self._remote() if self.address else self._local()
            self._finalizer = weakref.finalize(self, _shutdown, self.client, self.cluster)
            log.info("dask evaluator: %s, %d worker(s)", self.address or "LocalCluster",
                     len(self.client.nthreads()))
        return self.client

    def _remote(self):
        """A client of the scheduler at `address` that has at least one worker."""
        from distributed import Client

        client = None
        try:
            client = Client(self.address, timeout=f"{self.timeout_s}s")
            client.wait_for_workers(1, timeout=self.timeout_s)
        except (OSError, TimeoutError) as exc:
            if client is not None:
                client.close()
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else "timed out"
            raise ConfigError(
                f"evaluator.address={self.address}: no Dask scheduler with a worker within "
                f"{self.timeout_s:g} s ({reason})"
            ) from None
        return client

    def _local(self):
        """A client of a new LocalCluster of single-threaded worker processes."""
        from distributed import Client, LocalCluster

        # ":0": any free port for the scheduler's HTTP server (8787 may belong to another cluster)
        self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1,
                                    processes=True, scheduler_port=0, dashboard_address=":0")
        return Client(self.cluster)

    def close(self) -> None:
        """Close the client and the LocalCluster this backend started (idempotent)."""
        if self._finalizer is not None:
            self._finalizer()
        self.client = self.cluster = None


def _shutdown(client, cluster) -> None:
    client.close()
    if cluster is not None:
        cluster.close()
