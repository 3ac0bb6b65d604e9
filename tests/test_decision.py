"""Decision rules on small hand-made fronts with known answers."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from evpipe.decision import (
    DecisionError,
    NoCandidates,
    Objective,
    apply_filters,
    extreme,
    knee,
    lexicographic,
    min_battery_mass,
    min_gear_ratio,
    parse_filter,
    parse_objectives,
    run_rule,
    select,
    topsis,
    validate_rules,
    weighted_sum,
)

CONF = Path(__file__).resolve().parents[1] / "evpipe" / "conf"
PAPER = parse_objectives(
    [
        {"key": "battery_mass_kg", "sense": "min"},
        {"key": "max_speed.soc_end", "sense": "max"},
        {"key": "max_speed.peak_power_kw", "sense": "min"},
        {"key": "rg", "sense": "min"},
    ]
)
DEFAULT_RULES = ["min_battery_mass", "min_gear_ratio", "knee", "weighted_sum", "topsis",
                 "lexicographic"]


def paper_front() -> pd.DataFrame:
    """Six designs in the paper's objectives; 104 and 105 tie on mass with 101."""
    rows = [
        # design_id, mass, soc_end, peak_kw, rg, feasible
        (101, 150.8, 0.721, 178.4, 6.91, True),
        (102, 158.7, 0.728, 160.0, 6.10, True),
        (103, 198.4, 0.759, 151.1, 4.92, True),
        (104, 150.8, 0.730, 175.0, 7.36, True),
        (105, 150.8, 0.730, 170.0, 7.00, True),
        (106, 120.0, 0.800, 100.0, 1.00, False),  # dominant but infeasible
    ]
    cols = ["design_id", "battery_mass_kg", "max_speed.soc_end", "max_speed.peak_power_kw", "rg",
            "feasible"]
    return pd.DataFrame(rows, columns=cols)


def two_d(points, ids=None) -> pd.DataFrame:
    df = pd.DataFrame(points, columns=["f1", "f2"])
    df.insert(0, "design_id", ids if ids is not None else range(1, len(points) + 1))
    return df


OBJ2 = [Objective("f1", "min"), Objective("f2", "min")]


def first(ranking: pd.DataFrame) -> int:
    return int(ranking["design_id"].iloc[0])


def feasible(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["feasible"]].reset_index(drop=True)


def test_min_battery_mass_breaks_ties_by_declared_objectives():
    # 101, 104, 105 tie on mass; 104 and 105 tie on soc_end (max) -> lower peak power: 105
    assert first(min_battery_mass(feasible(paper_front()), PAPER)) == 105


def test_full_tie_goes_to_lowest_design_id_whatever_the_row_order():
    df = two_d([(1.0, 2.0), (1.0, 2.0), (3.0, 0.5)], ids=[9, 4, 7])
    for seed in range(3):
        shuffled = df.sample(frac=1, random_state=seed)
        assert first(extreme(shuffled, OBJ2, "f1")) == 4


def test_min_gear_ratio_and_extreme_sense_max():
    df = feasible(paper_front())
    assert first(min_gear_ratio(df, PAPER)) == 103
    assert first(extreme(df, PAPER, "max_speed.soc_end", "max")) == 103
    ranking = extreme(df, PAPER, "rg")
    assert list(ranking["score"]) == sorted(df["rg"])


def test_knee_two_objectives():
    df = two_d([(0.0, 1.0), (0.2, 0.2), (0.6, 0.1), (1.0, 0.0)])
    assert first(knee(df, OBJ2)) == 2


def test_knee_uses_plane_through_extremes_not_equal_weights():
    objs = [Objective(k, "min") for k in "abc"]
    pts = [(0, 1, 1), (1, 0, 0.3), (1, 1, 0), (0.4, 0.4, 0.4), (0.1, 0.9, 0.3)]
    df = pd.DataFrame(pts, columns=list("abc")).assign(design_id=range(10, 15))
    # plane through the three individual best designs: 0.769 a + 0.231 b + 0.769 c = 1;
    # 14 lies farthest below it while 13 has the lowest plain sum
    assert first(knee(df, objs)) == 14
    assert first(weighted_sum(df, objs)) == 13


