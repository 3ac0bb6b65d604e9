"""The fast path (sim.path=fast) agrees with the forward simulation and falls back where it must."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import evpipe
from evpipe.components.base import ConfigError
from evpipe.sim import api, fast
from evpipe.sim.kernel import H
from evpipe.sim.layout import ENERGY_TERMS, P
from evpipe.sim.params import param_matrix
from tests.conftest import compose_cfg

# (scenario, metric) -> (absolute tolerance, relative tolerance) of the acceptance box.
TOLERANCE = {
    ("acceleration", "v10_kmh"): (0.2, 0.0),
    ("acceleration", "vmax_kmh"): (0.1, 0.0),
    ("max_speed", "max_speed_kmh"): (0.1, 0.0),
    ("max_speed", "peak_power_kw"): (0.5, 0.0),
    ("max_speed", "soc_end"): (0.001, 0.0),
    ("nedc", "peak_power_kw"): (0.5, 0.0),
    ("nedc", "soc_end"): (0.001, 0.0),
    ("nedc", "energy_wh_per_km"): (0.0, 0.005),
    ("nedc", "wheel_energy_pos_wh_per_km"): (0.0, 0.005),
    ("nedc", "max_speed_error_kmh"): (0.1, 0.0),
    ("nedc", "rms_speed_error_kmh"): (0.1, 0.0),
    ("nedc", "distance_km"): (0.001, 0.0),
}


def _designs(n, seed, ns=(1, 100), np_=(1, 10), emf=(0.1, 2.0), rg=(1.0, 12.0)):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"ns": rng.integers(ns[0], ns[1] + 1, n),
                         "np": rng.integers(np_[0], np_[1] + 1, n),
                         "emf": rng.uniform(*emf, n), "rg": rng.uniform(*rg, n)})


@pytest.fixture(scope="module")
def box():
    """Designs from the whole Table 1 box plus some near the paper's feasible region."""
    return pd.concat([_designs(240, 7), _designs(80, 8, ns=(60, 100), np_=(3, 10),
                                                  emf=(0.1, 1.2), rg=(3.0, 6.0))],
                     ignore_index=True)


@pytest.fixture(scope="module")
def both(box):
    return (evpipe.simulate(compose_cfg("sim.path=forward"), box),
            evpipe.simulate(compose_cfg("sim.path=fast"), box))


def _nedc_codes(designs, with_start=False):
    model, scens = api.validate(compose_cfg())
    nedc = next(s for s in scens if s.name == "nedc")
    soc_pts, ocv_pts = model.ocv_table
    params = param_matrix(model, designs)
    mass = params[0, P.vehicle_mass_kg]
    k_g = params[:, P.transmission_gear_ratio] / params[:, P.transmission_wheel_radius_m]
    m_eff = mass + params[:, P.motor_inertia_kg_m2] * k_g ** 2
    assert np.all(m_eff <= 1.2 * mass)  # one node pair spans every moving mass
    _, codes, start = fast.cycle_batch(params, model.motor_kind, nedc.speed_ref_mps, nedc.dt_s,
                                       0.0, 0.0, soc_pts, ocv_pts, mass, 1.2 * mass, model.tables,
                                       model.tabled)
    return (codes, start) if with_start else codes


def test_fast_agrees_with_forward_over_the_table1_box(both):
    forward, quick = both
    assert (forward.designs.status == quick.designs.status).all()
    joined = forward.metrics.merge(quick.metrics, on=["row", "scenario", "metric"],
                                   suffixes=("_forward", "_fast"))
    for (scenario, metric), (atol, rtol) in TOLERANCE.items():
        sel = joined[(joined.scenario == scenario) & (joined.metric == metric)]
        assert len(sel) > 0
        np.testing.assert_allclose(sel.value_fast, sel.value_forward, atol=atol, rtol=rtol,
                                   err_msg=f"{scenario}.{metric}")
    assert joined.value_forward.isna().equals(joined.value_fast.isna())


def test_the_quasi_static_pass_is_exercised_and_falls_back_where_it_must(box):
    codes = _nedc_codes(box)
    assert (codes == 0).sum() >= 20  # the agreement test covers followable designs
    assert (codes == fast.NEEDS_FORWARD).sum() >= 100  # and designs that cannot follow


