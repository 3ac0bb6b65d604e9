"""Results database: schema, batches, failures, cache, concurrency and kill -9 recovery."""

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pytest
from db_synth import PAIRS, batch, run_kwargs, two_studies
from filelock import FileLock, Timeout

from evpipe.db import CONTRACT_PAIRS, SCHEMA_VERSION, SchemaError, SQLError, Store, StoreError
from evpipe.db.identity import design_keys, key_tuples
from evpipe.db.schema import MIGRATIONS, metadata, view_column
from tests.conftest import docs_page, postgres_schema

HERE = Path(__file__).parent
DOC = docs_page("database")
WRITER = HERE / "db_writer.py"


@pytest.fixture
def path(tmp_path) -> Path:
    return tmp_path / "ev.duckdb"


@pytest.fixture
def store(path) -> Store:
    return Store(f"duckdb:///{path}")


def _tables(store: Store) -> set[str]:
    sql = "SELECT table_name FROM information_schema.tables WHERE table_schema = current_schema()"
    return set(store.read_sql(sql)["table_name"])


def _writer(url: str, experiment: str, n_batches: int, size: int, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(HERE))
    return subprocess.Popen(
        [sys.executable, str(WRITER), url, experiment, str(n_batches), str(size), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


# schema -----------------------------------------------------------------------------------------
def test_new_database_has_every_table_the_view_and_the_version(store):
    assert set(metadata.tables) | {"design_metrics"} <= _tables(store)
    assert store.read_sql("SELECT version FROM schema_version")["version"].tolist() == [
        SCHEMA_VERSION
    ]
    view = store.read_sql("SELECT * FROM design_metrics LIMIT 0")
    expected = [c.name for c in metadata.tables["designs"].columns]
    expected += [view_column(s, m) for s, m in CONTRACT_PAIRS]
    assert list(view.columns) == expected


@pytest.mark.parametrize("version", [0, SCHEMA_VERSION + 1])
def test_other_schema_version_refused_with_one_line_naming_file_and_versions(path, store,
                                                                             version):
    """Newer, or older than every migration: refused (an older one with a migration upgrades)."""
    store.close()
    with duckdb.connect(str(path)) as con:
        con.execute("UPDATE schema_version SET version = ?", [version])
    for read_only in (False, True):
        with pytest.raises(SchemaError) as err:
            Store(str(path), read_only=read_only)
        message = str(err.value)
        assert "\n" not in message and str(path) in message
        assert str(SCHEMA_VERSION) in message and str(version) in message


def test_version_1_database_is_upgraded_in_place_keeping_its_rows(path, store):
    run_id = store.start_run(experiment="old", mode="simulate", seed=0, config_yaml="{}",
                             config_hash="h")
    store.close()
    added = [t.name for v in sorted(MIGRATIONS) for t in MIGRATIONS[v]]
    with duckdb.connect(str(path)) as con:  # what evpipe with schema version 1 wrote
        for name in added:
            con.execute(f"DROP TABLE {name}")
        con.execute("UPDATE schema_version SET version = 1")
    with pytest.raises(SchemaError, match="open it once for writing"):
        Store(str(path), read_only=True)
    upgraded = Store(str(path))
    assert set(added) <= _tables(upgraded) and upgraded.run(run_id)["experiment"] == "old"
    assert upgraded.read_sql("SELECT version FROM schema_version")["version"].tolist() == [
        SCHEMA_VERSION]
    assert upgraded.pick_evaluations(run_id).empty


def test_database_with_our_tables_but_no_version_is_not_mixed(path):
    with duckdb.connect(str(path)) as con:
        con.execute("CREATE TABLE designs (x INTEGER)")
    with pytest.raises(SchemaError, match="not an evpipe database"):
        Store(str(path))
    with duckdb.connect(str(path)) as con:
        assert con.execute("SELECT count(*) FROM information_schema.tables").fetchone()[0] == 1


def test_read_only_store_needs_an_existing_database(tmp_path):
    with pytest.raises(StoreError, match="no evpipe database"):
        Store(str(tmp_path / "missing.duckdb"), read_only=True)
    assert not (tmp_path / "missing.duckdb").exists()


# runs -------------------------------------------------------------------------------------------
def test_run_lifecycle_records_process_and_final_status(store):
    first = store.start_run(**run_kwargs("a", "simulate"))
    second = store.start_run(**run_kwargs("b", "optimize"))
    row = store.run(first)
    assert (row["status"], row["pid"], row["hostname"]) == (
        "running",
        os.getpid(),
        socket.gethostname(),
    )
    assert row["overrides"] == '["seed=1"]' and row["finished_at"] is None
    assert store.latest_run() == second
    assert store.latest_run(experiment="a") == first
    assert store.latest_run(mode="simulate") == first
    assert store.latest_run(experiment="nope") is None
    store.finish_run(first, "failed")
    row = store.run(first)
    assert row["status"] == "failed" and row["finished_at"] >= row["started_at"]


def test_run_inputs_validated(store):
    with pytest.raises(ValueError, match="mode must be one of"):
        store.start_run(**run_kwargs(mode="walk"))
    run_id = store.start_run(**run_kwargs())
    with pytest.raises(ValueError, match="finished, failed or interrupted"):
        store.finish_run(run_id, "running")
    with pytest.raises(StoreError, match="unknown run_id"):
        store.finish_run("nope")


# designs and metrics -----------------------------------------------------------------------------
def test_write_designs_returns_ids_in_row_order_and_stores_exactly_the_batch(store):
    run_id = store.start_run(**run_kwargs())
    d1, m1 = batch(7, seed=1)
    d2, m2 = batch(5, seed=2, offset=7)
    ids1 = store.write_designs(run_id, d1, m1, generation=0)
    ids2 = store.write_designs(run_id, d2, m2, generation=1)
    assert len(ids1) == 7 and len(ids2) == 5 and len(set(ids1 + ids2)) == 12
    stored = store.designs(run_id).set_index("design_id")
    assert len(stored) == 12
    for ids, d in ((ids1, d1), (ids2, d2)):
        got = stored.loc[ids]
        for col in ("ns", "np", "emf", "rg", "battery_mass_kg", "feasible"):
            assert got[col].tolist() == d[col].tolist(), col
    assert stored.loc[ids2, "generation"].tolist() == [1] * 5
    expected = pd.concat(
        [
            m1.assign(design_id=[ids1[r] for r in m1["row"]]),
            m2.assign(design_id=[ids2[r] for r in m2["row"]]),
        ]
    )
    got = store.metrics(run_id)
    key = ["design_id", "scenario", "metric"]
    merged = expected.merge(got, on=key, suffixes=("_in", "_db"), validate="one_to_one")
    assert len(got) == len(expected) == len(merged)
    assert (merged["value_in"] == merged["value_db"]).all()


def test_empty_batch_writes_nothing(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(3)
    assert store.write_designs(run_id, d.iloc[:0], m.iloc[:0]) == []
    assert store.designs().empty


def test_failed_design_stored_with_reason_infeasible_and_without_nan_metrics(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(3)
    d["feasible"] = d["feasible"].astype(object)
    d.loc[1, ["status", "failure_reason", "feasible", "constraint_violation"]] = [
        "failed",
        "simulation diverged at t=12.5 s",
        None,
        np.nan,
    ]
    m.loc[m["row"] == 1, "value"] = np.nan
    ids = store.write_designs(run_id, d, m)
    row = store.designs(run_id).set_index("design_id").loc[ids[1]]
    assert row["status"] == "failed" and row["failure_reason"] == "simulation diverged at t=12.5 s"
    assert not row["feasible"]
    assert ids[1] not in set(store.metrics(run_id)["design_id"])
    view = store.read_sql("SELECT * FROM design_metrics ORDER BY design_id")
    assert view.loc[1, [view_column(s, m) for s, m in PAIRS]].isna().all()
    assert view.loc[0, [view_column(s, m) for s, m in PAIRS]].notna().all()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d, m: d.assign(status="weird"), "status must be ok or failed"),
        (lambda d, m: d.assign(status="failed"), "failure_reason is required"),
        (
            lambda d, m: d.assign(status="failed", failure_reason="x", feasible=True),
            "must be false",
        ),
        (lambda d, m: d.assign(ns=d["ns"] + 0.5), "ns must be whole numbers"),
        (lambda d, m: d.drop(columns="model_hash"), "lacks column"),
    ],
)
def test_bad_designs_rejected_with_one_line_and_nothing_written(store, change, message):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(2)
    with pytest.raises(ValueError, match=message) as err:
        store.write_designs(run_id, change(d, m), m)
    assert "\n" not in str(err.value)
    assert store.designs().empty


def test_metrics_must_index_the_batch_and_run_must_exist(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(2)
    with pytest.raises(ValueError, match="row must index designs_wide"):
        store.write_designs(run_id, d, m.assign(row=m["row"] + 1))
    with pytest.raises(StoreError, match="unknown run_id"):
        store.write_designs("nope", d, m)
    assert store.designs().empty and store.metrics().empty


def test_wide_metrics_and_view_agree_with_long_metrics(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(4)
    d.loc[2, ["status", "failure_reason", "feasible"]] = ["failed", "no solution", False]
    m = m[m["row"] != 2]
    ids = store.write_designs(run_id, d, m)
    wide = store.metrics(run_id, wide=True).set_index("design_id")
    view = store.read_sql("SELECT * FROM design_metrics").set_index("design_id")
    assert list(wide.index) == ids
    for r, sc, metric, value in m.itertuples(index=False):
        assert wide.loc[ids[r], f"{sc}.{metric}"] == value
        assert view.loc[ids[r], view_column(sc, metric)] == value
    assert wide.loc[ids[2]].isna().all()
    some = store.metrics(run_id, wide=True, design_ids=[ids[3], ids[1]]).set_index("design_id")
    assert list(some.index) == [ids[1], ids[3]]
    pd.testing.assert_frame_equal(some, wide.loc[[ids[1], ids[3]], some.columns])
    assert store.metrics(run_id, design_ids=[ids[2]]).empty  # failed: no metrics stored


# cache ------------------------------------------------------------------------------------------
def _cached(store: Store, model_hash: str, frame: pd.DataFrame) -> list:
    """The design_id the cache reuses for each row of a designs frame (None: never stored)."""
    return store.cache_index(model_hash).lookup(key_tuples(design_keys(frame)))


def test_cache_finds_identical_designs_under_the_same_model_only(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(5, model_hash="mA")
    ids = store.write_designs(run_id, d, m)
    query = pd.concat([d.iloc[[3, 0]], batch(1, seed=9, offset=50, model_hash="mA")[0]])
    assert _cached(store, "mA", query) == [ids[3], ids[0], None]
    assert _cached(store, "mB", d) == [None] * 5
    moved = d.assign(emf=np.nextafter(d["emf"].to_numpy(), 1.0))
    assert _cached(store, "mA", moved) == [None] * 5
    with_params = d.assign(params=[{"vehicle.mass_kg": 1500.0}] * 5)
    assert _cached(store, "mA", with_params) == [None] * 5


def test_cache_matches_params_and_prefers_ok_then_lowest_id(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(1)
    d["params"] = [{"vehicle.mass_kg": 1500.0, "cell.capacity_ah": np.float64(20.0)}]
    failed = d.assign(status="failed", failure_reason="limit", feasible=False)
    [failed_id] = store.write_designs(run_id, failed, m.iloc[:0])
    [ok_id] = store.write_designs(run_id, d, m)
    [later_id] = store.write_designs(run_id, d.assign(cached_from=ok_id), m)
    reordered = d.assign(params=[{"cell.capacity_ah": 20.0, "vehicle.mass_kg": 1500.0}])
    assert _cached(store, "m0", reordered) == [ok_id]
    assert store.designs(design_ids=[ok_id])["status"].tolist() == ["ok"]
    assert failed_id < ok_id < later_id
    assert _cached(store, "m0", d.assign(params=None)) == [None]


def test_cached_metrics_read_back_identical(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(4)
    ids = store.write_designs(run_id, d, m)
    back = store.metrics_for(_cached(store, "m0", d))
    original = m.assign(design_id=[ids[r] for r in m["row"]]).drop(columns="row")
    key = ["design_id", "scenario", "metric"]
    pd.testing.assert_frame_equal(
        back.sort_values(key).reset_index(drop=True),
        original[back.columns].sort_values(key).reset_index(drop=True),
    )


# optimiser and report tables ---------------------------------------------------------------------
def test_generations_pareto_selections_and_traces_round_trip(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(4)
    ids = store.write_designs(run_id, d, m)
    store.write_generation(run_id, 0, n_evals=4, n_new=4, n_feasible=2, hypervolume=float("nan"))
    store.write_pareto(run_id, ids)
    store.write_pareto(run_id, ids[:2])
    store.write_selections(run_id, [{"rule": "knee", "design_id": ids[1], "rank": 1}])
    store.write_selections(
        run_id, pd.DataFrame({"rule": ["knee"], "design_id": [ids[0]], "rank": [1]})
    )
    t = np.arange(5.0)
    trace = pd.DataFrame(
        {
            "row": 0,
            "scenario": "nedc",
            "time_s": t,
            "speed_ref_kmh": t,
            "speed_kmh": t,
            "soc": 1 - t / 10,
            "current_a": t,
            "power_kw": t,
            "torque_nm": t,
            "motor_speed_rad_s": t,
        }
    )
    store.write_traces(ids[0], trace)
    store.write_traces(ids[0], trace)
    gen = store.read_sql("SELECT * FROM generations")
    assert gen["n_evals"].tolist() == [4] and gen["hypervolume"].isna().all()
    assert sorted(store.read_sql("SELECT design_id FROM pareto")["design_id"]) == ids[:2]
    assert store.read_sql("SELECT design_id FROM selections")["design_id"].tolist() == [ids[0]]
    back = store.traces(ids[0])
    assert len(back) == len(t) and back["soc"].tolist() == trace["soc"].tolist()


# concurrency and faults -----------------------------------------------------------------------
@pytest.mark.slow
def test_four_parallel_writers_lose_no_rows_and_readers_see_whole_batches(path):
    url = f"duckdb:///{path}"
    n_batches, size = 6, 8
    writers = [_writer(url, f"job{j}", n_batches, size) for j in range(4)]
    reader = Store(url, read_only=False)
    snapshots = []
    while any(w.poll() is None for w in writers):
        snap = reader.read_sql(
            "SELECT (SELECT count(*) FROM designs) AS d, (SELECT count(*) FROM metrics) AS m"
        )
        snapshots.append((int(snap["d"][0]), int(snap["m"][0])))
        time.sleep(0.05)
    outputs = [w.communicate() for w in writers]
    for w, (_out, err) in zip(writers, outputs, strict=True):
        assert w.returncode == 0, err
        assert "lock" not in err.lower(), err
    counts = reader.read_sql(
        "SELECT r.experiment, r.status, count(d.design_id) AS n FROM runs r "
        "JOIN designs d USING (run_id) GROUP BY 1, 2 ORDER BY 1"
    )
    assert counts["n"].tolist() == [n_batches * size] * 4
    assert set(counts["status"]) == {"finished"}
    assert len(reader.metrics()) == 4 * n_batches * size * len(PAIRS)
    assert all(d % size == 0 and m == d * len(PAIRS) for d, m in snapshots)


def test_kill_9_mid_run_keeps_committed_batches_and_marks_run_interrupted(path):
    url = f"duckdb:///{path}"
    size = 5
    writer = _writer(url, "killed", 0, size, "--forever")
    run_id = writer.stdout.readline().split()[1]
    committed = 0
    while committed < 3:
        committed = int(writer.stdout.readline().split()[1])
    writer.send_signal(signal.SIGKILL)
    writer.wait(timeout=10)
    readonly = Store(url, read_only=True)
    assert readonly.run(run_id)["status"] == "running"  # only a writing Store repairs it
    reopened = Store(url)
    assert reopened.interrupted_runs == [run_id]
    assert reopened.run(run_id)["status"] == "interrupted"
    n = len(reopened.designs(run_id))
    assert n >= committed * size and n % size == 0
    assert len(reopened.metrics(run_id)) == n * len(PAIRS)
    assert Store(url).interrupted_runs == []


def test_live_run_of_this_process_is_not_marked_interrupted(store, path):
    run_id = store.start_run(**run_kwargs())
    assert Store(f"duckdb:///{path}").run(run_id)["status"] == "running"


# sessions -------------------------------------------------------------------------------------
def _count_opens(store: Store, monkeypatch) -> list:
    opened = []
    real = store.db._open
    monkeypatch.setattr(store.db, "_open", lambda: opened.append(1) or real())
    return opened


def test_session_opens_the_file_once_for_several_transactions(store, monkeypatch):
    opened = _count_opens(store, monkeypatch)
    run_id = store.start_run(**run_kwargs())
    assert len(opened) == 1
    d, m = batch(3)
    with store.session():
        ids = store.write_designs(run_id, d, m, generation=0)
        store.write_generation(run_id, 0, n_evals=3, n_new=3, n_feasible=1)
        with store.session():  # nested: the same connection
            assert store.designs(run_id)["design_id"].tolist() == ids
    assert len(opened) == 2
    assert len(store.read_sql("SELECT * FROM generations")) == 1
    assert len(opened) == 3


def test_session_holds_the_lock_only_while_open(store, path):
    other = FileLock(f"{path}.lock", timeout=0.2)
    with store.session():
        with pytest.raises(Timeout):
            other.acquire()
    with other:
        pass
    opened = subprocess.run([sys.executable, "-c", f"import duckdb; duckdb.connect({str(path)!r})"],
                            capture_output=True, text=True, timeout=60)
    assert opened.returncode == 0, opened.stderr  # DuckDB's own lock on the file is gone too


def test_failed_transaction_in_a_session_rolls_back_only_itself(store):
    run_id = store.start_run(**run_kwargs())
    d, m = batch(3)
    with store.session():
        store.write_designs(run_id, d, m)
        with pytest.raises(StoreError, match="unknown run_id"):
            store.write_designs("nope", d, m)
        store.write_generation(run_id, 0, n_evals=3, n_new=3, n_feasible=1)
    assert len(store.designs()) == 3 and len(store.metrics()) == len(m)
    assert len(store.read_sql("SELECT * FROM generations")) == 1


def test_a_session_makes_other_processes_wait_for_it(path, store):
    url = f"duckdb:///{path}"
    with store.session():
        writer = _writer(url, "waits", 1, 4)
        time.sleep(1.0)
        assert writer.poll() is None  # blocked on the lock
    out, err = writer.communicate(timeout=60)
    assert writer.returncode == 0, err
    assert len(store.designs()) == 4


# PostgreSQL -----------------------------------------------------------------------------------
@pytest.mark.postgres
def test_schema_view_and_cache_work_on_postgresql():
    with postgres_schema() as url:
        store = Store(url)
        run_id = store.start_run(**run_kwargs())
        d, m = batch(3)
        ids = store.write_designs(run_id, d, m)
        view = store.read_sql("SELECT * FROM design_metrics ORDER BY design_id")
        assert view["design_id"].tolist() == ids
        for r, sc, metric, value in m.itertuples(index=False):
            assert view.loc[r, view_column(sc, metric)] == value
        assert _cached(store, "m0", d) == ids
        readonly = Store(url, read_only=True)
        assert len(readonly.read_sql("SELECT * FROM designs WHERE ns > :n", {"n": 0})) == 3
        with pytest.raises(SQLError, match="read-only"):
            readonly.read_sql("WITH x AS (DELETE FROM metrics RETURNING *) SELECT * FROM x")
        assert len(store.metrics()) == len(m)
        two_studies(store)
        for sql in re.findall(r"```sql\n(.*?)```", DOC, re.DOTALL):
            assert len(readonly.read_sql(sql)) >= 1, sql
        store.close()
        readonly.close()


@pytest.mark.postgres
def test_postgresql_session_keeps_one_connection():
    with postgres_schema() as url:
        store = Store(url)
        pid = "SELECT pg_backend_pid() AS pid"
        with store.session():
            run_id = store.start_run(**run_kwargs())
            d, m = batch(2)
            store.write_designs(run_id, d, m)
            assert store.read_sql(pid)["pid"].tolist() == store.read_sql(pid)["pid"].tolist()
            assert len(store.designs(run_id)) == 2
        store.close()