def test_knee_symmetric_tie_broken_by_first_objective():
    df = two_d([(0.0, 1.0), (0.5, 0.1), (0.1, 0.5), (1.0, 0.0)])
    assert first(knee(df, OBJ2)) == 3


def test_weighted_sum_follows_weights_and_senses():
    df = two_d([(0.0, 1.0), (0.3, 0.3), (1.0, 0.0)])
    assert first(weighted_sum(df, OBJ2)) == 2
    assert first(weighted_sum(df, OBJ2, weights={"f1": 1.0})) == 1
    assert first(weighted_sum(df, OBJ2, weights={"f2": 1.0})) == 3
    flipped = df.assign(f2=-df["f2"])
    assert first(weighted_sum(flipped, [OBJ2[0], Objective("f2", "max")], {"f2": 1.0})) == 3


def test_topsis_prefers_the_balanced_design_and_respects_max_sense():
    df = two_d([(1.0, 10.0), (2.0, 2.0), (10.0, 1.0)])
    ranking = topsis(df, OBJ2)
    assert first(ranking) == 2
    assert ranking["score"].between(0, 1).all()
    maxed = df.assign(f1=[10.0, 9.0, 1.0])  # f1 now maximised: design 2 is still the balanced one
    assert first(topsis(maxed, [Objective("f1", "max"), OBJ2[1]])) == 2
    assert first(topsis(df, OBJ2, weights={"f1": 10.0, "f2": 1.0})) == 1


def test_lexicographic_tolerances():
    df = feasible(paper_front())
    order = [{"key": "battery_mass_kg", "rel_tol": 0.06}, {"key": "max_speed.peak_power_kw"}]
    # within 6 % of 150.8 kg: 101, 104, 105 and 102 (158.7 kg); lowest power among them: 102
    assert first(lexicographic(df, PAPER, order)) == 102
    strict = [{"key": "battery_mass_kg"}, {"key": "max_speed.peak_power_kw"}]
    assert first(lexicographic(df, PAPER, strict)) == 105
    loose = [{"key": "battery_mass_kg", "abs_tol": 100.0}, {"key": "rg"}]
    assert first(lexicographic(df, PAPER, loose)) == 103


def test_lexicographic_ranks_are_successive_picks():
    df = feasible(paper_front())
    ranking = lexicographic(df, PAPER, [{"key": "battery_mass_kg"}, {"key": "rg"}])
    assert list(ranking["design_id"]) == [101, 105, 104, 102, 103]
    with pytest.raises(DecisionError, match="sense"):
        lexicographic(df, PAPER, [{"key": "acceleration.v10_kmh"}])


