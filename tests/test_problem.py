"""The declared study: validation of cfg.problem and the F / G / cv arrays it derives."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from evpipe.problem import INVALID_CV, Problem
from tests.conftest import compose_cfg


@pytest.fixture(scope="module")
def cfg():
    return compose_cfg("+experiment=nedc_pareto")


@pytest.fixture(scope="module")
def paper(cfg):
    return Problem.from_cfg(cfg)


def _with(cfg, **problem):
    """cfg with problem entries replaced (variables/objectives/constraints lists)."""
    cfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    for key, value in problem.items():
        cfg.problem[key] = value
    return cfg


def _wide(**columns) -> pd.DataFrame:
    base = {
        "ns": [80],
        "np": [5],
        "emf": [1.0],
        "rg": [6.0],
        "status": ["ok"],
        "battery_mass_kg": [198.4],
        "max_speed.soc_end": [0.74],
        "max_speed.peak_power_kw": [60.0],
        "acceleration.v10_kmh": [60.0],
        "acceleration.vmax_kmh": [120.0],
    }
    base.update(columns)
    n = max(len(v) for v in base.values())
    return pd.DataFrame({k: v * n if len(v) == 1 else v for k, v in base.items()})


def test_paper_problem_has_table1_space_and_section4_goals(paper):
    assert [(v.name, v.path, v.type) for v in paper.variables] == [
        ("ns", "battery.n_series", "int"),
        ("np", "battery.n_parallel", "int"),
        ("emf", "motor.emf_nm_per_a", "real"),
        ("rg", "transmission.gear_ratio", "real"),
    ]
    assert [(v.low, v.high) for v in paper.variables] == [(1, 100), (1, 10), (0.1, 2.0), (1, 12)]
    assert [(o.key, o.sense) for o in paper.objective_specs] == [
        ("battery_mass_kg", "min"),
        ("max_speed.soc_end", "max"),
        ("max_speed.peak_power_kw", "min"),
        ("rg", "min"),
    ]
    assert paper.constraint_names == [
        "acceleration.v10_kmh",
        "acceleration.vmax_kmh",
        "battery_mass_kg",
        "valid",
    ]


def test_objectives_are_in_minimisation_form(paper):
    wide = _wide(**{"max_speed.soc_end": [0.70, 0.75], "battery_mass_kg": [150.0, 190.0]})
    F = paper.objectives(wide)
    assert F[1, 1] < F[0, 1]  # the higher end SoC is the better (smaller) objective
    assert F[0, 0] < F[1, 0]
    assert np.all(F[:, 3] == wide["rg"].to_numpy())


def test_constraints_are_normalised_by_the_bound_span(paper):
    # v10 bounds [55, 65]: at a bound 0, centre -0.5, one span above the top +1
    wide = _wide(**{"acceleration.v10_kmh": [55.0, 60.0, 75.0]})
    G = paper.constraints(wide)
    assert G[:, 0].tolist() == pytest.approx([0.0, -0.5, 1.0])
    # battery mass one-sided (< 200): normalised by |200|
    heavy = _wide(battery_mass_kg=[250.0])
    assert paper.constraints(heavy)[0, 2] == pytest.approx(50.0 / 200.0)
    assert paper.violation(heavy)[0] == pytest.approx(0.25)
    assert paper.feasible(wide).tolist() == [True, True, False]


def test_failed_or_incomplete_designs_are_infeasible_with_finite_values(paper):
    wide = _wide(
        status=["failed", "ok", "ok"],
        **{"max_speed.soc_end": [np.nan, np.nan, 0.74], "acceleration.v10_kmh": [np.nan, 60, 60]},
    )
    F, G, cv = paper.objectives(wide), paper.constraints(wide), paper.violation(wide)
    assert np.isfinite(F).all() and np.isfinite(G).all()
    assert cv.tolist() == [INVALID_CV, INVALID_CV, 0.0]
    assert paper.feasible(wide).tolist() == [False, False, True]


def test_missing_metric_column_counts_as_missing_value(paper):
    wide = _wide().drop(columns=["acceleration.vmax_kmh"])
    assert paper.violation(wide)[0] == INVALID_CV


def test_any_numeric_parameter_can_be_a_variable_and_an_objective(cfg):
    problem = Problem.from_cfg(
        _with(
            cfg,
            variables=[{"name": "vehicle.mass_kg", "type": "real", "low": 1200, "high": 1800}],
            objectives=[
                {"key": "nedc.energy_wh_per_km", "sense": "min"},
                {"key": "vehicle.mass_kg", "sense": "max"},
            ],
            constraints=[{"key": "acceleration.t_0_100_s", "max": 15}],
        )
    )
    assert problem.variables[0].path == "vehicle.mass_kg"
    assert problem.keys == ["nedc.energy_wh_per_km", "vehicle.mass_kg", "acceleration.t_0_100_s"]


@pytest.mark.parametrize(
    ("section", "entries", "message"),
    [
        ("variables", [{"name": "ns", "type": "int", "low": 5, "high": 5}], "low .* below high"),
        ("variables", [{"name": "ns", "type": "float", "low": 1, "high": 5}], "allowed:"),
        ("variables", [{"name": "np", "type": "int", "low": 1.5, "high": 5}], "must be an integer"),
        ("variables", [{"name": "ns", "type": "int", "low": -10, "high": 5}], r"in \[1, 100\]"),
        ("variables", [{"name": "ns", "type": "real", "low": 1, "high": 5}], "use type int"),
        ("constraints", [{"key": "battery_mass_kg", "min": float("nan")}], "finite number"),
        (
            "variables",
            [{"name": "vehicle.mas_kg", "type": "real", "low": 1, "high": 5}],
            "not a numeric config parameter",
        ),
        ("variables", [], "at least one"),
        ("objectives", [{"key": "max_speed.soc_end", "sense": "maximise"}], "allowed"),
        ("objectives", [{"key": "max_speed.soc_ned", "sense": "max"}], "metrics of max_speed"),
        ("objectives", [{"key": "udds.soc_end", "sense": "max"}], "'udds' is not run"),
        ("objectives", [{"key": "mass", "sense": "min"}], "battery_mass_kg"),
        ("objectives", [{"key": "rg", "sense": "min"}, {"key": "rg", "sense": "max"}], "duplicate"),
        ("constraints", [{"key": "battery_mass_kg"}], "needs a min, a max"),
        ("constraints", [{"key": "battery_mass_kg", "min": 9, "max": 3}], "min .* below max"),
    ],
)
def test_bad_problem_gives_one_line_error_naming_the_entry(cfg, section, entries, message):
    with pytest.raises(ValueError, match=message) as err:
        Problem.from_cfg(_with(cfg, **{section: entries}))
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"problem.{section}")


def test_not_run_error_lists_the_scenarios_that_are_run(cfg):
    with pytest.raises(ValueError) as err:
        Problem.from_cfg(_with(cfg, objectives=[{"key": "hwfet.soc_end", "sense": "max"}]))
    for name in ("nedc", "acceleration", "max_speed"):
        assert name in str(err.value)


def test_scenario_selected_on_the_command_line_becomes_usable():
    cfg = compose_cfg("+experiment=nedc_pareto", "scenario=[nedc,udds]")
    problem = Problem.from_cfg(_with(cfg, objectives=[{"key": "udds.soc_end", "sense": "max"}]))
    assert problem.keys[0] == "udds.soc_end"
