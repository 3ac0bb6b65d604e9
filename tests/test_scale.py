"""Scaling out: Hydra multirun launchers into one store, the dask evaluator, PostgreSQL.

Multiruns are real `python -m evpipe -m ...` subprocesses (few: each costs seconds to start).
PostgreSQL tests use 127.0.0.1:5432 database `test` when reachable, in a fresh schema per test
run (search_path in the URL) that is dropped afterwards; otherwise they are skipped with the
reason.
"""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evpipe import optimize
from evpipe.backends import make_backend, serial_backend
from evpipe.db import Store
from evpipe.distributed import DaskBackend
from evpipe.errors import ConfigError
from evpipe.evaluate import Evaluator
from evpipe.report import write_report
from evpipe.report.__main__ import main as report_main
from tests.conftest import compose_cfg, needs_extra, postgres_schema

pytestmark = pytest.mark.slow  # every test here starts processes or a cluster

TINY = ["+experiment=nedc_pareto", "optimizer.pop_size=8", "optimizer.n_gen=2"]
# bounds around the paper's Pareto set, so that even tiny studies find feasible designs
NARROW = ("problem.variables=[{name: ns, type: int, low: 45, high: 65}, "
          "{name: np, type: int, low: 3, high: 6}, {name: emf, type: real, low: 0.6, high: 1.0}, "
          "{name: rg, type: real, low: 5.6, high: 6.3}]")
# metric rows every ok design has: 9 of the cycle, 3 of max_speed, 2 of acceleration (plus
# t_0_100_s, which is NaN, so not stored, for a car that never reaches 100 km/h)
METRICS_PER_DESIGN = {"nedc": 9 + 3 + 2, "wltc3b": 9 + 3 + 2}
FIXTURE_WORKERS: set[int] = set()  # pids of the module's shared cluster, not a test's own
needs_dask = needs_extra("dask", "distributed")
needs_joblib = needs_extra("joblib", "hydra_plugins.hydra_joblib_launcher")
needs_submitit = needs_extra("slurm", "hydra_plugins.hydra_submitit_launcher")


