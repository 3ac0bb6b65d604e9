"""The paper case study: verdicts follow from the numbers; the table and figures are made."""

from __future__ import annotations

import pandas as pd
import pytest

import evpipe.paper
from evpipe.db import Store
from evpipe.errors import ConfigError
from evpipe.paper import evidence, scans, verdicts
from evpipe.paper.facts import PaperFacts, named_designs
from evpipe.paper.verdicts import VERDICTS, Evidence
from evpipe.problem import Problem
from tests.conftest import compose_cfg


def _never():
    raise AssertionError("evidence is only needed for a missed number")


def test_close_passes_inside_the_tolerance_without_evidence():
    assert verdicts.close("q", 49.0, 50.3, 2.5, _never)["verdict"] == "pass"
    assert verdicts.close("q", 49.0, 51.6, 2.5)["verdict"] == "fail"


@pytest.mark.parametrize("inconsistent, verdict", [(True, "not reproducible"), (False, "fail")])
def test_a_miss_is_not_reproducible_only_with_evidence(inconsistent, verdict):
    row = verdicts.close("q", 0.13, 0.044, 0.01, lambda: Evidence(inconsistent, "because"))
    assert row["verdict"] == verdict and row["reason"] == "because"


def test_bands_and_ranges():
    values = pd.Series([150.0, 190.0])
    assert verdicts.inside("q", (146.8, 198.4), values)["verdict"] == "pass"
    assert verdicts.inside("q", (151.1, 178.4), values)["verdict"] == "fail"
    assert verdicts.spans("q", (4.92, 7.36), pd.Series([5.0, 7.2]), 0.25)["verdict"] == "pass"
    assert verdicts.spans("q", (4.92, 7.36), pd.Series([5.8, 6.4]), 0.25)["verdict"] == "fail"


@pytest.mark.parametrize("value, tolerance", [(150.8, 0.05), (158.72, 0.005), (1180.0, 0.5)])
def test_exact_means_to_the_printed_digit(value, tolerance):
    assert verdicts.printed(value) == pytest.approx(tolerance)


@pytest.fixture(scope="module")
def paper_cfg():
    return compose_cfg("+experiment=paper_reproduction")


def _numbers(cfg):
    """A consistent synthetic result: every number the paper's, except where changed."""
    p = cfg.reproduction.paper
    designs = named_designs(cfg)
    wide = pd.DataFrame(designs).T.astype(float)
    wide["battery_mass_kg"] = wide.ns * wide.np * cfg.cell.mass_kg
    wide["nedc.distance_km"] = p.nedc_distance_km[0]
    wide["nedc.max_speed_error_kmh"] = 1.0
    wide["nedc.soc_drop"] = p.nedc_soc[0] - p.nedc_soc[1]
    for label in ("optimum", "default"):
        for metric in ("peak_power_kw", "soc_end"):
            wide.loc[label, f"max_speed.{metric}"] = p[label][metric][0]
    wide["acceleration.v10_kmh"] = p.optimum.v10_kmh[0]
    wide["acceleration.vmax_kmh"] = p.optimum.vmax_kmh[0]
    wide.loc["default", "acceleration.vmax_kmh"] = p.default.vmax_min_kmh + 1.0
    front = pd.DataFrame({"feasible": [True, True], "battery_mass_kg": [150.8, 198.4],
                          "max_speed.soc_end": [0.72, 0.75], "max_speed.peak_power_kw": [152, 170],
                          "rg": [4.95, 7.3]})
    return wide, front


class Said:
    """A witness whose evidence is named after the question: inconsistent(name) says whether
    it calls the paper's number inconsistent."""

    def __init__(self, inconsistent=lambda name: True):
        self.inconsistent = inconsistent

    def _say(self, name: str) -> Evidence:
        return Evidence(self.inconsistent(name), name)

    def soc_drop(self):
        return self._say("soc_drop")

    def power(self):
        return self._say("power")

    def rg(self):
        return self._say("rg")

    def mass_floor(self):
        return self._say("mass_floor")

    def soc_floor(self):
        return self._say("soc_floor")

    def named(self, label, key):
        return self._say(f"{label}|{key}")


class Never(Said):
    def _say(self, name):
        raise AssertionError("evidence is only needed for a missed number")


def _table(cfg, wide, front, witness=None):
    paper = PaperFacts.from_cfg(cfg, Problem.from_cfg(cfg))
    return verdicts.verdict_table(paper, wide, front, 1180.0, witness or Said()).set_index(
        "quantity")


def test_paper_numbers_pass_and_need_no_evidence(paper_cfg):
    wide, front = _numbers(paper_cfg)
    table = _table(paper_cfg, wide, front, Never())
    assert (table.verdict == "pass").all(), table[table.verdict != "pass"]


