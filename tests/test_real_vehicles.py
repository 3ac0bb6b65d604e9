"""Real-vehicle physics: the efficiency-map motor, the energy-store battery, the auxiliary load,
wheel inertia and the grip limit, on the shipped FASTSim cars (docs/real_vehicles.md)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import evpipe
from evpipe.components.motor import _map_input_fraction, _map_output_fraction
from evpipe.components.numerics import segment_table, table_value
from evpipe.errors import ConfigError
from evpipe.sim.layout import ENERGY_TERMS
from tests.conftest import compose_cfg, small_study

ZOE = ("vehicle=zoe_ze50",)
# The Zoe's map (FASTSim 3.1.0) and the Model 3's (the same values, held: Step: Lower).
ZOE_X = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0)
ZOE_ETA = (0.84, 0.86, 0.88, 0.9, 0.91, 0.92, 0.94, 0.95, 0.95, 0.94, 0.93)
NO_DESIGN = pd.DataFrame([{}])


def _run(*overrides, traces=False, designs=NO_DESIGN):
    return evpipe.simulate(compose_cfg(*ZOE, *overrides), designs, traces=traces)


@pytest.mark.parametrize(("x", "linear", "held"), [
    (-0.5, 0.84, 0.84),    # below the axis: its first value
    (0.0, 0.84, 0.84),
    (0.03, 0.87, 0.86),    # halfway from 0.86 to 0.88; held at 0.86
    (0.1, 0.92, 0.92),     # on a point
    (0.3, 0.945, 0.94),    # halfway from 0.94 to 0.95
    (0.9, 0.935, 0.94),
    (1.0, 0.93, 0.93),
    (1.5, 0.93, 0.93),     # beyond: its last value
])
def test_map_interpolation_matches_hand_computed_values(x, linear, held):
    assert table_value(segment_table(ZOE_X, ZOE_ETA, "linear"), x) == pytest.approx(linear,
                                                                                   abs=1e-12)
    assert table_value(segment_table(ZOE_X, ZOE_ETA, "previous"), x) == pytest.approx(held,
                                                                                     abs=1e-12)


@pytest.mark.parametrize("how", ["linear", "previous"])
@pytest.mark.parametrize("x", [0.01, 0.05, 0.3, 0.7, 0.9])
def test_map_inverse_gives_back_the_shaft_power(how, x):
    """The envelope's inverse: electrical power x / eta(x) (driving), x eta(x) (generating)."""
    tab = segment_table(ZOE_X, ZOE_ETA, how)
    eta = table_value(tab, x)
    assert _map_input_fraction(tab, x / eta) == pytest.approx(x, abs=1e-12)
    assert _map_output_fraction(tab, x * eta) == pytest.approx(x, abs=1e-12)


@pytest.mark.parametrize("path", ["forward", "fast"])
def test_zoe_drives_every_cycle_and_its_energy_balances(path):
    res = _run(f"sim.path={path}", "scenario=[nedc,udds,hwfet,wltc3b]")
    assert res.designs.status.tolist() == ["ok"]
    e = res.energy.set_index("scenario")
    booked = e[list(ENERGY_TERMS)].sum(axis=1) + e.ke_end_j - e.ke_start_j
    # the fast path books a settled tail's chunk at its midpoint OCV
    np.testing.assert_allclose(booked, e.e_chemical_j, rtol=1e-9 if path == "forward" else 1e-7)
    wide = res.wide().iloc[0]
    for cycle in ("nedc", "udds", "hwfet", "wltc3b"):
        assert wide[f"{cycle}.max_speed_error_kmh"] < 3.0  # followed as the paper's car does
        assert 80.0 < wide[f"{cycle}.energy_wh_per_km"] < 200.0


@pytest.mark.parametrize("path", ["forward", "fast"])
def test_aux_load_draws_its_power_over_the_whole_cycle_standstill_included(path):
    """250 W for NEDC's 1180 s at the terminals, stopped or not; the wheels do not notice.

    (From a SoC below soc_max: at soc_max, braking feeds the aux load but cannot charge.)
    """
    with_aux, without = (_run(f"sim.path={path}", "scenario=[nedc]", "performance=[]",
                              "battery.soc_max=1", f"vehicle.aux_power_w={p}").energy.iloc[0]
                         for p in (250.0, 0.0))
    assert with_aux.e_aux_j == pytest.approx(250.0 * 1180.0, rel=1e-9)
    assert without.e_aux_j == 0.0
    assert with_aux.e_wheel_pos_j == pytest.approx(without.e_wheel_pos_j, rel=1e-12)
    assert with_aux.e_terminal_j - without.e_terminal_j == pytest.approx(250.0 * 1180.0,
                                                                         rel=1e-6)