def multirun(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    """`python -m evpipe -m ...` from tmp_path (checkpoints and reports stay there)."""
    args = [sys.executable, "-m", "evpipe", "-m", *overrides,
            f"optimizer.checkpoint_dir={tmp_path / 'ck'}", f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    done = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def landed(store: Store) -> pd.DataFrame:
    """Per run: sweep fields, designs stored, evaluations the generations recorded, and the
    least and most metric rows (other than t_0_100_s) of an ok design."""
    runs = store.read_sql(
        "SELECT r.run_id, r.status, r.overrides, r.sweep_dir, r.job_num, r.output_dir, "
        "(SELECT COUNT(*) FROM designs d WHERE d.run_id = r.run_id) AS designs, "
        "(SELECT SUM(g.n_evals) FROM generations g WHERE g.run_id = r.run_id) AS evaluated "
        "FROM runs r ORDER BY r.job_num, r.started_at"
    )
    per_design = store.read_sql(
        "SELECT d.run_id, COUNT(m.metric) AS n FROM designs d LEFT JOIN metrics m "
        "ON m.design_id = d.design_id AND m.metric <> 't_0_100_s' "
        "WHERE d.status = 'ok' GROUP BY d.run_id, d.design_id"
    )
    counts = per_design.groupby("run_id")["n"].agg(min_metrics="min", max_metrics="max")
    return runs.merge(counts, left_on="run_id", right_index=True, how="left")


def swept_value(overrides: str, key: str, default: str | None = None) -> str | None:
    """The value of `key` in a run's recorded overrides (JSON list of `key=value`)."""
    found = [o.split("=", 1)[1] for o in json.loads(overrides) if o.startswith(key + "=")]
    return found[0] if found else default


def assert_every_job_landed(runs: pd.DataFrame, sweep: Path, n_jobs: int, pop_x_gen: int):
    assert len(runs) == n_jobs
    assert sorted(runs["job_num"]) == list(range(n_jobs))
    assert set(runs["status"]) == {"finished"}
    assert set(runs["sweep_dir"]) == {str(sweep.resolve())}
    assert (runs["designs"] == pop_x_gen).all()
    assert (runs["designs"] == runs["evaluated"].astype(int)).all()  # 0 rows lost
    for overrides, lo, hi in zip(runs["overrides"], runs["min_metrics"], runs["max_metrics"],
                                 strict=True):
        scenario = swept_value(overrides, "scenario", "nedc")
        assert int(lo) == int(hi) == METRICS_PER_DESIGN[scenario]


# --- Hydra launchers ------------------------------------------------------------------------
@needs_joblib
def test_joblib_sweep_lands_every_job_in_one_duckdb(tmp_path):
    db = tmp_path / "x.duckdb"
    multirun(tmp_path, *TINY, "scenario=nedc,wltc3b", "vehicle.mass_kg=1400,1700",
             f"db.url=duckdb:///{db}", "report=false", "hydra/launcher=joblib",
             "hydra.launcher.n_jobs=2")
    with Store(str(db), read_only=True) as store:
        runs = landed(store)
    assert_every_job_landed(runs, tmp_path / "sweep", 4, 16)
    combos = {(swept_value(o, "scenario"), swept_value(o, "vehicle.mass_kg"))
              for o in runs["overrides"]}
    assert combos == {(s, m) for s in ("nedc", "wltc3b") for m in ("1400", "1700")}
    assert len(set(runs["output_dir"])) == 4


def test_basic_launcher_sweep_and_sweep_report(tmp_path, capsys):
    db = tmp_path / "b.duckdb"
    multirun(tmp_path, *TINY, NARROW, "seed=0,1", f"db.url=duckdb:///{db}", "report=false")
    out = tmp_path / "reports"
    assert report_main(["sweep=latest", f"db={db}", f"out={out}"]) == 0
    index = Path(capsys.readouterr().out.strip().splitlines()[-1])
    with Store(str(db), read_only=True) as store:
        runs = landed(store)
        picks = store.read_sql("SELECT run_id, rule FROM selections WHERE rank = 1")
    assert_every_job_landed(runs, tmp_path / "sweep", 2, 16)
    assert set(picks["run_id"]) == set(runs["run_id"])  # select=auto picked in every job
    text = (index.parent / "report.md").read_text()
    assert index.exists() and (index.parent / "fronts.png").exists()
    for run_id in runs["run_id"]:
        assert run_id in text
    assert "| job | job_num | seed | run_id |" in text  # the swept override is a column
    assert "job 0 | job 1" in text  # one ranges column per job
    assert text.count("min_battery_mass |") == 2  # that rule's pick in both jobs


def test_report_sweep_argument_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as refused:
        report_main(["run=latest", "sweep=latest"])
    assert refused.value.code == 2 and "one of run=" in capsys.readouterr().err
    db = tmp_path / "empty.duckdb"
    Store(str(db)).close()
    assert report_main(["sweep=latest", f"db={db}"]) == 2
    assert "no multirun sweep" in capsys.readouterr().err
    assert report_main([f"sweep={tmp_path}", f"db={db}"]) == 2
    assert "no runs recorded with sweep_dir" in capsys.readouterr().err


@needs_submitit
def test_submitit_local_job_lands(tmp_path):
    db = tmp_path / "s.duckdb"
    multirun(tmp_path, *TINY, f"db.url=duckdb:///{db}", "report=false",
             "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5")
    with Store(str(db), read_only=True) as store:
        runs = landed(store)
    assert_every_job_landed(runs, tmp_path / "sweep", 1, 16)
    assert runs["output_dir"].iloc[0] == str(tmp_path / "sweep" / "0")
    assert "hydra/launcher=submitit_local" not in runs["overrides"].iloc[0]  # hydra's own
    assert "report=False" in json.loads(runs["overrides"].iloc[0])


# --- dask evaluator -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dask_address():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster:
        FIXTURE_WORKERS.update(p.pid for p in _dask_children())
        yield cluster.scheduler_address


def designs_mix() -> pd.DataFrame:
    """Random designs, then a duplicated 1s1p pack (which fails when started nearly flat)."""
    rng = np.random.default_rng(7)
    X = pd.DataFrame({"ns": rng.integers(1, 101, 13), "np": rng.integers(1, 11, 13),
                      "emf": rng.uniform(0.1, 2.0, 13), "rg": rng.uniform(1.0, 12.0, 13)})
    extremes = pd.DataFrame({"ns": [1, 60, 1], "np": [1, 5, 1], "emf": [2.0, 0.8, 2.0],
                             "rg": [12.0, 6.0, 12.0]})
    return pd.concat([X, extremes], ignore_index=True)


@needs_dask
def test_dask_backend_bit_identical_to_serial(dask_address):
    cfg = compose_cfg(*TINY, "evaluator=dask", f"evaluator.address={dask_address}",
                      "evaluator.chunk_size=5", "battery.soc_init=0.1")  # small packs run flat
    X = designs_mix()
    want_status, want_metrics = serial_backend(cfg)(X)
    backend = make_backend(cfg)
    try:
        status, metrics = backend(X)
    finally:
        backend.close()
    assert isinstance(backend, DaskBackend)
    assert (want_status["status"] == "failed").any() and (want_status["status"] == "ok").any()
    pd.testing.assert_frame_equal(status, want_status, check_exact=True)
    pd.testing.assert_frame_equal(metrics, want_metrics, check_exact=True)


@needs_dask
def test_dask_worker_with_another_model_is_refused(dask_address):
    from distributed import Client

    def patch(on: bool):
        import evpipe
        import evpipe.distributed as d

        d._worker_configs.clear()
        if on:
            evpipe._real_model_hash = evpipe.model_hash
            evpipe.model_hash = lambda cfg, variables=(): "0000000000000000"
        else:
            evpipe.model_hash = evpipe.__dict__.pop("_real_model_hash", evpipe.model_hash)

    cfg = compose_cfg(*TINY, "evaluator=dask", f"evaluator.address={dask_address}")
    with Client(dask_address) as client:
        client.run(patch, True)
        try:
            with pytest.raises(ConfigError, match="^evaluator=dask: a worker simulates another"):
                DaskBackend(cfg)(designs_mix().head(4))
        finally:
            client.run(patch, False)


@needs_dask
def test_dask_bad_config_is_one_line_error():
    with pytest.raises(ConfigError, match=r"^evaluator.n_workers=0: must be an integer in \[1, "):
        make_backend(compose_cfg("evaluator=dask", "evaluator.n_workers=0"))
    backend = make_backend(compose_cfg("evaluator=dask", "evaluator.address=tcp://127.0.0.1:9",
                                       "evaluator.timeout_s=1"))
    with pytest.raises(ConfigError, match=r"^evaluator.address=tcp://127.0.0.1:9: no Dask"):
        backend(designs_mix().head(2))


def _dask_children() -> list:
    """Dask worker processes of this process, except those of the shared fixture cluster."""
    return [p for p in multiprocessing.active_children()
            if "Dask" in p.name and p.pid not in FIXTURE_WORKERS]


@needs_dask
def test_dask_study_on_local_cluster_matches_serial(tmp_path):
    """A whole study with evaluator=dask on its own 2-worker LocalCluster stores the same rows
    as the serial evaluator, and the cluster is gone when the study returns."""
    stored = {}
    for kind, extra in (("serial", []), ("dask", ["evaluator.n_workers=2"])):
        cfg = compose_cfg(*TINY, "optimizer.pop_size=12", f"evaluator={kind}", *extra,
                          f"db.url=duckdb:///{tmp_path / kind}.duckdb",
                          f"optimizer.checkpoint_dir={tmp_path / 'ck'}", "report=false")
        with Store.from_config(cfg.db) as store:
            run_id = optimize.main(cfg, store)
            stored[kind] = (store.designs(run_id), store.metrics(run_id, wide=True))
        assert _dask_children() == []
    columns = [c for c in stored["serial"][0].columns if c not in ("run_id",)]
    pd.testing.assert_frame_equal(stored["dask"][0][columns], stored["serial"][0][columns],
                                  check_exact=True)
    pd.testing.assert_frame_equal(stored["dask"][1], stored["serial"][1], check_exact=True)


@needs_dask
def test_evaluator_close_releases_the_local_cluster(tmp_path):
    cfg = compose_cfg(*TINY, "evaluator=dask", "evaluator.n_workers=1",
                      f"db.url=duckdb:///{tmp_path / 'c.duckdb'}")
    with Store.from_config(cfg.db) as store:
        run_id = store.start_run(experiment="close", mode="simulate", seed=0, config_yaml="{}",
                                 config_hash="x", overrides=[])
        with Evaluator(cfg, store, run_id) as evaluator:
            wide = evaluator(designs_mix().head(3))
            assert len(_dask_children()) == 1
        assert _dask_children() == []
        assert len(store.designs(run_id)) == len(wide) == 3


# --- PostgreSQL -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pg_url():
    """A URL whose connections use a fresh schema of database `test` (dropped at the end)."""
    with postgres_schema() as url:
        yield url


@pytest.mark.postgres
def test_postgres_study_cache_and_report(pg_url, tmp_path):
    cfg = compose_cfg(*TINY, NARROW, f'db.url="{pg_url}"', f"optimizer.checkpoint_dir={tmp_path}")
    with Store.from_config(cfg.db) as store:
        first = optimize.main(cfg, store)
        again = optimize.main(cfg, store)  # same seed: every design comes from the cache
        designs = store.designs()
        view = store.read_sql("SELECT run_id, COUNT(*) AS n, COUNT(max_speed_soc_end) AS soc "
                              "FROM design_metrics GROUP BY run_id")
        index = write_report(store, first, tmp_path / "reports")
        schema = store.read_sql("SELECT current_schema() AS s")["s"].iloc[0]
    assert schema.startswith("evpipe_test_")
    mine = designs[designs["run_id"] == first]
    reused = designs[designs["run_id"] == again]
    assert len(mine) == len(reused) == 16
    assert reused["cached_from"].notna().all() and mine["cached_from"].isna().all()
    assert set(view["n"]) == {16}
    assert index.exists() and "Pareto front" in index.read_text()


@needs_joblib
@pytest.mark.postgres
def test_postgres_four_parallel_jobs_lose_no_row(pg_url, tmp_path):
    multirun(tmp_path, *TINY, "scenario=nedc,wltc3b", "seed=3,4", f'db.url="{pg_url}"',
             "report=false", "hydra/launcher=joblib", "hydra.launcher.n_jobs=4")
    with Store(pg_url, read_only=True) as store:
        runs = landed(store)
        ids = store.read_sql("SELECT COUNT(*) AS n, COUNT(DISTINCT design_id) AS u FROM designs")
    runs = runs[runs["sweep_dir"].notna()].reset_index(drop=True)
    assert_every_job_landed(runs, tmp_path / "sweep", 4, 16)
    assert int(ids["n"].iloc[0]) == int(ids["u"].iloc[0])

