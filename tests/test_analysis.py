"""Analyses of picks and models: robustness, verification, sensitivity, samplers, reuse, compare.

A small study (two hand-picked designs, stored through the real Evaluator, with picks) is the
subject; its scenarios are short (no cycle, a 30 s max-speed test) so the three-phase model and
hundreds of perturbed cases stay cheap.
"""

from __future__ import annotations

import math
import shutil
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

import evpipe
from evpipe.analysis import common, reuse, robustness, sensitivity, verification
from evpipe.analysis.report import write_sensitivity_report
from evpipe.app import run_simulate
from evpipe.components.base import ConfigError
from evpipe.db import Store
from evpipe.evaluate import Evaluator
from evpipe.export import main as export_main
from evpipe.optimize import qmc
from evpipe.optimize.algorithms import make_algorithm
from evpipe.problem import Problem, design_points
from evpipe.report import write_report
from evpipe.report.__main__ import main as report_main
from evpipe.runinfo import run_record
from tests.conftest import CONF, compose_cfg

# the paper's study on short scenarios: acceleration (30 s) and a 30 s max-speed test
SHORT = ("+experiment=nedc_pareto", "scenario=[]", "+scenario={}",
         "performance.max_speed.duration_s=30")
OPTIMUM = {"ns": 80, "np": 4, "emf": 0.251, "rg": 6.1}
DEFAULT = {"ns": 80, "np": 5, "emf": 1.0, "rg": 6.0}
CELL_KG = 0.496
PERTURB = ("robustness=default",
           "robustness.perturbations=[{path: np, offset: [0, 1, 2]}, "
           "{path: vehicle.mass_kg, offset: [0, 100, 200]}]",
           "robustness.scenarios=[grade]", "robustness.constraints=[]",
           "robustness.metrics=[grade.energy_wh_per_km]")


def store_study(store: Store, cfg, points: list[dict], picks: dict[str, int]) -> SimpleNamespace:
    """Evaluate `points` as a finished optimize run; rule -> index of the point it picks."""
    run_id = store.start_run(**run_record(cfg))
    wide = Evaluator(cfg, store, run_id)(pd.DataFrame(points))
    ids = [int(i) for i in wide["design_id"]]
    store.write_pareto(run_id, ids)
    store.write_selections(run_id, [{"rule": r, "design_id": ids[i], "rank": 1}
                                    for r, i in picks.items()])
    store.finish_run(run_id)
    return SimpleNamespace(run_id=run_id, ids=ids, wide=wide)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("analysis")
    cfg = compose_cfg(*SHORT, f"db.url=duckdb:///{root / 'a.duckdb'}")
    store = Store.from_config(cfg.db)
    done = store_study(store, cfg, [OPTIMUM, DEFAULT],
                       {"min_battery_mass": 0, "knee": 0, "min_gear_ratio": 1})
    yield SimpleNamespace(root=root, cfg=cfg, store=store, **vars(done))
    store.close()


@pytest.fixture(scope="module")
def robust(study):
    cfg = compose_cfg(*SHORT, *PERTURB, f"db.url={study.cfg.db.url}")
    run_id = robustness.run(cfg, study.store, study.run_id)
    constraints = common.judged_constraints(common.stored_config(study.store, run_id))
    cases = robustness.load_cases(study.store, study.run_id, run_id,
                                  [c.key for c in constraints])
    return SimpleNamespace(run_id=run_id, cases=cases,
                           margins=common.margins(cases, constraints, robustness.CASE_COLUMNS))


# robustness -------------------------------------------------------------------------------------
def test_robustness_stores_every_case_as_a_design_linked_to_its_pick(study, robust):
    links = study.store.pick_evaluations(study.run_id, "robustness")
    assert len(links) == 2 * 9 and set(links["pick_design_id"]) == set(study.ids)
    assert (links["run_id"] == robust.run_id).all()
    rows = study.store.designs(robust.run_id)
    assert sorted(rows["design_id"]) == sorted(links["design_id"])
    assert study.store.run(robust.run_id)["mode"] == "robustness"
    assert rows["params_json"].str.contains('"vehicle.mass_kg"').all()
    assert robust.cases["grade.energy_wh_per_km"].notna().all()  # the extra scenario ran
    assert (robust.cases.groupby("pick_design_id")["case_label"].first() == "nominal").all()


