"""A run: what it records about itself, where it writes, and its lifecycle in the store.

`run_record(cfg)` is what a run records (experiment, mode, seed, full config, Hydra overrides);
the store adds the evpipe version, git commit, host and pid (`evpipe.db.Store.start_run`).
`recorded_run(store, cfg)` is the one lifecycle every mode uses: it starts (or resumes) the run
and finishes it as `finished`, `interrupted` (Ctrl-C) or `failed` (any other exception), saying
so in the log with the same words the database records.
"""

from __future__ import annotations

import hashlib
import logging
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)


def _hydra_job() -> dict:
    """Overrides, output dir and sweep info of the running Hydra job (empty outside Hydra)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return {"overrides": [], "output_dir": None, "sweep_dir": None, "job_num": None}
    hc = HydraConfig.get()
    multirun = str(hc.mode) == "RunMode.MULTIRUN"
    return {
        "overrides": list(hc.overrides.task),
        "output_dir": hc.runtime.output_dir,
        "sweep_dir": str(Path(hc.sweep.dir).resolve()) if multirun else None,
        "job_num": int(hc.job.num) if multirun else None,
    }


def config_yaml(cfg: DictConfig) -> str:
    """The full resolved config as YAML (what the run actually used)."""
    return OmegaConf.to_yaml(cfg, resolve=True)


def run_record(cfg: DictConfig) -> dict:
    """Keyword arguments for `Store.start_run` describing this run."""
    text = config_yaml(cfg)
    return {
        "experiment": cfg.name,
        "mode": cfg.mode,
        "seed": int(cfg.seed),
        "config_yaml": text,
        "config_hash": hashlib.sha256(text.encode()).hexdigest()[:16],
        **_hydra_job(),
    }


def output_dir() -> Path | None:
    """The running Hydra job's output directory (None outside Hydra)."""
    out = _hydra_job()["output_dir"]
    return None if out is None else Path(out)


@contextmanager
def recorded_run(store, cfg: DictConfig, *, mode: str | None = None,
                 resume: str | None = None) -> Iterator[str]:
    """Start a run of `cfg` (recorded under `mode`, default `cfg.mode`), or resume the stored
    run `resume`; yield its run_id and store how it ended: `finished` when the block completes,
    `interrupted` on KeyboardInterrupt (the exception propagates) and `failed` on any other
    exception (it propagates too)."""
    if resume is None:
        record = run_record(cfg)
        if mode is not None:
            record["mode"] = mode
        run_id, mode = store.start_run(**record), record["mode"]
    else:
        store.resume_run(resume)
        run_id, mode = resume, mode or cfg.mode
    try:
        yield run_id
    except KeyboardInterrupt:
        store.finish_run(run_id, "interrupted")
        hint = f"; continue it with resume={run_id}" if mode == "optimize" else ""
        log.warning("run %s (%s) stored as 'interrupted'%s", run_id, mode, hint)
        raise
    except BaseException as exc:
        store.finish_run(run_id, "failed")
        log.error("run %s (%s) stored as 'failed': %s", run_id, mode, exc)
        raise
    store.finish_run(run_id, "finished")


@contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) until the block ends, then deliver it to the handler in place before.

    A KeyboardInterrupt raised inside numba-compiled code, or inside DuckDB while it reads a
    batch, surfaces as another error (or crashes the process); held back to the end of a
    simulation chunk or a database write (about a second at most), Ctrl-C stops a run cleanly,
    stored as interrupted. A process that ignores SIGINT keeps ignoring it. Outside the main
    thread signals cannot be handled: no-op.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        signal.raise_signal(signal.SIGINT)  # handled as if it arrived now
