"""The application layer: one error base, one run lifecycle in every mode, registries."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from evpipe import app, errors
from evpipe.backends import BACKENDS
from evpipe.contract import MODES
from evpipe.db import Store
from evpipe.decision.rules import KINDS
from evpipe.optimize.algorithms import ALGORITHMS
from evpipe.registry import Registry
from evpipe.sim.api import Simulation
from tests.conftest import ROOT, compose_cfg, small_study

EXPERIMENTS = {"simulate": "paper_default", "optimize": "nedc_pareto",
               "calibrate": "paper_calibration", "reproduce": "paper_reproduction",
               "sensitivity": "paper_sensitivity"}


def test_every_user_facing_error_derives_from_the_base():
    kinds = [getattr(errors, n) for n in dir(errors) if n.endswith(("Error", "Busy"))]
    assert len(kinds) >= 7
    assert all(issubclass(k, errors.EvpipeError) for k in kinds)
    from evpipe.components.base import ConfigError
    from evpipe.db import ReadOnlyError, SchemaError, StoreBusy, StoreError
    from evpipe.decision import DecisionError
    from evpipe.scenarios.cycles import CycleError

    assert ConfigError is errors.ConfigError and DecisionError is errors.DecisionError
    assert CycleError is errors.CycleError and StoreError is errors.StoreError
    assert {ReadOnlyError, SchemaError, StoreBusy} <= set(kinds)


def test_a_registry_error_lists_the_registered_names():
    reg = Registry("thing.kind")
    reg.register("a", 1)

    @reg.register("b")
    def b():
        return 2

    assert reg.lookup("b") is b and list(reg) == ["a", "b"]
    with pytest.raises(errors.ConfigError, match=r"^thing.kind: unknown 'c'; allowed: a, b$"):
        reg.lookup("c")
    with pytest.raises(ValueError, match="registered already"):
        reg.register("a", 3)


def test_a_lazy_entry_is_imported_on_first_lookup():
    reg = Registry("x")
    reg.register("join", "os.path:join")
    assert reg.lookup("join") is os.path.join


@pytest.mark.parametrize("registry, names", [
    (ALGORITHMS, {"nsga2", "nsga3", "ctaea", "random", "grid", "lhs", "sobol"}),
    (KINDS, {"extreme", "knee", "weighted_sum", "topsis", "lexicographic"}),
    (BACKENDS, {"serial", "dask"}),
    (app.RUNNERS, set(MODES)),
])
def test_each_concept_has_one_registry_of_its_kinds(registry, names):
    assert set(registry) == names


def test_an_unknown_mode_lists_the_modes():
    cfg = compose_cfg("mode=walk")
    with pytest.raises(errors.ConfigError, match="mode: unknown 'walk'; allowed: simulate, "):
        app.run(cfg)


def _cfg(tmp_path, mode):
    out = [f"reproduction.out_root={tmp_path}"] if mode == "reproduce" else []
    return compose_cfg(f"+experiment={EXPERIMENTS[mode]}", f"db.url=duckdb:///{tmp_path}/r.duckdb",
                       f"optimizer.checkpoint_dir={tmp_path}/ckpt", *out)


@pytest.mark.parametrize("mode", list(EXPERIMENTS))
@pytest.mark.parametrize("raised, status", [(KeyboardInterrupt, "interrupted"),
                                            (RuntimeError, "failed")])
def test_every_mode_stores_how_its_run_ended_and_says_so(tmp_path, monkeypatch, caplog, mode,
                                                         raised, status):
    def stop(*args, **kwargs):
        raise raised("stopped in the first simulation")

    monkeypatch.setattr(Simulation, "__call__", stop)  # evpipe.simulate and the evaluator's
    cfg = _cfg(tmp_path, mode)
    with caplog.at_level(logging.WARNING, logger="evpipe.runinfo"), pytest.raises(raised):
        app.run(cfg)
    store = Store(cfg.db.url)
    run_id = store.latest_run()
    run = store.run(run_id)
    assert run["status"] == status and run["finished_at"] is not None
    assert f"run {run_id} ({run['mode']}) stored as '{status}'" in caplog.text


@pytest.mark.slow
def test_ctrl_c_on_the_command_line_exits_130_with_the_stored_status(tmp_path):
    db = tmp_path / "r.duckdb"
    proc = subprocess.Popen(
        [sys.executable, "-m", "evpipe", "+experiment=nedc_pareto", "optimizer.n_gen=100000",
         "optimizer.pop_size=4", f"db.url=duckdb:///{db}", "report=false",
         f"optimizer.checkpoint_dir={tmp_path}/ckpt", f"hydra.run.dir={tmp_path}/run"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as a shell starts it
    deadline = time.monotonic() + 240
    while not list(tmp_path.glob("ckpt/*.pkl")) and time.monotonic() < deadline:
        time.sleep(0.2)  # the checkpoint exists once the run is recorded
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    store = Store(f"duckdb:///{db}", read_only=True)
    run_id = store.latest_run()
    assert store.run(run_id)["status"] == "interrupted"
    assert f"run {run_id} (optimize) stored as 'interrupted'; continue it with resume={run_id}" in (
        out + err)
    assert err.strip().endswith("evpipe: interrupted")


@pytest.mark.slow
def test_bad_input_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "evpipe", "optimizer.kind=moead", "mode=optimize",
         f"db.url=duckdb:///{tmp_path}/r.duckdb", f"hydra.run.dir={tmp_path}/run"],
        cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
        text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["evpipe: error: optimizer.kind: unknown 'moead'; "
                                                "allowed: nsga2, nsga3, ctaea, random, grid, lhs, "
                                                "sobol"]


def test_a_study_writes_the_contract_csvs_of_every_evaluated_design(tmp_path):
    _, store, run_id = small_study("nedc_pareto", tmp_path)
    designs = pd.read_csv(tmp_path / "designs.csv")
    stored = store.designs(run_id)
    assert designs.columns.tolist() == ["design_id", "label", "ns", "np", "emf", "rg",
                                        "battery_mass_kg", "status", "failure_reason"]
    assert designs["design_id"].tolist() == stored["design_id"].tolist()
    assert designs["label"].tolist() == [f"g{g}-{k}" for g in (1, 2) for k in range(6)]
    np.testing.assert_array_equal(designs["emf"], stored["emf"])
    metrics = pd.read_csv(tmp_path / "metrics.csv").dropna(subset=["value"])
    key = ["design_id", "scenario", "metric"]
    pd.testing.assert_frame_equal(metrics.sort_values(key).reset_index(drop=True),
                                  store.metrics(run_id).sort_values(key).reset_index(drop=True),
                                  check_dtype=False)


def test_ctrl_c_inside_compiled_code_is_held_until_the_chunk_ends():
    from evpipe.runinfo import deferred_interrupt

    done = []
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with pytest.raises(KeyboardInterrupt):
            with deferred_interrupt():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                done.append("the block ran to its end")
        assert done and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a process that ignores Ctrl-C
        with deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
