"""FASTSim vehicle import: field mapping, round trip, refused and unsupported fields, whole-car
selection; and the FASTSim runner when the `peers` extra is installed."""

from __future__ import annotations

import copy

import pytest
import yaml

from evpipe.errors import ConfigError
from evpipe.vehicles.__main__ import main
from evpipe.vehicles.fastsim_import import translate
from evpipe.vehicles.write import write
from tests.conftest import CONF, compose_cfg, needs_extra

SHIPPED = {"zoe_ze50": "2022_Renault_Zoe_ZE50_R135.yaml",
           "model3_rwd": "2022 Tesla Model 3 RWD thrml.yaml",
           "bolt_ev": "2020 Chevrolet Bolt EV thrml.yaml"}


def fastsim_bev() -> dict:
    """A small battery-electric vehicle in FASTSim 3.1.0's file layout (made-up values)."""
    state = {"i": 0, "soc": 0.5, "pwr_out_electrical_watts": 0.0}
    return {
        "name": "Test Car 40", "min_fastsim_version": "3.1.0", "year": "2024", "make": None,
        "pt_type": {"BEV": {
            "res": {"thrml": "None", "mass_kilograms": None,
                    "specific_energy_joules_per_kilogram": None, "pwr_out_max_watts": 90000.0,
                    "energy_capacity_joules": 144e6, "eff_interp": {"Constant": 0.97},
                    "min_soc": 0.05, "max_soc": 0.95, "state": state, "save_interval": 1},
            "em": {"eff_interp_achieved": {"data": {"grid": [[0.0, 0.5, 1.0]],
                                                    "values": [0.8, 0.9, 0.85]},
                                           "strategy": "Linear", "extrapolate": "Error"},
                   "eff_interp_at_max_input": {"data": {"grid": [[0.0, 0.55, 1.17]]}},
                   "pwr_out_max_watts": 60000.0, "specific_pwr_watts_per_kilogram": None,
                   "mass_kilograms": None, "save_interval": 1, "state": state},
            "transmission": {"mass_kilograms": None, "eff_interp": 0.95, "state": state,
                             "save_interval": 1},
            "mass_kilograms": None}},
        "chassis": {"drag_coef": 0.3, "frontal_area_square_meters": 2.2, "wheel_rr_coef": 0.01,
                    "wheel_inertia_kilogram_square_meters": 0.8, "num_wheels": 4,
                    "wheel_radius_meters": 0.3, "tire_code": None, "cg_height_meters": 0.5,
                    "wheel_fric_coef": 0.8, "drive_type": "FWD", "drive_axle_weight_frac": 0.6,
                    "wheel_base_meters": 2.5, "mass_kilograms": None,
                    "glider_mass_kilograms": None, "cargo_mass_kilograms": None},
        "cabin": "None", "hvac": "None", "mass_kilograms": 1400.0, "pwr_aux_base_watts": 300.0,
        "save_interval": 1, "state": {"i": 0, "dist_meters": 0.0},
    }


def test_fields_map_to_evpipe_keys_with_hand_computed_values():
    car = translate(fastsim_bev(), "test")
    assert car.name == "test_car_40"
    vehicle, motor, battery = car.configs["vehicle"], car.configs["motor"], car.configs["battery"]
    assert vehicle["mass_kg"] == 1400.0 and vehicle["aux_power_w"] == 300.0
    assert vehicle["wheel_inertia_kg_m2"] == 0.8 and vehicle["wheel_count"] == 4
    # FWD grip limit: 0.8 * 0.6 * 9.8 / (1 + 0.5 * 0.8 / 2.5) = 4.704 / 1.16
    assert vehicle["traction_accel_max_mps2"] == pytest.approx(4.0551724, rel=1e-7)
    assert battery["energy_capacity_kwh"] == pytest.approx(40.0)
    assert battery["soc_init"] == battery["soc_max"] == 0.95 and battery["soc_min"] == 0.05
    assert battery["power_discharge_max_w"] == battery["power_charge_max_w"] == 90000.0
    assert battery["efficiency"] == 0.97 and battery["specific_energy_wh_per_kg"] is None
    assert motor["power_max_w"] == 60000.0 and motor["efficiency_interpolation"] == "linear"
    # FASTSim 3.1.0 regenerates at the efficiency of zero output power: the axis gains -1
    assert motor["efficiency_power_fraction_points"] == [-1.0, 0.0, 0.5, 1.0]
    assert motor["efficiency_values"] == [0.8, 0.8, 0.9, 0.85]
    assert car.configs["transmission"] == {"efficiency": 0.95, "wheel_radius_m": 0.3}
    assert car.unsupported == [] and car.approximated == []


