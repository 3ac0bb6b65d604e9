"""The Python API: a config without paths, results keyed by design label, the wide table."""

from __future__ import annotations

import pandas as pd
import pytest
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

import evpipe
from evpipe.components.base import ConfigError
from evpipe.evaluate import wide_metrics

POINTS = [{"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}, {"ns": 80, "np": 4, "emf": 0.251, "rg": 6.1}]


@pytest.fixture(scope="module")
def cfg():
    return evpipe.load_config(["performance=[acceleration]", "scenario=[nedc]"])


def test_load_config_composes_the_packaged_tree_with_overrides():
    cfg = evpipe.load_config(["+experiment=nedc_pareto", "optimizer.pop_size=12"])
    assert cfg.name == "nedc_pareto" and cfg.mode == "optimize"
    assert cfg.optimizer.pop_size == 12
    assert OmegaConf.select(cfg, "motor.kind") is not None
    assert not GlobalHydra.instance().is_initialized()  # nothing left behind


def test_load_config_inside_a_running_hydra_keeps_its_state():
    from hydra import compose, initialize_config_dir

    from evpipe.config import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        outer = GlobalHydra.instance().hydra
        assert evpipe.load_config(["seed=7"]).seed == 7
        assert GlobalHydra.instance().hydra is outer
        assert compose(config_name="config").seed == 0


def test_results_are_keyed_by_label_column(cfg):
    designs = pd.DataFrame(POINTS).assign(label=["default", "optimum"])
    res = evpipe.simulate(cfg, designs)
    assert res.designs["label"].tolist() == ["default", "optimum"]
    assert "label" not in res.designs.columns[1:]  # once, in front
    by_label = res.metrics.set_index(["label", "scenario", "metric"])["value"]
    wide = res.wide()
    assert list(wide.index) == ["default", "optimum"]
    assert wide.loc["optimum", "acceleration.v10_kmh"] == by_label["optimum", "acceleration",
                                                                    "v10_kmh"]
    metric_cols = [c for c in wide.columns if "." in c]
    assert len(metric_cols) == res.metrics.groupby(["scenario", "metric"]).ngroups
    assert metric_cols[0].startswith("nedc.")  # cycles first, in the kernel's order
    assert wide["battery_mass_kg"].tolist() == pytest.approx([198.4, 158.72])


def test_the_metric_table_is_the_long_metrics_pivoted(cfg):
    """`table()` (what the evaluator stores) holds the long metrics' values, a failed design's
    NaN included, in sorted `<scenario>.<metric>` columns, and `wide()` the same values."""
    soc = float(cfg.battery.soc_init)
    failing = {"ns": 20, "np": 1, "emf": 1.0, "rg": 6.0, "battery.soc_init": 0.05}  # depleted
    designs = pd.DataFrame([{**p, "battery.soc_init": soc} for p in POINTS] + [failing])
    res = evpipe.simulate(cfg, designs)
    assert res.designs["status"].tolist() == ["ok", "ok", "failed"]
    table = res.table()
    pd.testing.assert_frame_equal(table, wide_metrics(res.metrics, 3))
    assert list(table.columns) == sorted(table.columns) and table.iloc[2].isna().all()
    wide = res.wide().reset_index(drop=True)
    pd.testing.assert_frame_equal(wide[table.columns], table)
    again = evpipe.Simulation.of(cfg)(designs)  # validated once, the same result
    pd.testing.assert_frame_equal(again.table(), table)
    pd.testing.assert_frame_equal(again.metrics, res.metrics)


def test_labels_argument_default_labels_and_errors(cfg):
    res = evpipe.simulate(cfg, pd.DataFrame(POINTS), labels=["x", "y"], traces=["acceleration"])
    assert set(res.traces["label"]) == {"x", "y"} and set(res.energy["label"]) == {"x", "y"}
    plain = evpipe.simulate(cfg, pd.DataFrame(POINTS))
    assert list(plain.wide().index) == ["design_0", "design_1"]
    pd.testing.assert_frame_equal(res.wide().reset_index(drop=True),
                                  plain.wide().reset_index(drop=True))
    with pytest.raises(ConfigError, match="^design labels must be unique; repeated: a$"):
        evpipe.simulate(cfg, pd.DataFrame(POINTS), labels=["a", "a"])
    with pytest.raises(ConfigError, match="^labels: 1 given for 2 designs$"):
        evpipe.simulate(cfg, pd.DataFrame(POINTS), labels=["a"])
