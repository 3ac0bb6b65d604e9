"""Optimisation: evaluator glue, repair, small studies in DuckDB, determinism, resume, ZDT front."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf
from pymoo.core.population import Population
from pymoo.indicators.hv import HV
from pymoo.problems import get_problem

import evpipe.optimize.study as study_module
from evpipe.db import Store
from evpipe.evaluate import Batch, Evaluator, unique_rows
from evpipe.optimize import main
from evpipe.optimize.algorithms import EVProblem, IntegerRepair, make_algorithm
from evpipe.optimize.study import (
    StudyState,
    load_checkpoint,
    run_generations,
    save_checkpoint,
    update_archive,
)
from evpipe.problem import INVALID_CV, Objective, Problem, Variable
from evpipe.progress import quiet
from evpipe.runinfo import run_record
from evpipe.sim.api import Simulation
from tests.conftest import CONF, compose_cfg, docs_page

SMALL = ("optimizer.pop_size=12", "optimizer.n_gen=5")
HERE = Path(__file__).parent


def _cfg(tmp_path, *overrides, db="study.duckdb"):
    return compose_cfg(
        "+experiment=nedc_pareto",
        f"db.url=duckdb:///{tmp_path / db}",
        f"optimizer.checkpoint_dir={tmp_path / 'checkpoints'}",
        *overrides,
    )


@pytest.fixture
def simulated(monkeypatch):
    """Counts the designs simulated (`evpipe.simulate` and the evaluator's backend both call a
    `Simulation`)."""
    counter = {"rows": 0, "calls": 0}
    real = Simulation.__call__

    def counting(sim, designs, traces=False, labels=None):
        counter["rows"] += len(designs)
        counter["calls"] += 1
        return real(sim, designs, traces, labels)

    monkeypatch.setattr(Simulation, "__call__", counting)
    return counter


def _pareto(store: Store, run_id: str) -> pd.DataFrame:
    """Pareto designs of a run: variables and the paper's objective metrics, sorted."""
    return store.read_sql(
        "SELECT d.ns, d.np, d.emf, d.rg, d.battery_mass_kg, m.metric, m.value "
        "FROM pareto p JOIN designs d ON d.design_id = p.design_id "
        "JOIN metrics m ON m.design_id = d.design_id "
        "WHERE p.run_id = :run_id AND m.scenario = 'max_speed' "
        "ORDER BY d.ns, d.np, d.emf, d.rg, m.metric",
        {"run_id": run_id},
    )


def _rows(store: Store, run_id: str) -> pd.DataFrame:
    """Every design of a run with its metrics, without ids and timestamps."""
    return store.read_sql(
        "SELECT d.generation, d.ns, d.np, d.emf, d.rg, d.status, d.feasible, "
        "d.constraint_violation, m.scenario, m.metric, m.value FROM designs d "
        "LEFT JOIN metrics m ON m.design_id = d.design_id WHERE d.run_id = :run_id "
        "ORDER BY d.design_id, m.scenario, m.metric",
        {"run_id": run_id},
    )


# --- evaluator ---------------------------------------------------------------------------------


def test_evaluator_reuses_cache_with_identical_results(tmp_path, simulated, caplog):
    cfg = _cfg(tmp_path)
    store = Store(cfg.db.url)
    run_id = store.start_run(**run_record(cfg))
    ev = Evaluator(cfg, store, run_id)
    X = pd.DataFrame(
        {
            "ns": [80, 80, 60, 80],
            "np": [5, 4, 3, 5],
            "emf": [1.0, 0.251, 0.5, 1.0],
            "rg": [6.0, 6.1, 8.0, 6.0],
        }
    )
    caplog.set_level(logging.DEBUG, logger="evpipe.evaluate")
    first = ev(X, generation=1)
    assert simulated["rows"] == 3  # the duplicate row is simulated once
    assert "1 of 4 designs are duplicates" in caplog.text
    second = ev(X, generation=2)
    assert simulated["rows"] == 3
    assert "reused 3 of 3 from cache" in caplog.text
    assert second["cached"].all() and not first["cached"].any()
    same = ["design_id", "cached"]
    pd.testing.assert_frame_equal(first.drop(columns=same), second.drop(columns=same))
    read_back = Evaluator(cfg, store, run_id)(X, generation=3)  # from the database, not memory
    pd.testing.assert_frame_equal(read_back.drop(columns=same), second.drop(columns=same))
    stored = store.designs(run_id)
    assert len(stored) == 12
    reused = first["design_id"].iloc[[0, 1, 2, 0]].tolist()
    assert stored["cached_from"].iloc[4:8].tolist() == reused
    pd.testing.assert_frame_equal(ev.stored(1), first)