def test_filters_and_their_errors():
    df = paper_front()
    assert parse_filter("max_speed.soc_end >= 0.74") == ("max_speed.soc_end", ">=", 0.74)
    assert list(apply_filters(df, ["max_speed.soc_end >= 0.74"])["design_id"]) == [103, 106]
    with_nan = df.assign(rg=[np.nan, 1, 1, 1, 1, 1])
    assert 101 not in set(apply_filters(with_nan, ["rg != 5"])["design_id"])
    for bad in ["soc >> 1", "max_speed.soc_end >= high", "=> 3"]:
        with pytest.raises(DecisionError, match="expected '<key> <op> <number>'") as err:
            parse_filter(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(DecisionError, match="unknown key 'nope'"):
        apply_filters(df, ["nope < 1"])


def test_run_rule_applies_feasibility_then_filters():
    spec = {"kind": "extreme", "key": "battery_mass_kg", "filters": ["max_speed.soc_end >= 0.74"]}
    ranking = run_rule("soc074", spec, paper_front(), PAPER)
    assert list(ranking["design_id"]) == [103]  # 106 is lighter but infeasible
    assert list(ranking["rank"]) == [1]


def test_empty_candidate_set_gives_one_line_message():
    df = paper_front().assign(feasible=False)
    with pytest.raises(NoCandidates) as err:
        run_rule("min_battery_mass", {"kind": "extreme", "key": "battery_mass_kg"}, df, PAPER)
    assert "no candidate left" in str(err.value) and "\n" not in str(err.value)
    cfg = OmegaConf.create({"decision": {"k": {"kind": "knee"}, "t": {"kind": "topsis"}}})
    out = select(cfg, df, PAPER)
    assert list(out["rule"]) == ["k", "t"]
    assert out["design_id"].isna().all() and out["message"].str.contains("no candidate").all()
    with pytest.raises(NoCandidates):
        knee(df.iloc[:0], PAPER)


def test_declaration_errors_are_one_line():
    df = paper_front()
    bad = [
        ({"kind": "magic"}, "kind: unknown 'magic'; allowed: extreme"),
        ({"kind": "knee", "weights": {}}, "unknown parameter for kind knee"),
        ({"kind": "knee", "top": 0}, "top=0"),
        ({"kind": "weighted_sum", "weights": {"rg": -1}}, "must be finite, >= 0"),
        ({"kind": "weighted_sum", "weights": {"nope": 1}}, "unknown key 'nope'"),
    ]
    for spec, message in bad:
        with pytest.raises(DecisionError, match=message) as err:
            run_rule("r", spec, df, PAPER)
        assert "\n" not in str(err.value)
    bad_cfg = OmegaConf.create({"decision": {"r": {"kind": "knee", "filters": ["soc >> 1"]}}})
    with pytest.raises(DecisionError, match="decision filter 'soc >> 1'"):
        validate_rules(bad_cfg)
    with pytest.raises(DecisionError, match="decision.r.kind"):
        validate_rules({"decision": {"r": {"kind": "best"}}})
    with pytest.raises(DecisionError, match="sense='up'"):
        parse_objectives([{"key": "rg", "sense": "up"}])
    with pytest.raises(DecisionError, match="not a column"):
        run_rule("r", {"kind": "knee"}, df.drop(columns="rg"), PAPER)


def test_objectives_accept_scenario_metric_form():
    objs = parse_objectives([{"scenario": "max_speed", "metric": "soc_end", "sense": "max"},
                             {"metric": "battery_mass_kg"}])
    assert objs == [Objective("max_speed.soc_end", "max"), Objective("battery_mass_kg", "min")]


def compose_decision(tmp_path, overrides=()) -> dict:
    """cfg.decision composed by Hydra from conf/decision, selected as conf/config.yaml does."""
    primary = {"defaults": [{"decision": DEFAULT_RULES}, "_self_"],
               "hydra": {"searchpath": [f"file://{CONF}"]}}
    (tmp_path / "primary.yaml").write_text(OmegaConf.to_yaml(primary))
    with initialize_config_dir(str(tmp_path), version_base=None):
        return compose(config_name="primary", overrides=list(overrides))


def test_default_rule_files_compose_and_run(tmp_path):
    cfg = compose_decision(tmp_path)
    assert list(cfg.decision) == DEFAULT_RULES
    validate_rules(cfg)
    df = paper_front()
    out = select(cfg, df, PAPER)
    assert list(out["rule"]) == DEFAULT_RULES
    assert out["message"].isna().all() and (out["rank"] == 1).all()
    picks = dict(zip(out["rule"], out["design_id"], strict=True))
    assert picks["min_battery_mass"] == 105 and picks["min_gear_ratio"] == 103
    assert set(picks.values()) <= set(feasible(df)["design_id"])
    again = select(cfg, df.sample(frac=1, random_state=1), PAPER)
    pd.testing.assert_frame_equal(out, again)


def test_filter_example_rule_file(tmp_path):
    cfg = compose_decision(tmp_path, ["+decision=min_battery_mass_soc074"])
    out = select(cfg, paper_front(), PAPER).set_index("rule")
    assert out.loc["min_battery_mass_soc074", "design_id"] == 103
