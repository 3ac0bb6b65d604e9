"""Physics and numerics of the forward simulation (the paper's default and optimum designs)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import evpipe
from evpipe.components.battery import ocv_slopes
from evpipe.scenarios import cycles
from evpipe.sim import kernel as K
from evpipe.sim import step
from evpipe.sim.layout import ENERGY_TERMS, OUTPUTS, PARAMS, TRACES, O, P
from evpipe.sim.params import param_matrix
from tests.conftest import compose_cfg

DEFAULT = {"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}
OPTIMUM = {"ns": 80, "np": 4, "emf": 0.251, "rg": 6.1}


def _run(designs, *overrides, traces=False):
    return evpipe.simulate(compose_cfg(*overrides), pd.DataFrame(designs), traces=traces)


def _metric(res, scenario, metric, row=0):
    m = res.metrics
    sel = m[(m.row == row) & (m.scenario == scenario) & (m.metric == metric)]
    return float(sel.value.iloc[0])


@pytest.fixture(scope="module")
def paper():
    return _run([DEFAULT, OPTIMUM], traces=["nedc"])


def test_battery_mass_is_exact(paper):
    assert paper.designs.battery_mass_kg.tolist() == pytest.approx([198.4, 158.72], abs=1e-9)


def test_default_tracks_nedc_within_paper_error(paper):
    assert _metric(paper, "nedc", "max_speed_error_kmh") <= 2.4
    assert _metric(paper, "nedc", "distance_km") == pytest.approx(11.013, abs=0.05)
    assert 0.035 <= _metric(paper, "nedc", "soc_drop") <= 0.070


def test_energy_balance_over_nedc(paper):
    e = paper.energy[paper.energy.scenario == "nedc"]
    losses = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    assert np.allclose(losses, e.e_chemical_j, rtol=0.005)
    # Every loss is there and positive (an account left out would show as a missing term).
    accounts = ["e_inverter_j", "e_copper_j", "e_viscous_j", "e_rolling_j", "e_aero_j"]
    assert (e[accounts].to_numpy() > 0).all()


def test_wheel_energy_matches_the_trace(paper):
    """The traction energy the motor delivers matches the road load the trace requires."""
    cyc = cycles.nedc()
    v = cyc.speed_mps
    a = np.gradient(v, cyc.time_s)
    cfg = compose_cfg()
    m_eff = cfg.vehicle.mass_kg + cfg.motor.inertia_kg_m2 * (DEFAULT["rg"] / 0.28) ** 2
    force = (m_eff * a + cfg.vehicle.mass_kg * 9.81 * cfg.vehicle.rolling_coefficient
             + 0.5 * 1.2 * 1.8 * cfg.vehicle.drag_coefficient * v**2)
    pos_wh_per_km = np.sum(np.maximum(force * v, 0.0)) / 3600 / (cyc.distance_m / 1000)
    assert _metric(paper, "nedc", "wheel_energy_pos_wh_per_km") == pytest.approx(pos_wh_per_km,
                                                                                rel=0.05)


def test_paper_optimum_is_limited_where_the_paper_says(paper):
    # Vmax set by the motor speed limit: wmax * rw / Rg.
    v_wmax_kmh = 726.0 * 0.28 / OPTIMUM["rg"] * 3.6
    assert _metric(paper, "acceleration", "vmax_kmh", 1) == pytest.approx(v_wmax_kmh, rel=0.01)
    # Peak battery power in the 250 s test set by the per-cell current limit: Ns Np Imax OCV.
    assert _metric(paper, "max_speed", "peak_power_kw", 1) == pytest.approx(
        80 * 4 * 47 * 3.33 / 1000, rel=0.03)
    assert 55 <= _metric(paper, "acceleration", "v10_kmh", 1) <= 65


def _table1_box(n, seed):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"ns": rng.integers(1, 101, n), "np": rng.integers(1, 11, n),
                         "emf": rng.uniform(0.1, 2, n), "rg": rng.uniform(1, 12, n)})


@pytest.mark.parametrize("path", ["forward", "fast"])
def test_batch_equals_single(path):
    """Designs share SIMD groups (kernel.W lanes) but never influence each other's numbers."""
    batch = _table1_box(40, 3)
    many = _run(batch, f"sim.path={path}")
    for row in (7, 37):  # in the first and in the last, partly filled group
        one = _run(batch.iloc[[row]], f"sim.path={path}")
        a = many.metrics[many.metrics.row == row].value.to_numpy()
        assert np.array_equal(a, one.metrics.value.to_numpy(), equal_nan=True)