def test_newer_array_layout_reads_the_same():
    data = fastsim_bev()
    table = data["pt_type"]["BEV"]["em"]["eff_interp_achieved"]["data"]
    table["grid"] = [{"v": 1, "dim": [3], "data": [0.0, 0.5, 1.0]}]
    table["values"] = {"v": 1, "dim": [3], "data": [0.8, 0.9, 0.85]}
    assert translate(data, "test").configs == translate(fastsim_bev(), "test").configs


def test_mirrored_regeneration_keeps_the_source_axis():
    motor = translate(fastsim_bev(), "test", regen="mirror").configs["motor"]
    assert motor["efficiency_power_fraction_points"] == [0.0, 0.5, 1.0]


def test_round_trip_through_the_written_yaml(tmp_path):
    car = translate(fastsim_bev(), "file test_car.yaml")
    write(car, tmp_path)
    for group, values in car.configs.items():
        text = (tmp_path / group / f"{car.name}.yaml").read_text()
        assert "Source: file test_car.yaml (min_fastsim_version 3.1.0)" in text
        assert "Apache License 2.0" in text
        reloaded = yaml.safe_load(text)
        reloaded.pop("defaults", None)
        assert reloaded == values


def test_unknown_and_thermal_fields_are_listed_not_dropped(tmp_path, capsys):
    data = fastsim_bev()
    data["chassis"]["spoiler_angle_degrees"] = 12.0
    data["cabin"] = {"LumpedCabin": {"heat_capacitance_joules_per_kelvin": 8e4}}
    car = translate(data, "test")
    assert car.unsupported == ["cabin = LumpedCabin: cabin thermal model, not simulated",
                               "chassis.spoiler_angle_degrees = 12.0: not an evpipe parameter"]
    source = tmp_path / "car.yaml"
    source.write_text(yaml.safe_dump(data))
    status = main(["import", str(source), "--conf-dir", str(tmp_path / "conf")])
    assert status == 0  # written and valid
    printed = capsys.readouterr().out
    assert "unsupported (not simulated): 2" in printed and "spoiler_angle_degrees" in printed
    header = (tmp_path / "conf" / "vehicle" / "test_car_40.yaml").read_text()
    assert "#   - chassis.spoiler_angle_degrees = 12.0: not an evpipe parameter" in header


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(pt_type={"HEV": {}}), "pt_type: HEV; only battery-electric"),
    (lambda d: d["pt_type"]["BEV"]["em"]["eff_interp_achieved"].update(
        strategy={"Step": "Upper"}), "allowed: Linear, Step: Lower"),
    (lambda d: d["pt_type"]["BEV"]["transmission"].update(eff_interp={"Interp1D": {}}),
     "only a constant efficiency"),
    (lambda d: d["chassis"].update(drive_type="6WD"), "drive_type='6WD'"),
    (lambda d: d["pt_type"]["BEV"]["res"].pop("energy_capacity_joules"),
     "energy_capacity_joules: missing"),
])
def test_refused_vehicles_give_one_line_errors(edit, message):
    data = copy.deepcopy(fastsim_bev())
    edit(data)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")) as err:
        translate(data, "test")
    assert "\n" not in str(err.value)


def test_cli_refuses_a_hybrid_with_exit_2(tmp_path, capsys):
    data = fastsim_bev()
    data["pt_type"] = {"HEV": {}}
    source = tmp_path / "hev.yaml"
    source.write_text(yaml.safe_dump(data))
    assert main(["import", str(source), "--conf-dir", str(tmp_path)]) == 2
    assert "only battery-electric vehicles (BEV)" in capsys.readouterr().err
    assert not (tmp_path / "vehicle").exists()


