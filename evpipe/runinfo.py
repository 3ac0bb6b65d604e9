"""What a run records about itself: experiment, seed, full config, overrides, version, commit."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from evpipe import __version__


def git_commit() -> str | None:
    """The checkout's commit (with `+dirty` when it has local changes), or None outside git."""
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}+dirty" if dirty else sha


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
