"""`motor=pmsm_abc` (the paper's three-phase equations in the time domain) against pmsm_phasor."""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd
import pytest

import evpipe
from evpipe.components.base import ConfigError
from evpipe.scenarios import cycles
from evpipe.sim import abc
from evpipe.sim.layout import ENERGY_TERMS, OUTPUTS, PARAMS, P
from tests.conftest import compose_cfg

DEFAULT = {"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}
OPTIMUM = {"ns": 80, "np": 4, "emf": 0.251, "rg": 6.1}
ECE15_S = 195


@pytest.fixture(scope="module")
def ece15_csv(tmp_path_factory):
    """The first ECE-15 of NEDC (0-195 s) as a user trace."""
    nedc = cycles.nedc()
    path = tmp_path_factory.mktemp("ece") / "ece15.csv"
    keep = nedc.time_s <= ECE15_S
    pd.DataFrame({"time_s": nedc.time_s[keep], "speed_mps": nedc.speed_mps[keep]}).to_csv(
        path, index=False)
    return path


def _simulate(motor, path, designs=(DEFAULT, OPTIMUM), traces=False):
    cfg = compose_cfg(f"motor={motor}", "scenario=csv", f"scenario.csv.path={path}",
                      "performance=[acceleration]")
    return evpipe.simulate(cfg, pd.DataFrame(list(designs)), traces=traces)


def _value(res, scenario, metric, row):
    m = res.metrics
    return float(m[(m.row == row) & (m.scenario == scenario) & (m.metric == metric)].value.iloc[0])


def _energy(res, scenario, column, row):
    e = res.energy
    return float(e[(e.row == row) & (e.scenario == scenario)][column].iloc[0])


@pytest.fixture(scope="module")
def both(ece15_csv):
    return {m: _simulate(m, ece15_csv, traces=True) for m in ("pmsm_phasor", "pmsm_abc")}


@pytest.mark.parametrize("row", [0, 1])
def test_acceleration_agrees_within_one_percent(both, row):
    phasor, abc_ = both["pmsm_phasor"], both["pmsm_abc"]
    assert _value(abc_, "acceleration", "v10_kmh", row) == pytest.approx(
        _value(phasor, "acceleration", "v10_kmh", row), rel=0.01)
    for column in ("p_terminal_peak_w", "e_terminal_j"):
        assert _energy(abc_, "acceleration", column, row) == pytest.approx(
            _energy(phasor, "acceleration", column, row), rel=0.01)


@pytest.mark.parametrize("row", [0, 1])
def test_ece15_tracking_and_peak_power_agree(both, row):
    phasor, abc_ = both["pmsm_phasor"], both["pmsm_abc"]
    for metric in ("peak_power_kw", "wheel_energy_pos_wh_per_km", "distance_km"):
        assert _value(abc_, "csv", metric, row) == pytest.approx(
            _value(phasor, "csv", metric, row), rel=0.01)


@pytest.mark.parametrize("row", [0, 1])
def test_ece15_energy_and_braking_agree(both, row):
    """Energy, and with it regeneration: with Emf 0.251 (row 1) the deepest regeneration the
    equations allow (V = E / 2) binds in ECE-15 braking, in both readings alike."""
    phasor, abc_ = both["pmsm_phasor"], both["pmsm_abc"]
    assert _value(abc_, "csv", "energy_wh_per_km", row) == pytest.approx(
        _value(phasor, "csv", "energy_wh_per_km", row), rel=0.01)
    brake_abc = _energy(abc_, "csv", "e_friction_brake_j", row)
    brake_phasor = _energy(phasor, "csv", "e_friction_brake_j", row)
    assert abs(brake_abc - brake_phasor) < 0.01 * _energy(phasor, "csv", "e_terminal_j", row)


def test_energy_balance_holds(both):
    e = both["pmsm_abc"].energy
    booked = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    assert np.allclose(booked, e.e_chemical_j, rtol=1e-6)


def test_outputs_and_traces_match_the_forward_kernel(both):
    e = both["pmsm_abc"].energy
    assert e[[c for c in OUTPUTS if c not in ("v10_mps", "t_100kmh_s")]].notna().all().all()
    tr = both["pmsm_abc"].traces
    ece = tr[(tr.scenario == "csv") & (tr.row == 0)]
    assert len(ece) == ECE15_S and ece[["current_a", "power_kw", "torque_nm"]].notna().all().all()
    assert ece.power_kw.max() > 5.0 and ece.power_kw.min() < -1.0  # drives and regenerates


def test_substep_halving_changes_little(ece15_csv, monkeypatch):
    base = _simulate("pmsm_abc", ece15_csv, designs=[DEFAULT])
    fine = functools.partial(abc.simulate_batch, per_period=4 * abc.SUBSTEPS_PER_PERIOD,
                             per_tau=4 * abc.SUBSTEPS_PER_TAU)
    monkeypatch.setattr(abc, "simulate_batch", fine)
    refined = _simulate("pmsm_abc", ece15_csv, designs=[DEFAULT])
    assert _value(refined, "acceleration", "v10_kmh", 0) == pytest.approx(
        _value(base, "acceleration", "v10_kmh", 0), abs=0.02)
    assert _value(refined, "csv", "energy_wh_per_km", 0) == pytest.approx(
        _value(base, "csv", "energy_wh_per_km", 0), rel=1e-3)


def test_batch_equals_single(ece15_csv, both):
    single = _simulate("pmsm_abc", ece15_csv, designs=[OPTIMUM])
    batch = both["pmsm_abc"].metrics
    one = single.metrics.set_index(["scenario", "metric"]).value
    two = batch[batch.row == 1].set_index(["scenario", "metric"]).value
    assert one.equals(two)


@pytest.mark.parametrize("torque_nm, wm", [(132.0, 50.0), (60.0, 600.0), (-30.0, 400.0)])
def test_phase_amplitude_inverts_the_phasor_power(torque_nm, wm):
    emf, r, x = 0.3, 0.1, 4 * wm * 3e-5
    z2 = r * r + x * x
    v = abc.phase_amplitude_v(torque_nm, wm, emf, r, z2, 1e9)
    assert 1.5 * v * (v - emf * wm) * r / z2 == pytest.approx(torque_nm * wm, rel=1e-9)


def test_substeps_follow_period_and_time_constant():
    p = np.zeros((1, len(PARAMS)))
    p[0, [P.motor_pole_pairs, P.motor_speed_max_rad_s, P.motor_resistance_ohm, P.motor_inductance_h,
          P.motor_mutual_inductance_h]] = 4, 726.0, 0.1, 4e-5, 1e-5
    period_s = 2 * np.pi / (4 * 726.0)
    h = 0.1 / abc.substeps(p, 0.1)[0]
    assert h <= period_s / abc.SUBSTEPS_PER_PERIOD and h <= 3e-4 / abc.SUBSTEPS_PER_TAU
    p[0, P.motor_resistance_ohm] = 10.0  # tau = 3 us now sets the step
    assert 0.1 / abc.substeps(p, 0.1)[0] <= 3e-6 / abc.SUBSTEPS_PER_TAU


def test_zero_effective_inductance_is_a_one_line_error(ece15_csv):
    cfg = compose_cfg("motor=pmsm_abc", "motor.mutual_inductance_h=0.00004",
                      "scenario=csv", f"scenario.csv.path={ece15_csv}")
    with pytest.raises(ConfigError, match=r"^motor.mutual_inductance_h=4e-05: pmsm_abc needs"):
        evpipe.simulate(cfg, pd.DataFrame([DEFAULT]))
