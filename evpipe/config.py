"""The packaged config tree and `load_config`: the composed config without any path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

#: The Hydra config tree ships inside the package, so a checkout and a wheel find it alike.
CONF_DIR = Path(__file__).resolve().parent / "conf"


def load_config(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """The root config composed with command-line style overrides, as `evpipe ...` would.

    `load_config(["+experiment=nedc_pareto", "optimizer.pop_size=40"])`. Works inside a running
    Hydra app too: Hydra's global state is put back as it was.
    """
    from hydra import compose, initialize_config_dir  # here: `import evpipe` needs no Hydra
    from hydra.core.global_hydra import GlobalHydra

    saved = GlobalHydra.instance().hydra
    GlobalHydra.instance().clear()  # compose needs a fresh Hydra; the caller's comes back below
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), job_name="evpipe",
                                   version_base="1.3"):
            return compose(config_name=config_name, overrides=list(overrides))
    finally:
        GlobalHydra.instance().hydra = saved