def test_each_miss_gets_its_own_verdict(paper_cfg):
    wide, front = _numbers(paper_cfg)
    wide.loc["optimum", "acceleration.v10_kmh"] += 1.5      # beyond +- 1: a plain fail
    wide["nedc.soc_drop"] = 0.044                            # evidence decides
    table = _table(paper_cfg, wide, front, Said(lambda name: name != "soc_drop"))
    assert table.loc["optimum V10 [km/h]", "verdict"] == "fail"
    assert table.loc["NEDC SoC drop, default", "verdict"] == "fail"
    assert table.loc["NEDC SoC drop, default", "reason"] == "soc_drop"
    assert (table.drop(index=["optimum V10 [km/h]", "NEDC SoC drop, default",
                              "NEDC repeats down to SoC 0.2, default"]).verdict == "pass").all()


def test_each_piece_of_evidence_is_computed_once_and_only_for_a_miss(paper_cfg):
    wide, front = _numbers(paper_cfg)
    wide["nedc.soc_drop"] = 0.044  # misses the drop and the number of repeats
    asked = []
    witness = Said()
    witness._say = lambda name: asked.append(name) or Evidence(True, name)
    table = _table(paper_cfg, wide, front, witness)
    assert asked == ["soc_drop"]
    assert (table.loc[["NEDC SoC drop, default", "NEDC repeats down to SoC 0.2, default"],
                      "verdict"] == "not reproducible").all()


def test_paper_facts_are_typed_and_checked(paper_cfg):
    facts = PaperFacts.from_cfg(paper_cfg, Problem.from_cfg(paper_cfg))
    assert facts.optimum.v10_kmh.value == 60.04 and facts.optimum.v10_kmh.tolerance == 1.0
    assert facts.nedc_soc.start - facts.nedc_soc.end == pytest.approx(0.13)
    assert facts.constraint_bands["acceleration.vmax_kmh"] == (115.0, 125.0)
    bad = paper_cfg.copy()
    bad.reproduction.paper.optimum.v10_kmh = [60.04]
    with pytest.raises(ConfigError, match=r"reproduction.paper.optimum.v10_kmh=\[60.04\]: "
                                          r"expected \[value, tolerance\]"):
        PaperFacts.from_cfg(bad, Problem.from_cfg(bad))


def test_light_packs_are_the_heaviest_under_the_floor(paper_cfg):
    problem = Problem.from_cfg(paper_cfg)
    kg = paper_cfg.cell.mass_kg
    packs = scans.light_packs(problem, kg, 146.8)
    assert [n_par for _, n_par in packs] == list(range(1, 11))
    assert (98, 3) in packs and (73, 4) in packs and (59, 5) in packs
    for ns, n_par in packs:
        assert ns * n_par * kg < 146.8
        assert ns == 100 or (ns + 1) * n_par * kg >= 146.8


def _front_rows(masses, socs, v10=55.1, vmax=115.0):
    return pd.DataFrame({"ns": [62] * len(masses), "np": [3] * len(masses),
                         "battery_mass_kg": masses, "max_speed.soc_end": socs,
                         "acceleration.v10_kmh": v10, "acceleration.vmax_kmh": vmax})


def _pairs(paper, light_v10, cmax=(130.0, 132.0, 134.0), imax=47.0):
    """A mass-floor scan table: the optimum at its paper numbers at each Cmax."""
    o = paper.optimum
    return pd.DataFrame({"cmax": list(cmax), "imax": imax, "v10": o.v10_kmh[0],
                         "vmax": o.vmax_kmh[0], "peak_kw": o.peak_power_kw[0],
                         "soc_end": o.soc_end[0], "light_v10": list(light_v10),
                         "light_pack": "98s3p, 145.8 kg, Emf 1, Rg 6.33",
                         "light_feasible": [int(55 <= v <= 65) for v in light_v10]})


def test_mass_floor_is_not_reproducible_when_light_packs_keep_up(paper_cfg):
    problem = Problem.from_cfg(paper_cfg)
    paper = PaperFacts.from_cfg(paper_cfg, problem)
    front = _front_rows([92.3, 150.8], [0.68, 0.73])
    # far from the optimum: a Cmax that excludes the light packs but loses the optimum's V10
    slow = _pairs(paper, [50.0], cmax=(110.0,)).assign(v10=49.4)
    pairs = pd.concat([slow, _pairs(paper, [61.0, 61.8, 62.5])], ignore_index=True)
    ev = evidence.mass_floor_evidence(pairs, front, problem, paper, 47.0)
    assert ev.inconsistent
    assert "Cmax <= 110 N.m, where the optimum's V10 is 49.4" in ev.reason
    assert "61.0-62.5 km/h" in ev.reason and "no value reproduces the floor" in ev.reason


@pytest.mark.parametrize("light", [50.0, float("nan")])  # nan: no light pack meets Vmax
def test_mass_floor_fails_when_a_value_would_reproduce_it(paper_cfg, light):
    problem = Problem.from_cfg(paper_cfg)
    paper = PaperFacts.from_cfg(paper_cfg, problem)
    pairs = _pairs(paper, [light, 61.8, 62.5], cmax=(128.0, 132.0, 134.0), imax=45.0)
    ev = evidence.mass_floor_evidence(pairs, _front_rows([92.3], [0.68]), problem, paper, 45.0)
    assert not ev.inconsistent and "Cmax = 128 N.m with 45 A per cell would do it" in ev.reason


