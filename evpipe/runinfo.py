"""What a run records about itself: experiment, seed, full config and Hydra overrides.

The store adds the evpipe version, git commit, host and pid (`evpipe.db.Store.start_run`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from omegaconf import DictConfig, OmegaConf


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