def test_standstill_skip_is_exact():
    """Jumping over steps at standstill (no traces) gives the numbers of stepping through them.

    Recording traces steps through every standstill; the results must be identical, bit for bit,
    for designs that follow NEDC and for ones that lag behind it into the stops.
    """
    designs = pd.concat([pd.DataFrame([DEFAULT, OPTIMUM]), _table1_box(30, 5)],
                        ignore_index=True)
    skipped = _run(designs, "sim.path=forward")
    stepped = _run(designs, "sim.path=forward", traces=True)
    pd.testing.assert_frame_equal(skipped.energy, stepped.energy)


def test_a_finished_design_stays_out_of_the_closed_form_pass():
    """A design past the end of the trace is inert, neither deferred nor off its OCV segment.

    Otherwise a group holding one design finished in closed form while another still steps
    would go through the scalar pass at every remaining step (results unchanged, 25 % slower).
    """
    model, _ = evpipe.validate(compose_cfg())
    soc_pts, ocv_pts = model.ocv_table
    params = param_matrix(model, pd.DataFrame([DEFAULT]))
    ocv_k = ocv_slopes(soc_pts, ocv_pts)
    S = np.zeros(len(K.LANE_VARS) * K.W)
    K._load(S, 0, params[0], model.motor_kind, 0.0, 0.0, 0.1, soc_pts, ocv_pts, ocv_k)
    S[K.L.calm] = 10 * K.STEADY_STEPS  # settled at standstill on a zero tail...
    for live, expected in ((1.0, (1, 0, 1)), (0.0, (0, 1, 0))):  # ... deferred while live
        S[K.L.live] = live
        counts = K._advance_lanes(S, 1, model.motor_kind, False, 5, 0.0, 0.0, 0.0, 0.1, 10.0, 0,
                                  10, model.tables, False)
        assert counts == expected  # (live, inert, off)


# Cars short of 120 km/h in the max_speed test, held at their drive envelope: a small pack
# whose speed peaks as its OCV falls, a voltage-limited one (a steep envelope), a slow one
# (a low gear ratio: still 0.05 m/s^2 short of its top speed after 250 s) and one that sits at
# its voltage limit's fall in a cycle of three steps (never settled).
CREEPERS = [{"ns": 18, "np": 1, "emf": 0.430, "rg": 8.455},
            {"ns": 80, "np": 10, "emf": 1.924, "rg": 4.390},
            {"ns": 93, "np": 8, "emf": 0.177, "rg": 1.066},
            {"ns": 79, "np": 10, "emf": 1.812, "rg": 5.697}]