def test_mass_floor_needs_the_optimum_kept_on_all_four_numbers(paper_cfg):
    problem = Problem.from_cfg(paper_cfg)
    paper = PaperFacts.from_cfg(paper_cfg, problem)
    pairs = _pairs(paper, [50.0, 61.8], cmax=(128.0, 132.0))
    pairs.loc[0, "peak_kw"] = paper.optimum.peak_power_kw[0] + 3.0  # beyond +- 2.5
    ev = evidence.mass_floor_evidence(pairs, _front_rows([92.3], [0.68]), problem, paper, 47.0)
    assert ev.inconsistent


def test_mass_floor_is_undecided_without_a_feasible_light_design(paper_cfg):
    problem = Problem.from_cfg(paper_cfg)
    paper = PaperFacts.from_cfg(paper_cfg, problem)
    pairs = _pairs(paper, [61.8, 66.0], cmax=(132.0, 134.0))  # 66: above c1, nothing shown
    ev = evidence.mass_floor_evidence(pairs, _front_rows([92.3], [0.68]), problem, paper, 47.0)
    assert not ev.inconsistent and "undecided" in ev.reason and "Cmax = 134 N.m" in ev.reason


@pytest.mark.parametrize("mass_inconsistent", [True, False])
def test_soc_floor_follows_the_mass_floor(paper_cfg, mass_inconsistent):
    paper = paper_cfg.reproduction.paper
    front = _front_rows([92.3, 120.0, 150.8, 198.4], [0.677, 0.70, 0.723, 0.746])
    ev = evidence.soc_floor_evidence(front, paper, Evidence(mass_inconsistent, "mass"))
    assert ev.inconsistent == mass_inconsistent
    assert "0.723-0.746" in ev.reason and "mass floor's consequence" in ev.reason


def test_soc_floor_fails_on_its_own_above_the_mass_floor(paper_cfg):
    paper = paper_cfg.reproduction.paper
    front = _front_rows([92.3, 150.8, 198.4], [0.677, 0.700, 0.746])
    ev = evidence.soc_floor_evidence(front, paper, Evidence(True, "mass"))
    assert not ev.inconsistent and "0.700-0.746" in ev.reason and "outside" in ev.reason


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rep")
    cfg = compose_cfg("+experiment=paper_reproduction", f"db.url=duckdb:///{tmp}/r.duckdb",
                      f"reproduction.out_root={tmp}", f"optimizer.checkpoint_dir={tmp}/ckpt",
                      "optimizer.pop_size=8", "optimizer.n_gen=2")
    store = Store(cfg.db.url)
    run_id = evpipe.paper.main(cfg, store)
    return store, run_id, tmp / run_id


@pytest.mark.slow
def test_report_is_written(report):
    _, _, out = report
    assert sorted(p.name for p in out.glob("fig*.png")) == [f"fig{n}.png" for n in range(14, 22)]
    table = pd.read_csv(out / "verdicts.csv")
    assert set(table.verdict) <= set(VERDICTS) and len(table) >= 20
    md = (out / "report.md").read_text()
    assert "![Fig. 15" in md
    counts = table.verdict.value_counts()
    assert ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS) + "." in md
    as_written = pd.read_csv(out / "verdicts.csv", dtype=str, keep_default_na=False)
    for row in as_written.itertuples():  # every verdict row is in the report's table
        assert f"| {row.quantity} | {row.paper} |" in md and f"| {row.verdict} |" in md


@pytest.mark.slow
def test_verdicts_follow_the_printed_numbers(report):
    table = pd.read_csv(report[2] / "verdicts.csv", keep_default_na=False)
    plain = table[table.tolerance.str.startswith("+- ") & ~table.tolerance.str.contains("end")]
    for row in plain.itertuples():
        diff = abs(float(row.evpipe) - float(row.paper))
        tol = float(row.tolerance[3:])
        if abs(diff - tol) > 0.01 * max(tol, 1e-3):  # leave out rounding-close cases
            assert (row.verdict == "pass") == (diff <= tol), row


@pytest.mark.slow
def test_inconsistent_numbers_carry_evpipe_evidence(report):
    table = pd.read_csv(report[2] / "verdicts.csv", keep_default_na=False).set_index("quantity")
    soc = table.loc["NEDC SoC drop, default"]
    assert soc.verdict == "not reproducible" and "kWh" in soc.reason and "250 s" in soc.reason
    missed = table[table.verdict != "pass"]
    assert (missed.reason.str.len() > 0).all()


@pytest.mark.slow
def test_runs_are_stored(report):
    store, run_id, _ = report
    assert store.run(run_id)["mode"] == "simulate"
    designs = store.designs(run_id)
    assert len(designs) == 4
    assert len(store.traces(int(designs.design_id.iloc[0]), "nedc")) > 1000
    assert store.latest_run(experiment="paper_reproduction", mode="optimize") is not None