def test_wheel_inertia_adds_n_j_over_r_squared_to_the_moving_mass():
    """Kinetic energy at the end of the acceleration test is (M + n J / r^2) v^2 / 2."""
    e = _run("scenario=[]", "performance=[acceleration]").energy.iloc[0]
    m_eff = 1600.0 + 4 * 0.815 / 0.31045 ** 2
    assert e.ke_end_j == pytest.approx(0.5 * m_eff * e.v_max_reached_mps ** 2, rel=1e-12)


def test_grip_limits_the_launch():
    """Power-limited without a torque limit, the Zoe launches at its grip limit, no faster."""
    tr = _run("scenario=[]", "performance=[acceleration]", "sim.trace_dt_s=0.1",
              traces=True).traces
    accel = np.diff(tr.speed_kmh.to_numpy() / 3.6) / np.diff(tr.time_s.to_numpy())
    assert accel.max() == pytest.approx(4.109180345285524, rel=1e-6)
    grip_less = _run("scenario=[]", "performance=[acceleration]", "motor.torque_max_nm=600",
                     "vehicle.traction_accel_max_mps2=null").wide().iloc[0]
    limited = _run("scenario=[]", "performance=[acceleration]").wide().iloc[0]
    assert grip_less["acceleration.t_0_100_s"] < limited["acceleration.t_0_100_s"]