def test_robustness_margins_of_a_known_quantity_are_exact(robust, study):
    """Battery mass = ns np m_cell: its margin to 200 kg is known for every np offset."""
    table = robustness.constraint_table(robust.margins).set_index(["pick", "constraint"])
    for pick, np_ in zip(study.ids, (OPTIMUM["np"], DEFAULT["np"]), strict=True):
        row = table.loc[(pick, "battery_mass_kg")]
        assert row["nominal margin"] == pytest.approx(200 - 80 * np_ * CELL_KG, abs=1e-9)
        assert row["worst margin"] == pytest.approx(200 - 80 * (np_ + 2) * CELL_KG, abs=1e-9)
        first = "np +2" if 80 * (np_ + 1) * CELL_KG < 200 else "np +1"
        assert row["breaks first at"] == first
    # np +1 takes the 80s5p default to 238.08 kg: 2 of its 3 np levels x 3 masses violate
    assert table.loc[(study.ids[1], "battery_mass_kg"), "cases violated"] == "6 of 9"


def test_robustness_physics_heavier_car_accelerates_less(robust):
    for (_, np_), group in robust.cases.groupby(["pick_design_id", "np"]):
        v10 = group.sort_values("vehicle.mass_kg")["acceleration.v10_kmh"].to_numpy()
        assert (np.diff(v10) < 0).all(), np_


def test_robustness_ranking_follows_the_worst_normalised_margin(robust):
    ranked = robustness.ranking(robust.margins, robust.cases)
    worst = robust.margins.groupby("pick_design_id")["normalised"].min()
    assert list(ranked["pick"]) == list(worst.sort_values(ascending=False).index)
    assert list(ranked["rank"]) == [1, 2]


@pytest.mark.parametrize("override, message", [
    ("robustness.perturbations=[{path: vehicle.nope, offset: [1]}]", "vehicle.nope"),
    ("robustness.perturbations=[{path: vehicle.mass_kg, offset: [1], relative: [0.1]}]",
     "exactly one of offset, relative, values"),
    ("robustness.perturbations=[{path: vehicle.mass_kg, offset: [0, 0]}]", "repeated levels"),
    ("robustness.scenarios=[mars]", "robustness.scenarios: unknown 'mars'"),
    ("robustness.max_rank=0", r"robustness.max_rank=0: must be an integer in \[1, 100\]"),
])
def test_robustness_bad_spec_is_one_line_naming_the_key(override, message):
    cfg = compose_cfg(*SHORT, "robustness=default", override)
    with pytest.raises(ConfigError, match=message) as err:
        robustness.Spec.from_cfg(cfg)
    assert "\n" not in str(err.value)


def test_robustness_value_out_of_range_names_the_perturbation(study):
    cfg = compose_cfg(*SHORT, *PERTURB,
                      "robustness.perturbations=[{path: vehicle.mass_kg, offset: [0, -2000]}]")
    with pytest.raises(ConfigError, match=r"robustness.perturbations\[0\].*vehicle.mass_kg"):
        robustness.run(cfg, study.store, study.run_id)


# verification -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def verified(study):
    cfg = compose_cfg(*SHORT, "verification=abc", f"db.url={study.cfg.db.url}")
    run_id = verification.run(cfg, study.store, study.run_id)
    return SimpleNamespace(run_id=run_id,
                           pairs=verification.load_pairs(study.store, study.run_id, run_id))


def test_verification_runs_the_three_phase_model_on_each_pick(study, verified):
    run = study.store.run(verified.run_id)
    assert run["mode"] == "verify"
    cfg = common.stored_config(study.store, verified.run_id)
    assert cfg.motor.kind == "pmsm_abc" and cfg.motor.resistance_ohm == 0.1
    assert cfg.motor.torque_max_nm == study.cfg.motor.torque_max_nm  # the study's machine
    pairs = verified.pairs
    assert sorted(pairs.groupby("model").size().tolist()) == [2, 2]
    fast = pairs[pairs["model"] == "fast"].sort_values("design_id")
    assert fast["acceleration.v10_kmh"].tolist() == study.wide["acceleration.v10_kmh"].tolist()
    diff = verification.differences(pairs).set_index(["pick", "metric"])
    assert (diff.xs("acceleration.v10_kmh", level="metric")["relative"].abs() < 0.02).all()
    verdicts = verification.verdicts(pairs, common.judged_constraints(cfg))
    assert (verdicts["verdict"] == "confirmed").all()