def test_temperature_dependent_battery_is_read_at_22_degc():
    data = fastsim_bev()
    data["pt_type"]["BEV"]["res"]["eff_interp"] = {"CRateTemperature": {
        "data": {"grid": [[-1.0, 1.0], [0.0, 44.0]], "values": [[0.90, 0.96], [0.92, 0.98]]},
        "strategy": "Linear", "extrapolate": "Clamp"}}
    car = translate(data, "test")
    battery = car.configs["battery"]
    assert battery["efficiency"] is None
    assert battery["efficiency_c_rate_points_per_h"] == [-1.0, 1.0]
    assert battery["efficiency_table"] == pytest.approx([0.93, 0.95])  # halfway from 0 to 44 degC
    assert car.approximated == ["pt_type.BEV.res.eff_interp: CRateTemperature at 22 degC "
                                "(FASTSim's thermal model lets the battery temperature vary)"]


def test_wheel_radius_from_the_tire_code():
    data = fastsim_bev()
    data["chassis"].update(wheel_radius_meters=None, tire_code="P205/55R16")
    radius = translate(data, "test").configs["transmission"]["wheel_radius_m"]
    assert radius == pytest.approx(16 * 0.0254 / 2 + 0.205 * 0.55)


def test_existing_car_is_not_overwritten(tmp_path):
    car = translate(fastsim_bev(), "test")
    write(car, tmp_path)
    with pytest.raises(ConfigError, match="exists; choose another --name or pass --force"):
        write(car, tmp_path)
    write(car, tmp_path, force=True)


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_vehicle_selects_the_whole_shipped_car(name):
    cfg = compose_cfg(f"vehicle={name}")
    assert cfg.motor.kind == "efficiency_map" and cfg.battery.kind == "energy"
    assert cfg.inverter.efficiency == 1.0
    assert "Apache License 2.0" in (CONF / "vehicle" / f"{name}.yaml").read_text()
    assert compose_cfg(f"vehicle={name}", "motor=pmsm_foc").motor.kind == "pmsm_foc"


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_cars_validate(name):
    import evpipe
    model, _ = evpipe.validate(compose_cfg(f"vehicle={name}"))
    assert model.parts["motor"].kind == "efficiency_map" and model.energy_store


@needs_extra("peers", "fastsim")
@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_cars_are_what_the_importer_writes_today(name):
    from evpipe.vehicles import fastsim_run

    data = yaml.safe_load(fastsim_run.vehicle(SHIPPED[name]).to_yaml())
    source = f"FASTSim {fastsim_run.version()} resource {SHIPPED[name]}"
    car = translate(data, source, name)
    for group, values in car.configs.items():
        shipped = yaml.safe_load((CONF / group / f"{name}.yaml").read_text())
        shipped.pop("defaults", None)
        assert shipped == values, group


@needs_extra("peers", "fastsim")
def test_fastsim_runner_tolerates_trace_misses():
    from evpipe.vehicles import fastsim_run

    veh = fastsim_run.vehicle(SHIPPED["zoe_ze50"])
    met = fastsim_run.energy(fastsim_run.simulate(veh, fastsim_run.cycle("udds")))
    assert met["trace_met"] and met["distance_km"] == pytest.approx(11.99, abs=0.01)
    # the battery delivers the wheels' net energy plus every loss and the aux load
    assert met["chemical_wh_per_km"] > met["terminal_wh_per_km"] > met["wheel_net_wh_per_km"]
    weak = veh.to_dict()
    weak["pt_type"]["BEV"]["em"]["pwr_out_max_watts"] = 30000.0
    slow = fastsim_run.energy(fastsim_run.simulate(
        fastsim_run.fastsim().Vehicle.from_dict(weak), fastsim_run.cycle("wltc3b")))
    assert not slow["trace_met"] and slow["distance_km"] < 23.2