def test_the_closed_form_of_the_creep_agrees_with_stepping():
    """The fast path's max_speed test advances a creeping car in closed form (`kernel._creep`):
    its results agree with stepping through every step (as with traces) far inside the
    accuracy tolerances, they differ (the closed form ran), and the energy balances."""
    model, scens = evpipe.validate(compose_cfg())
    ms = next(s for s in scens if s.name == "max_speed")
    soc_pts, ocv_pts = model.ocv_table
    args = (param_matrix(model, pd.DataFrame(CREEPERS)), model.motor_kind, ms.speed_ref_mps,
            ms.dt_s, ms.grade_rad, ms.speed_init_mps, ms.full_demand, soc_pts, ocv_pts, 0, 1,
            model.tables, model.tabled)
    stepped, codes, _ = K.simulate_batch(*args)
    closed, codes_closed, _ = K.simulate_batch(*args, steady_from=0)
    assert codes.tolist() == codes_closed.tolist() == [0] * len(CREEPERS)
    assert (stepped[:, O.v_max_reached_mps] * 3.6 < 119.0).all()
    for column, tol in ((O.v_max_reached_mps, 0.002 / 3.6), (O.p_terminal_peak_w, 10.0),
                        (O.soc_end, 1e-4)):
        np.testing.assert_allclose(closed[:, column], stepped[:, column], rtol=0, atol=tol)
    # (the peak power comes in the acceleration before the creep, the same on both)
    for column in (O.v_max_reached_mps, O.soc_end):
        assert (closed[:, column] != stepped[:, column]).any()
    np.testing.assert_allclose(closed[:, O.e_chemical_j], stepped[:, O.e_chemical_j], rtol=2e-3)
    terms = [OUTPUTS.index(name) for name in ENERGY_TERMS]
    booked = closed[:, terms].sum(axis=1) + closed[:, O.ke_end_j] - closed[:, O.ke_start_j]
    np.testing.assert_allclose(booked, closed[:, O.e_chemical_j], rtol=1e-9)


# Tiny packs (Table 1's box) whose power limit fades as the SoC falls: settled on the tail of
# max_speed or acceleration, they are advanced in chunks of many steps.
FADING = [{"ns": 1, "np": 8, "emf": 0.391278, "rg": 7.419299},
          {"ns": 1, "np": 8, "emf": 0.47432, "rg": 8.392104},
          {"ns": 1, "np": 8, "emf": 1.039439, "rg": 2.138432},
          {"ns": 1, "np": 1, "emf": 1.018986, "rg": 4.739516},
          {"ns": 4, "np": 2, "emf": 1.650411, "rg": 5.429854},
          {"ns": 4, "np": 1, "emf": 1.916759, "rg": 6.52809}]


def test_settled_chunks_book_their_own_kinetic_energy():
    """A settled car whose power limit fades advances in chunks that carry the fade on: its
    accounts balance as a stepped car's do, and its results agree with stepping through every
    step (as with traces) far inside the accuracy tolerances."""
    res = _run(FADING)
    e = res.energy[res.energy.scenario.isin(["max_speed", "acceleration"])]
    booked = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    np.testing.assert_allclose(booked, e.e_chemical_j, rtol=1e-9)
    chunked, stepped = res.wide(), _run(FADING, traces=True).wide()
    for column, tol in (("max_speed.soc_end", 1e-4), ("max_speed.max_speed_kmh", 0.01),
                        ("acceleration.v10_kmh", 0.01), ("acceleration.vmax_kmh", 0.01)):
        np.testing.assert_allclose(chunked[column], stepped[column], rtol=0, atol=tol)


@pytest.mark.parametrize("path", ["forward", "fast"])
def test_v10_and_t100_are_recorded_under_full_demand_only(path):
    """The kernel's V10 and 0-100 km/h records exist for the acceleration test, NaN elsewhere."""
    energy = _run([DEFAULT], f"sim.path={path}").energy.set_index("scenario")
    assert 55.0 < energy.loc["acceleration", "v10_mps"] * 3.6 < 65.0
    assert 5.0 < energy.loc["acceleration", "t_100kmh_s"] < 30.0
    for scenario in ("nedc", "max_speed"):
        assert np.isnan(energy.loc[scenario, ["v10_mps", "t_100kmh_s"]].astype(float)).all()


@pytest.mark.parametrize("kp, ki, kd, h", [(3.0, 2.0, 0.0, 0.1), (3.0, 2.0, 0.0, 0.1 / 16),
                                          (100.0, 100.0, 10.0, 0.1), (3.0, 0.0, 0.0, 0.1),
                                          (0.0, 0.0, 0.0, 0.1), (0.1, 100.0, 0.0, 1.0)])