def test_verification_flags_a_constraint_the_other_model_breaks():
    problem = Problem.from_cfg(compose_cfg(*SHORT))
    base = {"status": "ok", "failure_reason": None, "battery_mass_kg": 158.72,
            "acceleration.vmax_kmh": 119.6, "max_speed.soc_end": 0.72,
            "max_speed.peak_power_kw": 50.0, "rg": 6.1}
    pairs = pd.DataFrame([
        {**base, "pick_design_id": 1, "design_id": 1, "model": "fast", "feasible": True,
         "acceleration.v10_kmh": 55.2},
        {**base, "pick_design_id": 1, "design_id": 9, "model": "motor=pmsm_abc",
         "feasible": False, "acceleration.v10_kmh": 54.7},
    ])
    verdict = verification.verdicts(pairs, list(problem.constraint_specs))["verdict"].iloc[0]
    assert verdict.startswith("NOT confirmed: acceleration.v10_kmh (margin -0.3")


# the report --------------------------------------------------------------------------------------
def test_study_report_shows_robustness_and_verification(study, robust, verified):
    index = write_report(study.store, study.run_id, study.root / "reports")
    md = index.with_name("report.md").read_text()
    for text in ("## Robustness of the picks", "Picks ranked by their worst case",
                 "## Verification by the three-phase model", "Every pick's constraints are "
                 "confirmed", "FROM pick_evaluations e"):
        assert text in md
    assert index.with_name("robustness.png").stat().st_size > 0
    # an analysis run's report is its study's
    assert write_report(study.store, robust.run_id, study.root / "reports") == index


# sensitivity ------------------------------------------------------------------------------------
def _spec(method: str, names, low: float, high: float, n: int, **kw) -> sensitivity.Spec:
    params = tuple(sensitivity.Parameter(p, low, high, False) for p in names)
    return sensitivity.Spec(method, params, ("y",), n, **kw)


def test_sobol_indices_of_the_ishigami_function_match_their_known_values():
    """Ishigami (a = 7, b = 0.1): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437),
    S13 = 0.2437 (Ishigami & Homma 1990; Saltelli et al. 2008)."""
    spec = _spec("sobol", ("x1", "x2", "x3"), -math.pi, math.pi, 4096)
    X, designs = spec.sample()
    assert len(designs) == 4096 * (2 * 3 + 2)
    y = (np.sin(X[:, 0]) + 7 * np.sin(X[:, 1]) ** 2 + 0.1 * X[:, 2] ** 4 * np.sin(X[:, 0]))
    idx = spec.indices(X, {"y": y}).set_index(["statistic", "parameter", "parameter_2"],
                                              drop=False)
    first = idx[idx["parameter_2"].isna()].set_index(["statistic", "parameter"])["value"]
    for j, (s1, st) in enumerate([(0.3139, 0.5576), (0.4424, 0.4424), (0.0, 0.2437)]):
        assert first[("S1", f"x{j + 1}")] == pytest.approx(s1, abs=0.03)
        assert first[("ST", f"x{j + 1}")] == pytest.approx(st, abs=0.03)
    s2 = idx[idx["statistic"] == "S2"].set_index(["parameter", "parameter_2"])["value"]
    assert s2[("x1", "x3")] == pytest.approx(0.2437, abs=0.06)
    assert (idx["conf"].dropna() > 0).all() and (idx["conf_level"] == 0.95).all()


def test_morris_effects_of_a_linear_function_are_its_slopes():
    """y = 3 x1 - 2 x2 on [0, 2]^3: every elementary effect of x_i is its slope times the range."""
    spec = _spec("morris", ("x1", "x2", "x3"), 0.0, 2.0, 20)
    X, designs = spec.sample()
    assert len(designs) == 20 * 4
    idx = spec.indices(X, {"y": 3 * X[:, 0] - 2 * X[:, 1]}).set_index(["statistic", "parameter"])
    for name, slope in (("x1", 3.0), ("x2", -2.0), ("x3", 0.0)):
        assert idx.loc[("mu", name), "value"] == pytest.approx(2 * slope, abs=1e-9)
        assert idx.loc[("mu_star", name), "value"] == pytest.approx(abs(2 * slope), abs=1e-9)
        assert idx.loc[("sigma", name), "value"] == pytest.approx(0.0, abs=1e-9)