def test_staged_batches_wait_for_flush_and_a_write_stores_them_first(tmp_path):
    cfg = _cfg(tmp_path)
    store = Store(cfg.db.url)
    run_id = store.start_run(**run_record(cfg))
    ev = Evaluator(cfg, store, run_id)
    X = pd.DataFrame({"ns": [80, 60], "np": [5, 3], "emf": [1.0, 0.5], "rg": [6.0, 8.0]})
    first = ev.write(ev.evaluate(X.iloc[:1]), generation=1)
    staged = ev.stage(ev.evaluate(X.iloc[1:]), generation=2)
    assert store.designs(run_id)["generation"].tolist() == [1]  # staged: not stored yet
    later = ev.write(ev.evaluate(X), generation=3)  # both reused, from memory
    stored = store.designs(run_id)
    assert stored["generation"].tolist() == [1, 2, 3, 3]
    ids = [*first["design_id"], *staged["design_id"], *later["design_id"]]
    assert stored["design_id"].tolist() == ids
    assert later["cached"].all()
    assert stored["cached_from"].iloc[2:].tolist() == ids[:2]


def test_cache_index_is_read_at_the_first_lookup_then_kept_in_memory(tmp_path, simulated):
    cfg = _cfg(tmp_path)
    store = Store(cfg.db.url)
    X = pd.DataFrame({"ns": [80], "np": [5], "emf": [1.0], "rg": [6.0]})
    Y = X.assign(np=4)
    ev = Evaluator(cfg, store, store.start_run(**run_record(cfg)))
    ev(X)
    other = Store(cfg.db.url)  # stands for another process sharing the database
    stored_y = Evaluator(cfg, other, other.start_run(**run_record(cfg)))(Y)
    again_y = ev(Y)  # stored after ev read the index: simulated again, with the same numbers
    assert not again_y["cached"].any() and simulated["rows"] == 3
    same = ["design_id", "cached"]
    pd.testing.assert_frame_equal(again_y.drop(columns=same), stored_y.drop(columns=same))
    assert ev(X)["cached"].all()  # its own designs are in the index
    later = Evaluator(cfg, store, store.start_run(**run_record(cfg)))
    assert later(pd.concat([X, Y]))["cached"].all() and simulated["rows"] == 3


def test_cache_index_matches_other_varied_parameters(tmp_path, simulated):
    cfg = _cfg(tmp_path)
    store = Store(cfg.db.url)
    variables = ["ns", "np", "emf", "rg", "vehicle.mass_kg"]
    X = pd.DataFrame({"ns": [80, 80], "np": [5, 5], "emf": [1.0, 1.0], "rg": [6.0, 6.0],
                      "vehicle.mass_kg": [1500.0, 1600.0]})
    Evaluator(cfg, store, store.start_run(**run_record(cfg)), variables=variables)(X.iloc[:1])
    later = Evaluator(cfg, store, store.start_run(**run_record(cfg)), variables=variables)
    assert later(X)["cached"].tolist() == [True, False] and simulated["rows"] == 2


@pytest.mark.slow
def test_study_holds_no_lock_while_simulating(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, *SMALL)
    env = dict(os.environ, PYTHONPATH=str(HERE))
    real, writers = Simulation.__call__, []

    def simulate_while_another_process_writes(sim, designs, traces=False, labels=None):
        if len(writers) < 2:  # would wait for the lock (and time out) if the study held it
            writers.append(subprocess.run(
                [sys.executable, str(HERE / "db_writer.py"), cfg.db.url, "other", "1", "3"],
                capture_output=True, text=True, env=env, timeout=60))
        return real(sim, designs, traces, labels)

    monkeypatch.setattr(Simulation, "__call__", simulate_while_another_process_writes)
    store = Store(cfg.db.url)
    run_id = main(cfg, store)
    assert [w.returncode for w in writers] == [0, 0], [w.stderr[-500:] for w in writers]
    counts = store.read_sql("SELECT run_id, count(*) AS n FROM designs GROUP BY run_id")
    assert sorted(counts["n"]) == [3, 3, 60]
    assert counts.set_index("run_id").loc[run_id, "n"] == 60


