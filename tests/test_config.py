"""Every config option composes and validates; bad values fail with one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

import evpipe
from evpipe.components.base import ConfigError
from tests.conftest import CONF, ROOT, compose_cfg

MULTI = {"scenario", "performance", "decision"}
SKIP_GROUPS = {"experiment"}


def _options():
    """Every option of every group; an imported car's motor, battery and transmission within
    that car (an imported drive without a torque limit needs the car's grip limit)."""
    for group in sorted(p for p in CONF.iterdir() if p.is_dir() and p.name not in SKIP_GROUPS):
        for option in sorted(group.glob("*.yaml")):
            value = f"[{option.stem}]" if group.name in MULTI else option.stem
            imported = "Imported from FASTSim" in option.read_text() and group.name != "vehicle"
            yield f"{group.name}={value}" + (f" vehicle={option.stem}" if imported else "")


@pytest.mark.parametrize("override", list(_options()))
def test_every_group_option_composes_and_validates(override, tmp_path):
    override, *extra = override.split()
    if override == "scenario=[csv]":
        trace = tmp_path / "trace.csv"
        trace.write_text("time_s,speed_kmh\n0,0\n10,36\n20,0\n")
        extra.append(f"scenario.csv.path={trace}")
    cfg = compose_cfg(override, *extra)
    model, scenarios = evpipe.validate(cfg)
    assert scenarios and model.parts["battery"].n_series >= 1


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (CONF / "experiment").glob("*.yaml")))
def test_every_experiment_composes(experiment):
    cfg = compose_cfg(f"+experiment={experiment}")
    evpipe.validate(cfg)
    assert cfg.name == experiment


@pytest.mark.parametrize(
    "override, message",
    [
        ("battery.n_series=0", "battery.n_series=0: must be an integer in [1, 100]"),
        ("battery.n_parallel=2.5", "battery.n_parallel=2.5: must be an integer in [1, 10]"),
        ("vehicle.mass_kg=-1", "vehicle.mass_kg=-1: must be a number in [100, 40000] kg"),
        ("inverter.efficiency=1.2", "inverter.efficiency=1.2: must be a number in [0.5, 1]"),
        ("motor.kind=dc", "motor.kind='dc': unknown motor; allowed: pmsm_foc, pmsm_phasor"),
        ("sim.dt_s=0", "sim.dt_s=0: must be a number in [0.0001, 1] s"),
        ("scenario.nedc.cycle=artemis", "scenario nedc.cycle='artemis': unknown cycle; allowed"),
        ("performance.max_speed.speed_kmh=0", "scenario max_speed.speed_kmh=0: must be a number"),
    ],
)
def test_bad_values_give_one_line_errors(override, message):
    cfg = compose_cfg(override)
    with pytest.raises(ConfigError) as err:
        evpipe.validate(cfg)
    text = str(err.value)
    assert text.startswith(message) and "\n" not in text


def test_bad_design_point_names_the_row():
    import pandas as pd

    cfg = compose_cfg()
    with pytest.raises(ConfigError, match=r"design\[1\]\.ns=101: must be an integer in \[1, 100\]"):
        evpipe.simulate(cfg, pd.DataFrame({"ns": [80, 101], "np": [5, 5]}))
    with pytest.raises(ConfigError, match="design variable 'colour': unknown"):
        evpipe.simulate(cfg, pd.DataFrame({"colour": [1]}))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "evpipe", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.slow
def test_cli_bad_value_is_one_line_and_exit_2():
    proc = _cli("+experiment=paper_default", "battery.n_series=0")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert lines == ["evpipe: error: battery.n_series=0: must be an integer in [1, 100]"]


@pytest.mark.slow
def test_cli_unknown_option_lists_the_options():
    proc = _cli("motor=dc_brushed")
    assert proc.returncode != 0
    assert "Available options in 'motor'" in proc.stderr and "pmsm_foc" in proc.stderr