def test_sensitivity_mode_battery_mass_indices_have_their_exact_values(tmp_path):
    """battery_mass_kg = m ns np with ns, np discrete uniform and independent: V_ns = E[np]^2
    Var(ns), V_np = E[ns]^2 Var(np), V_ns,np = Var(ns) Var(np); the vehicle mass plays no part."""
    cfg = compose_cfg("+experiment=paper_sensitivity", "scenario=[]", "+scenario={}",
                      "performance.max_speed.duration_s=5",
                      f"db.url=duckdb:///{tmp_path / 's.duckdb'}",
                      "sensitivity.parameters=[{name: ns, low: 60, high: 100, type: int}, "
                      "{name: np, low: 3, high: 7, type: int}, "
                      "{name: vehicle.mass_kg, low: 1400, high: 1700}]",
                      "sensitivity.metrics=[battery_mass_kg, acceleration.v10_kmh]",
                      "sensitivity.n=512", "sensitivity.batch_size=2048")
    store = Store.from_config(cfg.db)
    run_id = sensitivity.run(cfg, store)
    designs = store.designs(run_id)
    assert len(designs) == 512 * 8 and sorted(designs["generation"].unique()) == [0, 1]
    assert set(designs["ns"]) == set(range(60, 101)) and set(designs["np"]) == set(range(3, 8))
    idx = store.sensitivity_indices(run_id)
    first = idx[idx["parameter_2"].isna()].set_index(["metric", "statistic", "parameter"])
    v_ns, v_np = 25 * (41 ** 2 - 1) / 12, 80 ** 2 * (5 ** 2 - 1) / 12
    v_both = (41 ** 2 - 1) / 12 * (5 ** 2 - 1) / 12
    total = v_ns + v_np + v_both
    exact = {("S1", "ns"): v_ns / total, ("S1", "np"): v_np / total,
             ("ST", "ns"): (v_ns + v_both) / total, ("ST", "np"): (v_np + v_both) / total}
    for (stat, name), value in exact.items():
        assert first.loc[("battery_mass_kg", stat, name), "value"] == pytest.approx(value,
                                                                                   abs=0.04)
    for stat in ("S1", "ST"):  # y does not depend on it: the estimators are exactly 0
        assert abs(first.loc[("battery_mass_kg", stat, "vehicle.mass_kg"), "value"]) < 1e-12
    assert first.loc[("acceleration.v10_kmh", "ST", "vehicle.mass_kg"), "value"] > 0.05
    assert len(idx[idx["statistic"] == "S2"]) == 2 * 3
    page = write_sensitivity_report(store, run_id, tmp_path / "reports")
    assert "Second-order indices S2" in page.with_name("report.md").read_text()
    assert page.with_name("indices.png").exists()


@pytest.mark.parametrize("override, message", [
    ("sensitivity.n=1000", "power of 2"),
    ("sensitivity.confidence=1.5",
     r"sensitivity.confidence=1.5: must be a number in \[0.5, 0.999\]"),
    ("sensitivity.method=fast", "sensitivity.method='fast'"),
    ("sensitivity.parameters=[{name: ns, low: 0, high: 10}, {name: rg, low: 1, high: 2}]",
     r"sensitivity.parameters\[0\].low=0"),
    ("sensitivity.metrics=[nedc.nope]", r"sensitivity.metrics\[0\]: unknown 'nedc.nope'"),
    ("+sensitivity.colour=red", "sensitivity.colour: unknown key"),
])
def test_sensitivity_bad_spec_is_one_line(override, message):
    cfg = compose_cfg("+experiment=paper_sensitivity", override)
    with pytest.raises(ConfigError, match=message) as err:
        sensitivity.Spec.from_cfg(cfg)
    assert "\n" not in str(err.value)


# samplers ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, n", [("lhs", 1000), ("sobol", 1024)])
def test_lhs_and_sobol_points_fill_every_integer_evenly(kind, n):
    """Both are stratified in each variable: 1000 LHS points put exactly 10 on each of ns's 100
    integers; the 1024 Sobol' points of a (0, 10, 1)-net are off by at most the two cells a bin
    cuts."""
    cfg = compose_cfg(f"optimizer={kind}", f"optimizer.n_samples={n}")
    problem = Problem.from_cfg(cfg)
    X = qmc.points(cfg.optimizer, problem, n)
    assert X.shape == (n, 4)
    for j, v in enumerate(problem.variables):
        assert X[:, j].min() >= v.low and X[:, j].max() <= v.high
        if v.type == "int":
            counts = np.bincount(X[:, j].astype(int) - int(v.low))
            assert len(counts) == v.high - v.low + 1  # every integer, each about equally often
            assert np.abs(counts - n / len(counts)).max() <= 2
    assert np.array_equal(X, qmc.points(cfg.optimizer, problem, n))
    other = compose_cfg(f"optimizer={kind}", "seed=1")
    assert not np.array_equal(X, qmc.points(other.optimizer, problem, n))
    algorithm, n_gen = make_algorithm(cfg.optimizer, problem)
    assert n_gen == math.ceil(n / cfg.optimizer.batch_size)