def test_evaluator_without_cache_simulates_again(tmp_path, simulated):
    cfg = _cfg(tmp_path, "db.cache=false")
    store = Store(cfg.db.url)
    ev = Evaluator(cfg, store, store.start_run(**run_record(cfg)))
    X = pd.DataFrame({"ns": [80], "np": [5], "emf": [1.0], "rg": [6.0]})
    ev(X)
    ev(X)
    assert simulated["rows"] == 2


def test_failed_design_is_stored_infeasible_and_read_back_alike(tmp_path):
    cfg = _cfg(tmp_path, "battery.soc_init=0.1")  # a 1s1p pack runs flat on NEDC
    store = Store(cfg.db.url)
    ev = Evaluator(cfg, store, store.start_run(**run_record(cfg)))
    X = pd.DataFrame({"ns": [1, 80], "np": [1, 5], "emf": [1.0, 1.0], "rg": [6.0, 6.0]})
    wide = ev(X)
    assert wide["status"].tolist() == ["failed", "ok"]
    assert "depleted" in wide["failure_reason"].iloc[0] and wide["failure_reason"].iloc[1] is None
    assert wide["feasible"].tolist() == [False, True]
    assert wide["constraint_violation"].iloc[0] == INVALID_CV
    stored = store.designs()
    assert stored["status"].tolist() == ["failed", "ok"] and not stored["feasible"].iloc[0]
    again = ev(X)
    assert again["cached"].all()
    pd.testing.assert_frame_equal(
        again.drop(columns=["design_id", "cached"]), wide.drop(columns=["design_id", "cached"])
    )


# --- pymoo machinery ---------------------------------------------------------------------------


def test_repair_keeps_integers_integral_and_inside_bounds(tmp_path):
    problem = Problem.from_cfg(_cfg(tmp_path))
    pymoo_problem = EVProblem(problem)
    rng = np.random.default_rng(0)
    X = rng.uniform(-20, 120, size=(200, 4))
    Y = IntegerRepair([0, 1]).do(pymoo_problem, Population.new("X", X)).get("X")
    assert np.all(Y[:, :2] == np.rint(Y[:, :2]))
    assert np.all(Y[:, :2] >= pymoo_problem.xl[:2]) and np.all(Y[:, :2] <= pymoo_problem.xu[:2])
    assert np.array_equal(Y[:, 2:], X[:, 2:])  # real variables untouched


def test_nsga2_reaches_95_percent_of_the_zdt1_front(tmp_path):
    zdt = get_problem("zdt1", n_var=10)
    variables = tuple(Variable(f"x{i}", f"x{i}", "real", 0.0, 1.0) for i in range(10))
    problem = Problem(variables, (Objective("zdt.f1", "min"), Objective("zdt.f2", "min")))
    ids = iter(range(1_000_000))

    class ZDTEvaluator:
        """Evaluates ZDT1 instead of simulating; `stage` numbers the rows like a store."""

        def evaluate(self, X):
            F = zdt.evaluate(X.to_numpy())
            wide = X.assign(status="ok", cached=False, feasible=True, constraint_violation=0.0,
                            **{"zdt.f1": F[:, 0], "zdt.f2": F[:, 1]})
            return Batch(wide, ["zdt.f1", "zdt.f2"])

        def stage(self, batch, generation):
            return batch.wide.assign(design_id=[next(ids) for _ in range(len(batch.wide))])

        staged = 0

        def flush(self):
            return {}

    class Generations:
        rows = []

        def session(self):
            return contextlib.nullcontext(self)

        def write_generations(self, run_id, rows):
            self.rows += rows

    opt = OmegaConf.load(CONF / "optimizer" / "nsga2.yaml")
    opt.merge_with({"seed": 1, "pop_size": 40, "n_gen": 60})
    algorithm, n_gen = make_algorithm(opt, problem)
    algorithm.setup(EVProblem(problem), termination=("n_gen", n_gen))
    state = StudyState("zdt", algorithm, n_gen)
    store = Generations()
    run_generations(state, problem, ZDTEvaluator(), store, "zdt", tmp_path / "zdt.pkl")
    hv = HV(ref_point=np.array([1.1, 1.1]))
    assert hv(problem.objectives(state.archive)) >= 0.95 * hv(zdt.pareto_front())
    assert len(store.rows) == 60 and state.n_evals == 40 * 60
    hvs = [r[4] for r in store.rows]
    assert all(b >= a for a, b in zip(hvs, hvs[1:], strict=False))  # archive HV never drops