@pytest.mark.parametrize("eta", [1.0, 0.9])
def test_energy_store_soc_counts_chemical_energy_through_its_efficiency(eta):
    """Full demand never regenerates: chemical = terminal / eta; SoC drop = chemical / E."""
    e = _run("scenario=[]", "performance=[acceleration]",
             f"battery.efficiency={eta}").energy.iloc[0]
    assert e.e_chemical_j == pytest.approx(e.e_terminal_j / eta, rel=1e-12)
    assert 0.98 - e.soc_end == pytest.approx(e.e_chemical_j / (54.66 * 3.6e6), rel=1e-9)
    assert e.e_internal_j == pytest.approx(e.e_chemical_j - e.e_terminal_j, rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("path", ["forward", "fast"])
def test_a_full_battery_takes_no_regeneration(path):
    """Downhill from soc_max the brakes take it all; below soc_max the battery charges."""
    hill = ("scenario=[]", "performance=[grade]", "performance.grade.grade_percent=-4",
            "vehicle.aux_power_w=0", f"sim.path={path}")
    full = _run(*hill).energy.iloc[0]
    assert full.soc_end == 0.98 and full.e_chemical_j == 0.0
    assert full.e_friction_brake_j > 0.0
    room = _run(*hill, "battery.soc_max=1.0").energy.iloc[0]
    assert room.soc_end > 0.98 and room.e_chemical_j < 0.0


def test_energy_store_reaching_soc_min_fails_with_its_reason():
    res = _run("scenario=[wltc3b]", "performance=[]", "battery.energy_capacity_kwh=2",
               "battery.soc_min=0.5")
    assert res.designs.status.tolist() == ["failed"]
    assert res.designs.failure_reason[0] == ("wltc3b: battery depleted (state of charge "
                                             "reached battery.soc_min)")


def test_pack_mass_from_specific_energy_joins_the_vehicle_mass():
    designs = pd.DataFrame({"battery.energy_capacity_kwh": [30.0, 60.0]})
    res = _run("scenario=[]", "performance=[acceleration]",
               "battery.specific_energy_wh_per_kg=150", designs=designs)
    np.testing.assert_allclose(res.designs.battery_mass_kg, [200.0, 400.0], rtol=1e-12)
    t100 = res.wide()["acceleration.t_0_100_s"].to_numpy()
    assert t100[1] > t100[0]  # the heavier pack accelerates slower


@pytest.mark.parametrize("car", ["model3_rwd", "bolt_ev"])
def test_held_map_and_c_rate_efficiency_cars_drive_wltc(car):
    res = evpipe.simulate(compose_cfg(f"vehicle={car}", "scenario=[wltc3b]",
                                      "performance=[acceleration]"), NO_DESIGN)
    assert res.designs.status.tolist() == ["ok"]
    e = res.energy.set_index("scenario").loc["wltc3b"]
    loss = e.e_internal_j / e.e_terminal_j
    assert (0.0 if car == "model3_rwd" else 0.002) < loss < 0.05


def test_fast_path_agrees_with_forward_on_the_zoe():
    fwd, quick = (_run(f"sim.path={p}", "scenario=[nedc,wltc3b]").wide().iloc[0]
                  for p in ("forward", "fast"))
    for key in ("nedc.energy_wh_per_km", "wltc3b.energy_wh_per_km", "acceleration.t_0_100_s"):
        assert quick[key] == pytest.approx(fwd[key], rel=5e-3)


@pytest.mark.parametrize("variable", ["emf", "ns", "cell.capacity_ah"])
def test_a_design_may_not_vary_what_the_car_does_not_simulate(variable):
    with pytest.raises(ConfigError, match=f"design variable '{variable}': .* is not simulated"):
        _run("scenario=[]", designs=pd.DataFrame({variable: [1.0]}))


@pytest.mark.parametrize(("overrides", "message"), [
    (("motor.torque_max_nm=null", "vehicle.traction_accel_max_mps2=null"),
     "motor.torque_max_nm=null: without a torque limit"),
    (("motor=pmsm_abc",), "motor.kind=pmsm_abc: simulated on a cell pack only"),
    (("+battery.efficiency_soc_points=[0.0,1.0]", "battery.efficiency=null",
      "+battery.efficiency_table=[0.9,0.95]", "+battery.efficiency_c_rate_points_per_h=[0,1]"),
     "battery.efficiency_soc_points: a SoC-dependent efficiency table is not simulated"),
    (("motor.efficiency_values=[0.9]",), "motor.efficiency_values: needs one efficiency"),
])
def test_refused_real_vehicle_configs_give_one_line_errors(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        evpipe.validate(compose_cfg(*ZOE, *overrides))


def test_a_study_over_an_imported_car_stores_every_design(tmp_path):
    """+experiment=zoe_pareto: NSGA-II over the Zoe's pack size and gear ratio."""
    from evpipe.report import select_and_trace
    from evpipe.report.data import load

    cfg, store, run_id = small_study("zoe_pareto", tmp_path)
    designs = store.designs(run_id).set_index("design_id")
    assert len(designs) == 12 and (designs.status == "ok").all()
    params = designs.params_json.map(json.loads)
    capacity = params.map(lambda p: p["battery.energy_capacity_kwh"])
    np.testing.assert_allclose(designs.battery_mass_kg, capacity * 1000.0 / 167.7, rtol=1e-12)
    metrics = store.metrics(run_id)
    energy = metrics[(metrics.scenario == "wltc3b") & (metrics.metric == "energy_wh_per_km")]
    assert energy.value.between(100.0, 200.0).all()
    picks = select_and_trace(cfg, store, run_id).dropna(subset=["design_id"])
    assert len(picks) and all(len(store.traces(int(i))) for i in picks.design_id)
    # the report shows the study's variables, not the paper's aliases the car does not vary
    assert load(store, run_id).variables == ["battery.energy_capacity_kwh",
                                             "transmission.gear_ratio"]


def test_simulate_mode_runs_an_imported_car_as_configured(tmp_path, capsys):
    """`evpipe vehicle=zoe_ze50 design=as_configured`; the paper's points are refused with the
    way out."""
    from evpipe import app
    from evpipe.db import Store

    store = Store(f"duckdb:///{tmp_path}/r.duckdb")
    cfg = compose_cfg(*ZOE, "design=as_configured")
    app.RUNNERS.lookup("simulate")(cfg, store, tmp_path)
    designs = pd.read_csv(tmp_path / "designs.csv")
    assert designs.label.tolist() == ["as_configured"] and designs.status.tolist() == ["ok"]
    with pytest.raises(ConfigError, match=r"design.points\[0\].ns: .* use design=as_configured"):
        app.RUNNERS.lookup("simulate")(compose_cfg(*ZOE), store, tmp_path)