def test_sobol_sampler_refuses_a_count_that_is_not_a_power_of_2():
    cfg = compose_cfg("optimizer=sobol", "optimizer.n_samples=1000")
    with pytest.raises(ConfigError, match="power of 2"):
        make_algorithm(cfg.optimizer, Problem.from_cfg(cfg))


# reuse ------------------------------------------------------------------------------------------
def test_design_points_by_id_take_the_stored_design(study, tmp_path):
    first = study.ids[0]
    cfg = compose_cfg(*SHORT, f"db.url={study.cfg.db.url}", "db.cache=false", "mode=simulate",
                      f"design.points=[{{design_id: {first}}}, "
                      f"{{design_id: {first}, rg: 6.5, label: slower}}]")
    points = design_points(cfg, study.store)
    assert list(points) == [f"design_{first}", "slower"]
    X = pd.DataFrame(list(points.values()))
    assert X[["ns", "np", "emf"]].iloc[1].tolist() == [80, 4, 0.251] and X["rg"].tolist() == [
        6.1, 6.5]
    run_id = run_simulate(cfg, study.store, tmp_path)
    again = study.store.metrics(run_id, wide=True).iloc[0].drop("design_id")
    stored = study.store.metrics(study.run_id, wide=True).set_index("design_id").loc[first]
    assert again.equals(stored.loc[again.index])
    bad = compose_cfg(*SHORT, f"db.url={study.cfg.db.url}", "design.points=[{design_id: 99999}]")
    with pytest.raises(ConfigError, match=r"design.points\[0\]: design_id 99999: no such"):
        design_points(bad, study.store)


def _export_and_simulate(store, design_id: int, tmp_path):
    """Export the design into a copy of the config tree, simulate the exported option (cache
    off), and return (its config, stored metrics, metrics simulated again)."""
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf, dirs_exist_ok=True)
    path = reuse.export_design(store, design_id, conf_dir=conf)
    assert path == conf / "design" / f"design_{design_id}.yaml"
    assert path.read_text().startswith("# @package _global_\n")
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("config", overrides=[f"design={path.stem}", "db.cache=false",
                                           f"db.url={store.db.url}"])
    run_id = run_simulate(cfg, store, tmp_path)
    assert store.designs(run_id)["cached_from"].isna().all()  # simulated, not read back
    columns = ["scenario", "metric", "value"]
    again = store.metrics_for(store.designs(run_id)["design_id"])[columns]
    return cfg, store.metrics_for([design_id])[columns], again


def test_exported_design_reproduces_its_stored_metrics_exactly(study, tmp_path):
    cfg, stored, again = _export_and_simulate(study.store, study.ids[1], tmp_path)
    assert cfg.motor.torque_max_nm == study.cfg.motor.torque_max_nm  # the calibrated motor
    assert cfg.performance.max_speed.duration_s == 30
    assert len(stored) == 6 and again.equals(stored)


@pytest.mark.xfail(strict=True, reason="the fast path runs a whole batch forward when it varies "
                   "mass or road load (README, Performance), so a case stored from such a batch "
                   "and simulated alone agrees only to the fast path's tolerance")
def test_exported_robustness_case_reproduces_its_stored_metrics_exactly(study, robust,
                                                                         tmp_path):
    """A robustness case: varied mass and np, an extra scenario, the study's calibrated motor."""
    case = robust.cases.sort_values("size").iloc[-1]
    cfg, stored, again = _export_and_simulate(study.store, int(case["design_id"]), tmp_path)
    assert "grade" in cfg.performance and cfg.vehicle.mass_kg == 1540.0
    assert len(stored) == 3 + 3 + 9  # acceleration, max_speed, grade
    assert np.allclose(again["value"], stored["value"], rtol=1e-4)  # the fast path's tolerance
    assert again.equals(stored)


def test_export_refuses_a_design_whose_model_changed(study, tmp_path, capsys):
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    design_id = study.ids[0]
    study.store.read_sql(f"UPDATE designs SET model_hash = 'other' WHERE design_id = {design_id}")
    try:
        db = study.cfg.db.url.removeprefix("duckdb:///")
        assert export_main([f"design_id={design_id}", f"db={db}", f"conf={conf}"]) == 2
        assert "model_hash" in capsys.readouterr().err
        assert not (conf / "design" / f"design_{design_id}.yaml").exists()
        with pytest.raises(SystemExit) as err:
            export_main(["design_id=x"])
        assert err.value.code == 2
    finally:
        model = evpipe.model_hash(study.cfg)
        study.store.read_sql(f"UPDATE designs SET model_hash = '{model}' "
                             f"WHERE design_id = {design_id}")


