"""The composed-config cache behind `load_config`: a hit is the composition Hydra would make,
every input of a composition is in the key, and a bad entry or EVPIPE_CONFIG_CACHE=0 falls back
to composing."""

from __future__ import annotations

import os
import pickle
import shutil

import pytest
from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError

from evpipe import _config_cache, config
from evpipe.config import load_config

OVERRIDES = ["+experiment=paper_default", "seed=3"]


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    """An empty cache folder of the test's own; the cache on."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("EVPIPE_CONFIG_CACHE", raising=False)
    return tmp_path / "xdg" / "evpipe" / "config"


def entries(cache) -> list:
    return sorted(cache.glob("*" + _config_cache.SUFFIX)) if cache.exists() else []


def no_compose(monkeypatch) -> None:
    """Make composing fail: what `load_config` returns then came from the cache."""
    def fail(*_):
        raise AssertionError("composed instead of read from the cache")
    monkeypatch.setattr(config, "_compose", fail)


def conf_copy(tmp_path, monkeypatch):
    """A copy of the packaged config tree that `load_config` composes from."""
    conf = tmp_path / "conf"
    shutil.copytree(config.CONF_DIR, conf)
    monkeypatch.setattr(config, "CONF_DIR", conf)
    return conf


def test_a_cached_load_is_the_fresh_composition(cache, monkeypatch):
    first = load_config(OVERRIDES)
    assert len(entries(cache)) == 1
    monkeypatch.setenv("EVPIPE_CONFIG_CACHE", "0")
    fresh = load_config(OVERRIDES)
    monkeypatch.delenv("EVPIPE_CONFIG_CACHE")
    no_compose(monkeypatch)
    cached = load_config(OVERRIDES)
    want = OmegaConf.to_container(fresh, resolve=False)
    for cfg in (first, cached):
        assert OmegaConf.to_container(cfg, resolve=False) == want
        assert OmegaConf.is_struct(cfg) == OmegaConf.is_struct(fresh) is True
        assert OmegaConf.is_readonly(cfg) == OmegaConf.is_readonly(fresh)
        assert cfg.optimizer._get_node("seed")._value() == "${seed}"  # left unresolved
        assert cfg.optimizer.seed == 3
        with pytest.raises(ConfigAttributeError):
            cfg.no_such_key = 1  # struct: as Hydra returns it


def test_each_load_is_its_own_copy(monkeypatch):
    miss = load_config(OVERRIDES)
    miss.seed = 11
    no_compose(monkeypatch)
    hit = load_config(OVERRIDES)
    assert hit.seed == 3
    hit.optimizer.pop_size = 1
    assert load_config(OVERRIDES).optimizer.pop_size != 1


def test_an_edited_config_file_is_composed_again(cache, tmp_path, monkeypatch):
    conf = conf_copy(tmp_path, monkeypatch)
    assert load_config().seed == 0
    root = conf / "config.yaml"
    root.write_text(root.read_text().replace("\nseed: 0\n", "\nseed: 5\n"))
    assert load_config().seed == 5
    nsga2 = conf / "optimizer" / "nsga2.yaml"
    nsga2.write_text(nsga2.read_text() + "\nextra_s: 2.5\n")  # a file the root only names
    assert load_config().optimizer.extra_s == 2.5
    assert len(entries(cache)) == 3


def test_different_overrides_are_different_entries(cache, monkeypatch):
    assert load_config(["seed=1"]).seed == 1
    assert load_config(["seed=2"]).seed == 2
    assert load_config(["seed=1", "seed=2"]).seed == 2
    assert load_config(["seed=2", "seed=1"]).seed == 1  # order matters: the last one wins
    assert len(entries(cache)) == 4
    no_compose(monkeypatch)
    assert [load_config([f"seed={s}"]).seed for s in (1, 2)] == [1, 2]


def test_a_corrupt_entry_is_composed_again_and_replaced(cache, monkeypatch):
    load_config(OVERRIDES)
    (entry,) = entries(cache)
    for junk in (b"", b"not a pickle", pickle.dumps({"seed": 3})):
        entry.write_bytes(junk)
        assert load_config(OVERRIDES).seed == 3
    no_compose(monkeypatch)
    assert load_config(OVERRIDES).seed == 3  # the entry was written again


def test_the_cache_is_read_and_the_variable_bypasses_it(cache, monkeypatch):
    load_config(OVERRIDES)
    (entry,) = entries(cache)
    planted = OmegaConf.create({"seed": 42})
    entry.write_bytes(pickle.dumps(planted))
    assert load_config(OVERRIDES).seed == 42
    monkeypatch.setenv("EVPIPE_CONFIG_CACHE", "0")
    assert load_config(OVERRIDES).seed == 3
    shutil.rmtree(cache)
    load_config(["seed=4"])
    assert not entries(cache)


def test_an_extra_search_path_is_not_cached(cache, tmp_path):
    extra = tmp_path / "extra" / "optimizer"
    extra.mkdir(parents=True)
    (extra / "mine.yaml").write_text("kind: nsga2\npop_size: 7\n")
    cfg = load_config([f"hydra.searchpath=[file://{extra.parent}]", "optimizer=mine"])
    assert cfg.optimizer.pop_size == 7
    assert not entries(cache)


def test_the_cache_keeps_the_newest_entries_and_no_stale_partial_write(cache, monkeypatch):
    monkeypatch.setattr(_config_cache, "KEEP", 2)
    cache.mkdir(parents=True)
    stale, fresh = cache / "killed.tmp", cache / "writing.tmp"
    stale.write_bytes(b"partial")
    fresh.write_bytes(b"partial")
    os.utime(stale, (1e9, 1e9))
    for seed in (1, 2, 3):
        load_config([f"seed={seed}"])
    assert len(entries(cache)) == 2
    assert fresh.exists() and not stale.exists()
    no_compose(monkeypatch)
    assert load_config(["seed=3"]).seed == 3