def test_unique_rows_numbers_rows_in_first_occurrence_order():
    frame = pd.DataFrame({"ns": [3, 1, 3, 2, 1, 3], "emf": [0.5, 0.2, 0.5, 0.2, 0.2, 0.7]})
    first, codes = unique_rows(frame)
    assert first.tolist() == [0, 1, 3, 5]
    assert codes.tolist() == frame.groupby(["ns", "emf"], sort=False).ngroup().tolist()


def test_archive_keeps_first_evaluations_and_else_the_least_infeasible():
    problem = Problem((Variable("x", "x", "real", 0, 1),),
                      (Objective("f1", "min"), Objective("f2", "min")))

    def wide(ids, x, f1, f2, feasible, cv):
        return pd.DataFrame({"design_id": ids, "x": x, "status": "ok", "f1": f1, "f2": f2,
                             "feasible": feasible, "constraint_violation": cv})

    first = wide([1, 2, 3], [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [3.0, 2.0, 3.0],
                 [True, True, False], [0.0, 0.0, 1.0])
    archive = update_archive(None, first, problem)
    assert archive["design_id"].tolist() == [1, 2]
    again = wide([4, 5], [0.2, 0.4], [0.5, 0.5], [0.5, 2.5], [True, True], [0.0, 0.0])
    assert update_archive(archive, again, problem)["design_id"].tolist() == [2, 5]  # 4 repeats 2
    none = wide([6, 7, 8], [0.1, 0.2, 0.3], [1.0] * 3, [1.0] * 3, [False] * 3, [2.0, 1.0, 1.0])
    assert update_archive(None, none, problem)["design_id"].tolist() == [7]


def test_checkpoint_falls_back_to_dill_for_what_pickle_cannot(tmp_path):
    save_checkpoint(StudyState("f", algorithm=lambda: 42, n_gen=1), tmp_path / "c.pkl")
    assert load_checkpoint(tmp_path / "c.pkl").algorithm() == 42


def test_progress_bar_is_quiet_in_ci(monkeypatch):
    monkeypatch.setenv("CI", "1")
    assert quiet()


# --- studies in DuckDB -------------------------------------------------------------------------


def test_small_study_stores_every_evaluation_and_feasible_pareto(tmp_path, capsys, caplog):
    cfg = _cfg(tmp_path, "optimizer.pop_size=20", "optimizer.n_gen=10")
    store = Store(cfg.db.url)
    caplog.set_level(logging.DEBUG, logger="evpipe.optimize")
    run_id = main(cfg, store)
    assert store.run(run_id)["status"] == "finished"
    gens = store.read_sql(
        "SELECT * FROM generations WHERE run_id = :r ORDER BY generation", {"r": run_id}
    )
    designs = store.designs(run_id)
    assert gens["generation"].tolist() == list(range(1, 11))
    assert len(designs) == gens["n_evals"].sum() <= 20 * 10
    short = gens[gens["n_evals"] < 20]["generation"].tolist()
    assert short == [g for g in range(1, 11) if f"generation {g}: " in caplog.text]
    assert designs.groupby("generation").size().tolist() == gens["n_evals"].tolist()
    problem = Problem.from_cfg(cfg)
    pareto = store.read_sql("SELECT design_id FROM pareto WHERE run_id = :r", {"r": run_id})
    wide = store.metrics(run_id, wide=True).merge(designs, on="design_id")
    front = wide[wide["design_id"].isin(pareto["design_id"])]
    assert len(front) > 0 and front["feasible"].all()
    for c in problem.constraint_specs:
        values = front[c.key]
        assert ((c.low is None or values >= c.low) & (c.high is None or values <= c.high)).all()
    out = capsys.readouterr().out
    assert "Pareto set" in out and f"number of solutions      {len(front)}" in out


class Stop(KeyboardInterrupt):
    """Raised by a test hook to stop a study."""


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted small study: (its rows, its Pareto set)."""
    tmp_path = tmp_path_factory.mktemp("reference")
    cfg = _cfg(tmp_path, *SMALL)
    store = Store(cfg.db.url)
    run_id = main(cfg, store)
    return _rows(store, run_id), _pareto(store, run_id)


def test_same_seed_gives_identical_rows(tmp_path, reference):
    cfg = _cfg(tmp_path, *SMALL, db="a.duckdb")
    store = Store(cfg.db.url)
    pd.testing.assert_frame_equal(_rows(store, main(cfg, store)), reference[0])
    cfg = _cfg(tmp_path, *SMALL, "seed=1", db="b.duckdb")
    store = Store(cfg.db.url)
    assert not _rows(store, main(cfg, store)).equals(reference[0])


def test_generations_stored_together_follow_ids_another_process_took(tmp_path, monkeypatch,
                                                                     reference):
    """Staged generations expect the next design_ids; when another writer takes them first,
    the flush renumbers the staged rows, their reuse links and the Pareto set."""
    monkeypatch.setattr(study_module, "FLUSH_S", 1e9)  # one flush, at the end
    cfg = _cfg(tmp_path, *SMALL, "optimizer.checkpoint_every=100")
    store = Store(cfg.db.url)
    flushes = []
    real = Evaluator.flush

    def recording(self):
        moved = real(self)
        flushes.append(moved)
        return moved

    monkeypatch.setattr(Evaluator, "flush", recording)

    def other_writer(generation):
        if generation == 2:  # generations 2.. are staged: another process writes meanwhile
            other = Store(cfg.db.url)
            Evaluator(cfg, other, other.start_run(**run_record(cfg)))(
                pd.DataFrame({"ns": [80], "np": [5], "emf": [1.0], "rg": [6.0]}))

    run_id = main(cfg, store, callback=other_writer)
    assert flushes[-1]  # the staged rows were renumbered
    pd.testing.assert_frame_equal(_rows(store, run_id), reference[0])
    pd.testing.assert_frame_equal(_pareto(store, run_id), reference[1])
    designs = store.designs(run_id)
    links = designs["cached_from"].dropna().astype(int)
    assert links.isin(store.designs()["design_id"]).all()
    assert set(store.pareto_ids(run_id)) <= set(designs["design_id"])


def _stop_at(k):
    def callback(generation):
        if generation == k:
            raise Stop

    return callback


def test_resume_after_interrupt_gives_the_same_pareto_set(tmp_path, simulated, reference):
    cfg = _cfg(tmp_path, *SMALL)
    store = Store(cfg.db.url)
    with pytest.raises(Stop):
        main(cfg, store, callback=_stop_at(2))
    run_id = store.latest_run()
    assert store.run(run_id)["status"] == "interrupted"
    simulated["rows"] = 0
    assert main(_cfg(tmp_path, *SMALL, f"resume={run_id}"), store) == run_id
    assert store.run(run_id)["status"] == "finished"
    designs = store.designs(run_id)
    assert designs.groupby("generation").size().to_dict() == {g: 12 for g in range(1, 6)}
    assert simulated["rows"] <= 3 * 12  # generations 1-2 are not evaluated again
    pd.testing.assert_frame_equal(_pareto(store, run_id), reference[1])


def test_resume_after_stop_between_store_and_checkpoint(tmp_path, monkeypatch, reference):
    cfg = _cfg(tmp_path, *SMALL, "optimizer.checkpoint_every=1")
    store = Store(cfg.db.url)
    real = study_module.save_checkpoint

    def stop_before_checkpoint_3(state, path):
        if state.generation == 3:
            raise Stop
        real(state, path)

    monkeypatch.setattr(study_module, "save_checkpoint", stop_before_checkpoint_3)
    with pytest.raises(Stop):
        main(cfg, store)
    monkeypatch.setattr(study_module, "save_checkpoint", real)
    run_id = store.latest_run()
    main(_cfg(tmp_path, *SMALL, "resume=latest"), store)
    designs = store.designs(run_id)
    assert designs.groupby("generation").size().to_dict() == {g: 12 for g in range(1, 6)}
    gens = store.read_sql("SELECT generation FROM generations WHERE run_id = :r", {"r": run_id})
    assert sorted(gens["generation"]) == [1, 2, 3, 4, 5]
    pd.testing.assert_frame_equal(_pareto(store, run_id), reference[1])


def test_checkpoints_at_the_start_and_every_checkpoint_every_generations(tmp_path, monkeypatch):
    saved = []
    real = study_module.save_checkpoint

    def recording(state, path):
        saved.append(state.generation)
        real(state, path)

    monkeypatch.setattr(study_module, "save_checkpoint", recording)
    cfg = _cfg(tmp_path, *SMALL, "optimizer.checkpoint_every=2")
    main(cfg, Store(cfg.db.url))
    assert saved == [0, 2, 4]


def test_resume_replays_the_generations_after_the_checkpoint(tmp_path, simulated, reference,
                                                             caplog):
    cfg = _cfg(tmp_path, *SMALL, "optimizer.checkpoint_every=2")
    store = Store(cfg.db.url)
    with pytest.raises(Stop):
        main(cfg, store, callback=_stop_at(3))  # the last checkpoint is that of generation 2
    run_id = store.latest_run()
    simulated["rows"] = 0
    with caplog.at_level(logging.INFO, logger="evpipe.optimize"):
        main(_cfg(tmp_path, *SMALL, "resume=latest", "optimizer.checkpoint_every=1"), store)
    assert "generation 3 read back from the database" in caplog.text
    assert simulated["rows"] <= 2 * 12  # only generations 4-5 are simulated
    gens = store.read_sql("SELECT generation FROM generations WHERE run_id = :r", {"r": run_id})
    assert sorted(gens["generation"]) == [1, 2, 3, 4, 5]
    pd.testing.assert_frame_equal(_rows(store, run_id), reference[0])
    pd.testing.assert_frame_equal(_pareto(store, run_id), reference[1])


def test_resume_refuses_a_changed_study_and_a_finished_run(tmp_path):
    cfg = _cfg(tmp_path, *SMALL)
    store = Store(cfg.db.url)
    with pytest.raises(Stop):
        main(cfg, store, callback=_stop_at(1))
    run_id = store.latest_run()
    with pytest.raises(ValueError, match="differ from the interrupted run"):
        main(_cfg(tmp_path, *SMALL, f"resume={run_id}", "optimizer.mutation.eta=5"), store)
    main(_cfg(tmp_path, *SMALL, f"resume={run_id}"), store)
    with pytest.raises(ValueError, match="already finished"):
        main(_cfg(tmp_path, *SMALL, "resume=latest"), store)
    live = store.start_run(**run_record(cfg))  # this process is alive: the run is running
    with pytest.raises(ValueError, match="still running"):
        main(_cfg(tmp_path, *SMALL, f"resume={live}"), store)


def test_infeasible_only_study_reports_the_least_infeasible_design(tmp_path, capsys):
    cfg = _cfg(tmp_path, "optimizer.pop_size=8", "optimizer.n_gen=2")
    cfg.problem.constraints[2].max = 0.1  # lighter than one cell: nothing can be feasible
    store = Store(cfg.db.url)
    run_id = main(cfg, store)
    pareto = store.read_sql(
        "SELECT d.feasible, d.constraint_violation FROM pareto p JOIN designs d "
        "ON d.design_id = p.design_id WHERE p.run_id = :r",
        {"r": run_id},
    )
    designs = store.designs(run_id)
    assert len(pareto) == 1 and not pareto["feasible"].iloc[0]
    assert pareto["constraint_violation"].iloc[0] == designs["constraint_violation"].min()
    assert "No feasible design" in capsys.readouterr().out


def test_error_marks_the_run_failed(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path, *SMALL)
    store = Store(cfg.db.url)

    def broken(sim, designs, traces=False, labels=None):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(Simulation, "__call__", broken)
    with pytest.raises(RuntimeError, match="solver exploded"):
        main(cfg, store)
    assert store.run(store.latest_run())["status"] == "failed"


def test_random_search_samples_pop_size_designs_per_generation(tmp_path):
    cfg = _cfg(tmp_path, "optimizer=random", "optimizer.pop_size=8", "optimizer.n_gen=3")
    store = Store(cfg.db.url)
    designs = store.designs(main(cfg, store))
    assert designs.groupby("generation").size().tolist() == [8, 8, 8]
    assert (designs["ns"] == designs["ns"].round()).all()


@pytest.mark.parametrize("optimizer", ["optimizer=nsga3 optimizer.pop_size=4", "optimizer=ctaea"])
def test_reference_direction_algorithms_run_a_study(tmp_path, optimizer):
    cfg = _cfg(tmp_path, *optimizer.split(), "optimizer.n_partitions=2", "optimizer.n_gen=2")
    store = Store(cfg.db.url)
    designs = store.designs(main(cfg, store))
    assert designs.groupby("generation").size().tolist() == [10, 10]  # C(5, 3) directions


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("optimizer.n_gen=0", r"optimizer.n_gen=0: must be an integer in \[1, 1000000\]"),
        ("optimizer.checkpoint_every=0", "optimizer.checkpoint_every=0: must be an integer"),
        ("optimizer=nsga3 optimizer.n_partitions=60", "39711 reference directions for 4"),
        ("optimizer.kind=moead", "optimizer.kind: unknown 'moead'"),
        ("evaluator.kind=cluster", "evaluator.kind: unknown 'cluster'"),
    ],
)
def test_bad_optimizer_settings_fail_before_a_run_is_recorded(tmp_path, override, message):
    cfg = _cfg(tmp_path, *SMALL, *override.split())
    store = Store(cfg.db.url)
    with pytest.raises(ValueError, match=message):
        main(cfg, store)
    assert store.latest_run() is None


def test_grid_evaluates_the_full_factorial(tmp_path):
    cfg = _cfg(
        tmp_path,
        "optimizer=grid",
        "optimizer.batch_size=10",
        "optimizer.levels={ns: 3, np: 2, emf: 2, rg: 2}",
    )
    cfg.problem.variables[0].merge_with({"low": 70, "high": 72})
    store = Store(cfg.db.url)
    run_id = main(cfg, store)
    designs = store.designs(run_id)
    assert len(designs) == 3 * 2 * 2 * 2
    assert len(designs.drop_duplicates(["ns", "np", "emf", "rg"])) == len(designs)
    assert sorted(designs["ns"].unique()) == [70, 71, 72]
    assert designs["generation"].max() == 3


# --- pymoo's own minimize ----------------------------------------------------------------------


def test_evproblem_runs_under_pymoos_minimize_as_documented(capsys):
    page = docs_page("optimisation")
    section = page[page.index("### EVProblem under pymoo's own `minimize`"):]
    scope: dict = {}
    exec(re.search(r"```python\n(.*?)```", section, re.S)[1], scope)  # the example as written
    cfg, problem, res = scope["cfg"], scope["problem"], scope["res"]
    last = problem.last.wide

    assert res.X.shape[1] == 4 and np.array_equal(res.X[:, :2], np.rint(res.X[:, :2]))
    battery_kg = res.X[:, 0] * res.X[:, 1] * cfg.cell.mass_kg  # objective 1: battery mass
    np.testing.assert_allclose(res.F[:, 0], battery_kg)
    np.testing.assert_allclose(res.F[:, 3], res.X[:, 3])  # objective 4: the gear ratio
    assert (res.CV[:, 0] <= 0).all()  # the non-dominated set meets every constraint
    assert len(last) == 20 and {"max_speed.soc_end", "acceleration.v10_kmh"} <= set(last.columns)
    np.testing.assert_allclose(last["battery_mass_kg"], last.ns * last.np * cfg.cell.mass_kg)
    assert "design_id" not in last.columns and not last["cached"].any()


def test_a_study_shows_one_progress_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("evpipe.progress.quiet", lambda: False)  # as on a terminal
    cfg = _cfg(tmp_path, "optimizer.pop_size=6", "optimizer.n_gen=3")
    store = Store(cfg.db.url)
    run_id = main(cfg, store)
    err = capsys.readouterr().err
    final = err.replace("\r", "\n").strip().splitlines()[-1]
    found = re.fullmatch(rf"{run_id} 3/3 gen \[.*\], evals (\d+) \(\d+/s\), feasible (\d+), "
                         r"hv (-|[\d.e+-]+)", final.strip())
    assert found, final
    designs = store.designs(run_id)
    assert int(found[1]) == len(designs) and int(found[2]) == int(designs["feasible"].sum())
    assert err.count(f"{run_id} 0/3 gen") <= 1  # one line, redrawn in place