def test_compare_report_puts_two_studies_side_by_side(study, tmp_path, capsys):
    other = store_study(study.store, study.cfg, [DEFAULT, {**OPTIMUM, "rg": 6.0}],
                        {"min_battery_mass": 1, "min_gear_ratio": 0})
    db = study.cfg.db.url.removeprefix("duckdb:///")
    runs = f"{study.run_id},{other.run_id}"
    for arg in (f"compare={runs}", f"run={runs}"):
        assert report_main([arg, f"db={db}", f"out={tmp_path / 'page'}"]) == 0
    index = tmp_path / "page" / "index.html"
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(index)
    md = index.with_name("report.md").read_text()
    assert md.count("min_battery_mass |") == 2 and other.run_id in md
    assert report_main([f"compare={study.run_id}", f"db={db}"]) == 2


# the fair problem -------------------------------------------------------------------------------
def test_fair_problem_refuses_a_design_that_never_reaches_the_reference():
    paper = compose_cfg("+experiment=nedc_pareto")
    fair = compose_cfg("+experiment=nedc_pareto_fair")
    assert fair.name == "nedc_pareto_fair" and fair.mode == "optimize"
    designs = pd.DataFrame([OPTIMUM, {**OPTIMUM, "rg": 6.3}])  # Vmax 119.6 and ~116 km/h
    res = evpipe.simulate(paper, designs)
    wide = res.designs.join(res.metrics.assign(
        key=res.metrics["scenario"] + "." + res.metrics["metric"]).pivot(
        index="row", columns="key", values="value"))
    assert wide["max_speed.max_speed_kmh"].iloc[1] < 119.5 < wide["acceleration.vmax_kmh"].iloc[0]
    assert Problem.from_cfg(paper).feasible(wide).tolist() == [True, True]
    assert Problem.from_cfg(fair).feasible(wide).tolist() == [True, False]


# the command line ---------------------------------------------------------------------------------
NARROW = ("problem.variables=[{name: ns, type: int, low: 60, high: 85}, "
          "{name: np, type: int, low: 3, high: 5}, {name: emf, type: real, low: 0.5, high: 1.0}, "
          "{name: rg, type: real, low: 5.6, high: 6.2}]")


def test_a_study_with_analyses_and_a_standalone_robustness_run(tmp_path, monkeypatch, capsys):
    """`python -m evpipe +experiment=nedc_pareto ...` verifies and perturbs its picks and reports
    both; `mode=robustness study=latest` analyses the stored study again."""
    from evpipe.app import run

    monkeypatch.chdir(tmp_path)
    common_args = (*SHORT, NARROW, f"db.url=duckdb:///{tmp_path / 'c.duckdb'}",
                   f"optimizer.checkpoint_dir={tmp_path / 'ck'}")
    study_id = run(compose_cfg(*common_args, *PERTURB, "verification=abc",
                               "optimizer.pop_size=12", "optimizer.n_gen=2"))
    with Store(str(tmp_path / "c.duckdb"), read_only=True) as store:
        modes = store.read_sql("SELECT mode FROM runs ORDER BY started_at")["mode"].tolist()
        links = store.pick_evaluations(study_id)
    assert modes == ["optimize", "verify", "robustness"]
    assert set(links["analysis"]) == {"verification", "robustness"}
    md = (tmp_path / "reports" / "nedc_pareto" / study_id / "report.md").read_text()
    assert "## Robustness of the picks" in md and "## Verification by the three-phase" in md
    assert f"report: reports/nedc_pareto/{study_id}/index.html" in capsys.readouterr().out
    again = run(compose_cfg(*common_args, *PERTURB, "mode=robustness", "study=latest",
                            "report=false"))
    assert f"Robustness of the picks of run {study_id} (run {again})" in capsys.readouterr().out
    with Store(str(tmp_path / "c.duckdb"), read_only=True) as store:
        assert store.run(again)["mode"] == "robustness"
        assert common.latest_run(store, study_id, "robustness") == again
    with pytest.raises(ConfigError, match="mode=verify: choose the analysis with verification="):
        run(compose_cfg(*common_args, "mode=verify", "study=latest", "~verification"))