def test_designs_that_cannot_follow_are_detected():
    designs = pd.DataFrame([
        {"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0},    # the paper's default: follows NEDC
        {"ns": 80, "np": 5, "emf": 1.0, "rg": 12.0},   # wmax caps it far below 120 km/h
        {"ns": 2, "np": 1, "emf": 1.0, "rg": 6.0},     # a 300 W battery
        {"ns": 80, "np": 5, "emf": 0.1, "rg": 6.0},    # phase-current torque limit of 90 N.m
    ])
    codes, start = _nedc_codes(designs, with_start=True)
    assert codes.tolist() == [0] + [fast.NEEDS_FORWARD] * 3
    # The last two bind in the first seconds: simulated forward from the start. The wmax-capped
    # car follows NEDC until its speed nears the cap, in the second ECE part.
    assert start[2:, H.step].tolist() == [0.0, 0.0]
    assert start[1, H.step] * compose_cfg().sim.dt_s > 200.0
    forward = evpipe.simulate(compose_cfg("sim.path=forward"), designs.iloc[1:])
    quick = evpipe.simulate(compose_cfg("sim.path=fast"), designs.iloc[1:])
    nedc = [m.metrics[(m.metrics.scenario == "nedc")].set_index(["row", "metric"]).value
            for m in (forward, quick)]
    np.testing.assert_allclose(nedc[1].loc[[1, 2]], nedc[0].loc[[1, 2]], rtol=1e-12)
    np.testing.assert_allclose(nedc[1].loc[0], nedc[0].loc[0], rtol=1e-4)  # handed over


def test_a_design_that_binds_late_is_handed_over_there():
    """A car a little short of 120 km/h follows NEDC up to the EUDC's last acceleration: the
    pass hands it to the forward kernel shortly before, in the state the forward simulation has
    there, and the result agrees with the forward one and balances its energy."""
    design = pd.DataFrame([{"ns": 67, "np": 3, "emf": 0.817, "rg": 5.924}])
    codes, start = _nedc_codes(design, with_start=True)
    dt = compose_cfg().sim.dt_s
    step = int(start[0, H.step])
    assert codes[0] == fast.NEEDS_FORWARD and 1000.0 < step * dt < 1110.0
    forward = evpipe.simulate(compose_cfg("sim.path=forward", "sim.trace_dt_s=0.1"), design,
                              traces=["nedc"])
    trace = forward.traces.set_index("time_s")
    at = trace.index.get_indexer([step * dt], method="nearest")[0]
    assert start[0, H.v] == pytest.approx(trace.speed_kmh.iloc[at] / 3.6, abs=1e-6)
    # a trace row has the speed at its step's start and the SoC at its end
    assert start[0, H.soc] == pytest.approx(trace.soc.iloc[at - 1], abs=2e-5)  # the pass's blocks
    quick = evpipe.simulate(compose_cfg("sim.path=fast"), design)
    joined = forward.metrics.merge(quick.metrics, on=["row", "scenario", "metric"])
    for (scenario, metric), (atol, rtol) in TOLERANCE.items():
        row = joined[(joined.scenario == scenario) & (joined.metric == metric)]
        np.testing.assert_allclose(row.value_y, row.value_x, atol=atol, rtol=rtol,
                                   err_msg=f"{scenario}.{metric}")
    e = quick.energy[quick.energy.scenario == "nedc"]
    booked = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    np.testing.assert_allclose(booked, e.e_chemical_j, rtol=1e-9)


def test_fast_batch_equals_single():
    batch = _designs(16, 9, ns=(60, 100), np_=(3, 10), emf=(0.2, 1.2), rg=(3.0, 6.5))
    cfg = compose_cfg("sim.path=fast")
    many, one = evpipe.simulate(cfg, batch), evpipe.simulate(cfg, batch.iloc[[5]])
    assert np.array_equal(many.metrics[many.metrics.row == 5].value.to_numpy(),
                          one.metrics.value.to_numpy(), equal_nan=True)


def test_traces_come_from_the_forward_simulation():
    design = pd.DataFrame([{"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}])
    quick = evpipe.simulate(compose_cfg("sim.path=fast"), design, traces=["nedc"])
    forward = evpipe.simulate(compose_cfg("sim.path=forward"), design, traces=["nedc"])
    pd.testing.assert_frame_equal(quick.traces, forward.traces)


def test_unknown_path_is_a_one_line_error():
    with pytest.raises(ConfigError, match=r"^sim.path='rk4': must be one of fast, forward$"):
        evpipe.validate(compose_cfg("sim.path=rk4"))
