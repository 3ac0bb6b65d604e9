"""The packaged config tree and `load_config`: the composed config without any path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, open_dict

from evpipe import _config_cache

#: The Hydra config tree ships inside the package, so a checkout and a wheel find it alike.
CONF_DIR = Path(__file__).resolve().parent / "conf"


def load_config(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """The root config composed with command-line style overrides, as `evpipe ...` would.

    `load_config(["+experiment=nedc_pareto", "optimizer.pop_size=40"])`. Works inside a running
    Hydra app too: Hydra's global state is put back as it was. A composition is cached on disk
    (`evpipe._config_cache`; EVPIPE_CONFIG_CACHE=0 bypasses it); each call returns its own copy.
    """
    overrides = list(overrides)
    if not _config_cache.usable(overrides):
        return _compose(CONF_DIR, config_name, overrides)[0]
    name = _config_cache.key(CONF_DIR, config_name, overrides)
    cfg = _config_cache.read(name)
    if cfg is None:
        cfg, sources = _compose(CONF_DIR, config_name, overrides)
        if _config_cache.only_known_sources(sources, CONF_DIR):
            _config_cache.write(name, cfg)
    return cfg


def _compose(conf_dir: Path, config_name: str,
             overrides: list[str]) -> tuple[DictConfig, list[tuple[str, str]]]:
    """Hydra's composition without its `hydra` node (as Hydra's `compose` returns it), and the
    config sources it read (scheme, path)."""
    from hydra import compose, initialize_config_dir  # here: `import evpipe` needs no Hydra
    from hydra.core.global_hydra import GlobalHydra

    saved = GlobalHydra.instance().hydra
    GlobalHydra.instance().clear()  # compose needs a fresh Hydra; the caller's comes back below
    try:
        with initialize_config_dir(config_dir=str(conf_dir), job_name="evpipe",
                                   version_base="1.3"):
            cfg = compose(config_name=config_name, overrides=overrides,
                          return_hydra_config=True)
    finally:
        GlobalHydra.instance().hydra = saved
    sources = [(s.schema, s.path) for s in cfg.hydra.runtime.config_sources]
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg, sources