def test_the_pid_step_is_the_exponential_of_its_loop(kp, ki, kd, h):
    """`tracking_consts` against scipy's matrix exponential of (1 + kd) e' = -kp e - ki I + u,
    I' = e, u held (stiff, undamped, pure P, no gains)."""
    from scipy.linalg import expm

    from evpipe.components.controller import tracking_consts

    g = 1.0 / (1.0 + kd)
    x = expm(np.array([[-kp * g, -ki * g, g], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]) * h)
    got = tracking_consts(kp, ki, kd, h)
    assert np.allclose(got, [x[0, 0], x[0, 1], x[0, 2], x[1, 0], x[1, 1], x[1, 2]],
                       rtol=1e-12, atol=1e-13)


def test_a_car_that_follows_its_demand_drives_the_same_speed_at_any_step():
    """The PID integrated exactly over each step: the default car, which follows NEDC without
    meeting an envelope, drives within 0.02 km/h of its speed at dt 0.01 s at the default step
    (measured 0.0025 km/h at dt 0.1 s); a PID sampled at each step's start lagged NEDC's ramps by
    0.085 km/h more at dt 0.1 s."""
    speeds = [_run([DEFAULT], f"sim.dt_s={dt}", "sim.trace_dt_s=1.0", "sim.path=forward",
                   "performance=[]", traces=["nedc"]).traces.speed_kmh.to_numpy()
              for dt in (compose_cfg().sim.dt_s, 0.01)]
    assert len(speeds[0]) == len(speeds[1]) == 1180
    assert np.abs(speeds[0] - speeds[1]).max() < 0.02


def test_a_step_into_the_current_limit_draws_what_the_limit_allows():
    """At the corner from the torque limit into the pack's current limit, which no earlier step's
    secant has seen, a step takes the envelope at its mid speed: a 79s1p car's peak power in the
    250 s test is within 0.1 kW of its dt-0.01 s value at the default step (measured 0.03 kW at
    dt 0.1 s; at the start's full torque the step drew 0.69 kW more than the limit allows)."""
    tiny = {"ns": 79, "np": 1, "emf": 1.208, "rg": 10.63}
    peaks = [_metric(_run([tiny], f"sim.dt_s={dt}", "sim.path=forward",
                          "performance=[max_speed]"), "max_speed", "peak_power_kw")
             for dt in (compose_cfg().sim.dt_s, 0.01)]
    assert abs(peaks[0] - peaks[1]) < 0.1


@pytest.mark.parametrize("design, scenario, metric, tol", [
    # The regen envelope at the braking step's mid speed: at its start speed this small pack
    # regenerated less than the step could, 0.0015 off its end SoC at dt 0.2 s.
    ({"ns": 13, "np": 2, "emf": 0.269, "rg": 8.106}, "udds", "soc_end", 1e-4),
    # A step's peak power at its end speed: the step means of this car following UDDS peaked
    # 0.74 kW below the converged peak at dt 0.2 s.
    ({"ns": 74, "np": 6, "emf": 1.084, "rg": 5.239}, "udds", "peak_power_kw", 0.3),
    # The step into the drive envelope in sub-steps: taken whole, 0.6 kW off at dt 0.2 s.
    ({"ns": 68, "np": 10, "emf": 0.149, "rg": 5.779}, "max_speed", "peak_power_kw", 0.2),
    # A step past the no-load speed in sub-steps even where the secant through the corner into
    # the fall is steep: on that secant this car (no-load speed 3.9 km/h) reached 4.52 km/h.
    ({"ns": 6, "np": 4, "emf": 1.523, "rg": 10.152}, "max_speed", "max_speed_kmh", 0.1),
    # The secant steepened to the speed taper's slope inside the taper: on the secant through
    # the taper's start, this car's NEDC peak (at the taper) was 0.50 kW low at dt 0.2 s.
    ({"ns": 79, "np": 4, "emf": 0.805, "rg": 7.249}, "nedc", "peak_power_kw", 0.2),
])
def test_the_default_step_lands_where_a_fine_step_does(design, scenario, metric, tol):
    """Each of the default step's first-order errors at dt 0.2 s, on a car it showed in
    `benchmarks/accuracy.py`, against the converged forward path (dt 0.01 s)."""
    cycle = f"scenario=[{scenario}]" if scenario in ("udds", "nedc") else "scenario=[nedc]"
    values = [_metric(_run([design], cycle, f"sim.dt_s={dt}", "sim.path=forward"), scenario,
                      metric) for dt in (compose_cfg().sim.dt_s, 0.01)]
    assert abs(values[0] - values[1]) < tol, values


