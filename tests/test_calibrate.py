"""Calibration: recovers known parameters from targets the model itself generated."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from omegaconf import OmegaConf, open_dict

import evpipe
from evpipe import calibrate
from evpipe.components.base import ConfigError
from evpipe.db import Store
from tests.conftest import compose_cfg

TRUE = {"motor.torque_max_nm": 150.0, "motor.speed_max_rad_s": 680.0, "cell.current_max_a": 40.0,
        "motor.viscous_nm_s_per_rad": 0.02}
TARGETS = [("acceleration", "v10_kmh", "paper_optimum", 1.0),
           ("acceleration", "vmax_kmh", "paper_default", 1.0),
           ("max_speed", "peak_power_kw", "paper_default", 2.0),
           ("max_speed", "soc_end", "paper_optimum", 0.01)]


def _cfg(tmp_path, *overrides):
    return compose_cfg("+experiment=paper_calibration", f"db.url=duckdb:///{tmp_path}/t.duckdb",
                       f"calibration.conf_dir={tmp_path}", *overrides)


def _generated_targets(cfg):
    """Metrics of the design points simulated with the TRUE parameters."""
    points = [{k: v for k, v in p.items() if k != "label"} for p in cfg.design.points]
    labels = [p.label for p in cfg.design.points]
    res = evpipe.simulate(cfg, pd.DataFrame([{**p, **TRUE} for p in points]))
    m = res.metrics
    targets = []
    for scenario, metric, design, tolerance in TARGETS:
        row = labels.index(design)
        value = m[(m.row == row) & (m.scenario == scenario) & (m.metric == metric)].value
        targets.append({"scenario": scenario, "metric": metric, "design": design,
                        "target": float(value.iloc[0]), "tolerance": tolerance})
    return targets


@pytest.fixture(scope="module")
def recovered(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("cal")
    cfg = _cfg(tmp_path)
    with open_dict(cfg):
        cfg.calibration.targets = _generated_targets(cfg)
    store = Store(cfg.db.url)
    run_id = calibrate.main(cfg, store, out_dir=tmp_path)
    return cfg, store, run_id, tmp_path


@pytest.mark.slow
def test_recovers_the_parameters(recovered):
    cfg, store, run_id, _ = recovered
    final = store.read_sql(
        "SELECT d.params_json FROM selections s JOIN designs d USING (design_id) "
        "WHERE s.run_id = :r AND s.rule = 'calibrated'", {"r": run_id})
    params = json.loads(final.params_json.iloc[0])
    start = OmegaConf.to_container(cfg, resolve=True)
    for path, true in TRUE.items():
        section, key = path.split(".")
        assert start[section][key] != pytest.approx(true, rel=0.05)  # the fit had work to do
        assert params[path] == pytest.approx(true, rel=0.01), path


@pytest.mark.slow
def test_run_is_stored_like_any_other(recovered):
    _, store, run_id, tmp_path = recovered
    run = store.run(run_id)
    assert run["mode"] == "calibrate" and run["status"] == "finished"
    designs = store.designs(run_id)
    assert len(designs) == 2 * designs.generation.nunique()  # both points at every evaluation
    residuals = pd.read_csv(tmp_path / "residuals.csv")
    # Within a tenth of each tolerance: a step near the motor's speed limit is taken whole or in
    # sub-steps by a threshold, so the metrics are smooth in the parameters only to a few
    # hundredths of a tolerance, and the least squares lands that close to the targets.
    assert residuals.within.all() and (residuals.residual.abs() < 0.1).all()
    written = pd.read_csv(tmp_path / "designs.csv")  # the run directory's contract files
    assert written["design_id"].tolist() == designs["design_id"].tolist()
    assert written["label"].tolist() == [f"g{g}-{k % 2}" for k, g in
                                         enumerate(designs["generation"])]
    metrics = pd.read_csv(tmp_path / "metrics.csv").dropna(subset=["value"])
    assert len(metrics) == len(store.metrics(run_id))


@pytest.mark.slow
def test_written_options_compose_and_carry_the_fit(recovered):
    _, _, _, tmp_path = recovered
    motor = OmegaConf.load(tmp_path / "motor" / "paper_calibrated.yaml")
    cell = OmegaConf.load(tmp_path / "cell" / "paper_calibrated.yaml")
    assert motor.torque_max_nm == pytest.approx(TRUE["motor.torque_max_nm"], rel=0.01)
    assert cell.current_max_a == pytest.approx(TRUE["cell.current_max_a"], rel=0.01)
    assert motor.kind == "pmsm_foc" and "soc_points" in cell  # self-contained options
    cfg = compose_cfg()
    with open_dict(cfg):
        cfg.motor, cfg.cell = motor, cell
    model, _ = evpipe.validate(cfg)
    assert model.parts["motor"].speed_max_rad_s == pytest.approx(680.0, rel=0.01)


@pytest.mark.parametrize("override, message", [
    ("calibration.parameters.0.path=motor.pole_pairs",
     "calibration.parameters[0].path=motor.pole_pairs: an integer parameter cannot be fitted"),
    ("calibration.parameters.0.path=ns",
     "calibration.parameters[0].path=ns: a design variable; set it in design.points"),
    ("calibration.parameters.0.high=9000",
     "calibration.parameters[0]: bounds [80, 9000] must satisfy low < high inside the allowed"),
    ("calibration.targets.0.scenario=wltc3b",
     "calibration.targets[0].scenario='wltc3b': not run; configured: nedc, acceleration"),
    ("calibration.targets.0.design=mine",
     "calibration.targets[0].design='mine': not a label of design.points; allowed: paper_default"),
])
def test_bad_calibration_gives_one_line_errors(tmp_path, override, message):
    with pytest.raises(ConfigError) as err:
        calibrate.Calibration.from_cfg(_cfg(tmp_path, override))
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