def test_the_default_step_holds_the_accuracy_box_on_a_sample():
    """`benchmarks/accuracy.py` on a smaller sample: 60 designs, half from the Table 1 box and
    half near the feasible region, simulated with the default settings and with the converged
    reference (forward path, dt 0.01 s) over NEDC, WLTC 3b, UDDS and both tests; every status
    the same, every metric within its tolerance (measured: worst 0.50x, the top speed of
    `max_speed`)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "accuracy.py"
    spec = importlib.util.spec_from_file_location("accuracy", path)
    accuracy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(accuracy)
    table = accuracy.sample(60)
    scenarios = f"scenario=[{','.join(accuracy.CYCLES)}]"
    tested = evpipe.simulate(accuracy.config(scenarios), table).wide()
    reference = evpipe.simulate(accuracy.config(scenarios, *accuracy.REFERENCE), table).wide()
    assert accuracy.status_agreement(tested, reference) == 1.0
    worst = max(accuracy.compare(tested, reference), key=lambda row: row["worst_ratio"])
    assert worst["worst_ratio"] <= 1.0, worst


def test_dt_convergence():
    coarse = _run([DEFAULT])
    fine = _run([DEFAULT], "sim.dt_s=0.01")
    assert abs(_metric(fine, "acceleration", "v10_kmh") - _metric(coarse, "acceleration",
                                                                  "v10_kmh")) < 0.2
    for scenario in ("nedc", "max_speed"):
        assert abs(_metric(fine, scenario, "soc_end") - _metric(coarse, scenario, "soc_end")) < 1e-3


# A car whose voltage limit drops the torque from full to zero within about 0.2 km/h, at
# 46.1 km/h (its no-load speed), below every cycle's and test's top speed.
CLIFF = {"ns": 81, "np": 6, "emf": 1.601, "rg": 11.044}


@pytest.fixture(scope="module")
def cliff():
    """The CLIFF car at the default step and at dt 0.01 s, over NEDC and the tests."""
    return {name: _run([CLIFF], f"sim.dt_s={dt}", f"sim.trace_dt_s={dt}", "sim.path=forward",
                       traces=["max_speed"])
            for name, dt in (("coarse", compose_cfg().sim.dt_s), ("fine", 0.01))}


def test_voltage_limit_holds_the_car_on_its_balance_of_forces(cliff):
    """The steep fall of the envelope is not jumped over: at the default step the car settles at
    the same top speed, and draws the same peak power, as at dt 0.01 s."""
    coarse, fine = cliff["coarse"], cliff["fine"]
    for scenario, metric, tol in [("max_speed", "max_speed_kmh", 0.1),
                                  ("max_speed", "peak_power_kw", 0.5),
                                  ("nedc", "peak_power_kw", 0.5),
                                  ("nedc", "max_speed_error_kmh", 0.3),
                                  ("acceleration", "v10_kmh", 0.2)]:
        assert _metric(coarse, scenario, metric) == pytest.approx(
            _metric(fine, scenario, metric), abs=tol), (scenario, metric)
    assert _metric(coarse, "max_speed", "max_speed_kmh") < 46.2
    # Settled: no limit cycle at the fall (it jumped by about 1 km/h from step to step), only
    # the slow drift of the fall itself as the pack's voltage sinks.
    tr = coarse.traces[coarse.traces.time_s > 60.0]
    assert tr.speed_kmh.diff().abs().max() < 0.002
    assert tr.speed_kmh.max() - tr.speed_kmh.min() < 0.05
    assert tr.torque_nm.std() < 0.05 * tr.torque_nm.mean()


def test_sub_steps_at_the_voltage_limit_keep_the_energy_balance(cliff):
    e = cliff["coarse"].energy.set_index("scenario")
    losses = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    assert np.allclose(losses, e.e_chemical_j, rtol=1e-9)


def test_traces_follow_the_reference(paper):
    tr = paper.traces[(paper.traces.row == 0) & (paper.traces.scenario == "nedc")]
    assert tr.time_s.iloc[-1] == pytest.approx(1179.0)
    assert (tr.speed_kmh - tr.speed_ref_kmh).abs().max() < 2.4
    assert tr.soc.is_monotonic_decreasing is False  # regeneration recharges while braking
    assert tr.soc.iloc[0] == pytest.approx(0.8)


def test_literal_table1_cannot_cruise_at_120():
    res = _run([DEFAULT], "vehicle=paper_table1_literal")
    assert _metric(res, "acceleration", "vmax_kmh") < 100


def test_phasor_reading_runs_and_is_lossless_in_the_motor():
    res = _run([OPTIMUM], "motor=pmsm_phasor")
    assert res.designs.status.iloc[0] == "ok"
    assert res.energy.e_copper_j.abs().max() < 1e-6
    assert 50 < _metric(res, "acceleration", "v10_kmh") < 70


def test_depleted_battery_is_a_failed_design_with_reason():
    res = _run([{"ns": 20, "np": 1, "emf": 1.0, "rg": 6.0}], "battery.soc_init=0.05",
               "scenario=wltc3b")
    row = res.designs.iloc[0]
    assert row.status == "failed" and "battery depleted" in row.failure_reason
    assert res.metrics.value.isna().all()


def test_layout_names_are_unique_and_every_flow_is_an_output():
    for names in (PARAMS, OUTPUTS, TRACES, K.LANE_VARS, step.FLOWS):
        assert len(set(names)) == len(names)
    assert [P[name.replace(".", "_")] for name in PARAMS] == list(range(len(PARAMS)))
    assert set(ENERGY_TERMS) < set(step.FLOWS) <= set(OUTPUTS)


def test_every_step_flow_is_booked_into_its_own_output():
    """`add_flows` (written out flow by flow) and `flows_to_outputs` agree with FLOWS."""
    n = len(step.FLOWS)
    flows = tuple(float(i + 1) for i in range(n))
    assert len(step.step_flows_w(*[1.0] * 16)) == n
    acc = np.zeros(3 * n + 1)
    step.add_flows(acc, 1, 3, flows, 2.0)  # stride 3, as the lanes' W
    out = np.zeros(len(OUTPUTS))
    step.flows_to_outputs(acc, 1, 3, out)
    assert [out[O[name]] for name in step.FLOWS] == [2.0 * f for f in flows]


def test_each_strategy_is_chosen_by_the_config_and_warmed_by_name():
    from evpipe import warm
    from evpipe.components.motor import MOTOR_KINDS
    from evpipe.sim.strategies import STRATEGIES, strategy_for

    assert set(warm.STRATEGIES) == set(STRATEGIES)
    foc = MOTOR_KINDS["pmsm_foc"]
    assert strategy_for(foc, "fast", traces=False) == "fast"
    assert strategy_for(foc, "fast", traces=True) == "forward"
    assert strategy_for(foc, "forward", traces=False) == "forward"
    assert strategy_for(MOTOR_KINDS["pmsm_abc"], "fast", traces=False) == "pmsm_abc"
