"""Bad input and a hostile environment: one line naming what is wrong, nothing lost or damaged.

URLs that name no usable database, files that are not (or no longer) a DuckDB database, a place
evpipe may not write to, the file moved away while a run writes to it, Ctrl-C inside a database
statement, picks that are no longer on a run's front, a report folder that is a file, and
checkpoints that are not one. (Generated bad config values: tests/test_bad_values.py.)
"""

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import duckdb
import pytest
from db_synth import batch, run_kwargs, two_studies_db

from evpipe.db import SchemaError, Store, StoreError
from evpipe.errors import EvpipeError

HERE = Path(__file__).parent


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text
    return text


@pytest.fixture(scope="module")
def good_bytes(tmp_path_factory) -> bytes:
    """The bytes of a small evpipe database (two finished studies)."""
    return two_studies_db(tmp_path_factory.mktemp("good") / "ev.duckdb").read_bytes()


def _sqlite(path: Path) -> None:
    with sqlite3.connect(path) as con:
        con.execute("CREATE TABLE t (a)")


def _foreign(path: Path) -> None:
    with duckdb.connect(str(path)) as con:
        con.execute("CREATE TABLE sales (amount DOUBLE)")


BAD_FILES = {
    "truncated-header": lambda p, good: p.write_bytes(good[:5000]),
    "truncated-half": lambda p, good: p.write_bytes(good[: len(good) // 2]),
    "truncated-late": lambda p, good: p.write_bytes(good[: int(len(good) * 0.75)]),
    "corrupted-block": lambda p, good: p.write_bytes(
        good[:401408] + os.urandom(64) + good[401408 + 64 :]
    ),
    "random-bytes": lambda p, good: p.write_bytes(os.urandom(20_000)),
    "empty-file": lambda p, good: p.write_bytes(b""),
    "text-file": lambda p, good: p.write_text("name,value\n"),
    "sqlite": lambda p, good: _sqlite(p),
    "foreign-duckdb": lambda p, good: _foreign(p),
    "directory": lambda p, good: p.mkdir(),
}


@pytest.mark.parametrize("read_only", [False, True], ids=["write", "read"])
@pytest.mark.parametrize("name", BAD_FILES)
def test_a_file_that_is_no_evpipe_database_is_refused_in_one_line_and_left_alone(
    tmp_path, good_bytes, name, read_only
):
    path = tmp_path / "ev.duckdb"
    BAD_FILES[name](path, good_bytes)
    before = _digest(path) if path.is_file() else None
    started = time.monotonic()
    with pytest.raises(StoreError) as err:
        with Store(str(path), read_only=read_only, lock_timeout_s=30) as store:
            store.designs()
            store.metrics()
    assert time.monotonic() - started < 10  # said at once, not after the lock timeout
    assert str(path) in _one_line(err.value)
    assert (_digest(path) if path.is_file() else None) == before
    assert {p.name for p in tmp_path.iterdir()} <= {"ev.duckdb", "ev.duckdb.lock"}


def test_the_messages_say_what_the_file_is(tmp_path, good_bytes):
    said = {}
    for name in ("sqlite", "foreign-duckdb", "random-bytes", "directory"):
        path = tmp_path / name
        BAD_FILES[name](path, good_bytes)
        with pytest.raises(StoreError) as err:
            Store(str(path))
        said[name] = str(err.value)
    assert "is a SQLite database" in said["sqlite"]
    assert "not an evpipe database" in said["foreign-duckdb"] and "sales" in said["foreign-duckdb"]
    assert isinstance(SchemaError("x"), StoreError)
    assert "not a DuckDB database file" in said["random-bytes"]
    assert "is a directory" in said["directory"]


@pytest.mark.parametrize(
    "url, says",
    [
        ("", "is empty"),
        ("   ", "is empty"),
        ("duckdb://", "names no DuckDB file"),
        ("duckdb:///", "names no DuckDB file"),
        ("bogus://x/y", "unknown kind 'bogus'"),
        ("mysql://user@host/db", "is not installed"),
        ("postgresql+psycopg://@127.0.0.1:1/test", "cannot be opened"),
    ],
)
@pytest.mark.parametrize("read_only", [False, True], ids=["write", "read"])
def test_a_url_that_names_no_usable_database_is_one_line(url, says, read_only):
    with pytest.raises(StoreError) as err:
        Store(url, read_only=read_only, lock_timeout_s=30)
    message = _one_line(err.value)
    assert says in message
    if says != "cannot be opened":
        assert "duckdb:///<file>" in message and "postgresql" in message  # what is allowed


def test_a_place_evpipe_may_not_write_to_fails_at_once():
    started = time.monotonic()
    with pytest.raises(StoreError) as err:
        Store("duckdb:////proc/evpipe.duckdb", lock_timeout_s=60)
    assert time.monotonic() - started < 5
    assert "cannot create /proc/evpipe.duckdb.lock" in _one_line(err.value)
    assert "busy" not in str(err.value)


@pytest.mark.slow
def test_a_file_moved_while_a_run_writes_stops_it_and_is_repaired_on_next_open(tmp_path):
    """The writer stops with one line instead of writing into a new empty file; the moved
    database still holds the run, and the next writing open marks it interrupted."""
    path, moved = tmp_path / "ev.duckdb", tmp_path / "moved.duckdb"
    script = f"""
import os, sys
from db_synth import batch, run_kwargs
from evpipe.db import Store, StoreError
store = Store({str(path)!r})
run_id = store.start_run(**run_kwargs())
print(run_id, flush=True)
store.write_designs(run_id, *batch(3))
os.replace({str(path)!r}, {str(moved)!r})
try:
    store.write_designs(run_id, *batch(3, offset=3))
except StoreError as exc:
    try:
        store.finish_run(run_id, "failed")
    except StoreError as again:
        print(again, file=sys.stderr)
        sys.exit(2)
"""
    env = dict(os.environ, PYTHONPATH=str(HERE))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "was moved, deleted or replaced while in use" in done.stderr
    assert done.stderr.count("\n") == 1
    assert not path.exists()
    run_id = done.stdout.split()[0]
    with Store(str(moved)) as store:
        assert store.interrupted_runs == [run_id]
        assert store.run(run_id)["status"] == "interrupted"
        assert len(store.designs(run_id)) == 3


def test_ctrl_c_inside_a_duckdb_statement_is_a_keyboard_interrupt(tmp_path):
    store = Store(str(tmp_path / "ev.duckdb"))
    run_id = store.start_run(**run_kwargs())
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    # Ctrl-C as in a terminal, also where the tests run as a background job (SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            with store.db.begin() as conn:
                conn.exec_driver_sql("SELECT count(*) FROM range(100000000000) a")
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    store.finish_run(run_id, "interrupted")  # the store is usable right after
    assert store.run(run_id)["status"] == "interrupted"
    store.write_designs(run_id, *batch(2))
    assert len(store.designs(run_id)) == 2


def test_a_new_front_removes_the_picks_of_the_old_one(tmp_path):
    store = Store(str(tmp_path / "ev.duckdb"))
    run_id = store.start_run(**run_kwargs())
    ids = store.write_designs(run_id, *batch(4))
    store.write_pareto(run_id, ids[:3])
    store.write_selections(run_id, [{"rule": "knee", "design_id": ids[2], "rank": 1},
                                    {"rule": "weighted_sum", "design_id": ids[1], "rank": 1}])
    store.write_pareto(run_id, ids[:2])  # a resumed study ends with another front
    picks = "SELECT rule, design_id FROM selections WHERE run_id = :r"
    assert store.read_sql(picks, {"r": run_id}).empty
    with pytest.raises(StoreError) as err:
        store.write_selections(run_id, [{"rule": "knee", "design_id": ids[2], "rank": 1}])
    assert f"design {ids[2]} is not in the run's Pareto front" in _one_line(err.value)
    store.write_selections(run_id, [{"rule": "knee", "design_id": ids[1], "rank": 1}])
    assert store.read_sql(picks, {"r": run_id}).values.tolist() == [["knee", ids[1]]]


@pytest.mark.parametrize("out", ["file", "file/sub"])
def test_a_report_folder_that_is_a_file_is_refused_before_any_pick_is_written(
    tmp_path, capsys, out
):
    from evpipe.report.__main__ import main

    db = two_studies_db(tmp_path / "ev.duckdb")
    (tmp_path / "file").write_text("not a folder")
    before = _digest(db)
    with pytest.raises(SystemExit) as done:
        main(["run=latest", f"db={db}", f"out={tmp_path / out}"])
    err = capsys.readouterr().err
    assert done.value.code == 2 and err.count("\n") == 1
    assert err.startswith("evpipe-report: error: out=") and "is a file" in err
    assert _digest(db) == before  # no picks, no traces


@pytest.mark.parametrize("content", [b"", b"\x80\x04\x95", os.urandom(4096), b"plain text\n"])
def test_a_checkpoint_that_is_not_one_is_a_one_line_error(tmp_path, content):
    import pickle

    from evpipe.optimize.study import load_checkpoint

    path = tmp_path / "run.pkl"
    path.write_bytes(content)
    with pytest.raises(EvpipeError) as err:
        load_checkpoint(path)
    assert "is not a readable evpipe checkpoint" in _one_line(err.value)
    path.write_bytes(pickle.dumps({"not": "a state"}))
    with pytest.raises(EvpipeError, match="it holds a dict"):
        load_checkpoint(path)


def test_resume_from_a_damaged_checkpoint_is_refused_and_the_run_left_as_it_was(tmp_path):
    from evpipe import app
    from tests.conftest import compose_cfg

    db, ckpt = tmp_path / "ev.duckdb", tmp_path / "ck"
    with Store(str(db)) as store:
        run_id = store.start_run(**{**run_kwargs("nedc_pareto"), "seed": 0})
        store.finish_run(run_id, "interrupted")
    ckpt.mkdir()
    (ckpt / f"{run_id}.pkl").write_bytes(os.urandom(2048))
    before = _digest(db)
    cfg = compose_cfg("+experiment=nedc_pareto", f"db.url=duckdb:///{db}", f"resume={run_id}",
                      f"optimizer.checkpoint_dir={ckpt}")
    with pytest.raises(EvpipeError) as err:
        app.run(cfg)
    assert f"checkpoint {ckpt / run_id}.pkl is not a readable evpipe checkpoint" in _one_line(
        err.value)
    assert _digest(db) == before
    with Store(str(db), read_only=True) as store:
        assert store.run(run_id)["status"] == "interrupted"


CTRL_C_DURING_A_WRITE = """
import os, signal, sys, threading, time
from evpipe.db.store import Store
from evpipe.app import main

signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, not a background job

write = Store.write_designs

def slow_write(self, run_id, designs_wide, *args, **kwargs):  # Ctrl-C lands inside the write
    print(len(designs_wide), flush=True)
    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
    with self.db.begin() as conn:
        conn.exec_driver_sql("SELECT 1")
        time.sleep(1.0)
    return write(self, run_id, designs_wide, *args, **kwargs)

Store.write_designs = slow_write
sys.argv = ["evpipe", "db.url=duckdb:///{db}", "hydra.run.dir={out}"]
main()
"""


@pytest.mark.slow
def test_ctrl_c_during_a_database_write_stores_interrupted_and_exits_130(tmp_path):
    """Ctrl-C is held over the batch's write: the batch is stored whole, then the run stops,
    stored as interrupted."""
    db = tmp_path / "ev.duckdb"
    script = CTRL_C_DURING_A_WRITE.format(db=db, out=tmp_path / "out")
    env = dict(os.environ, PYTHONPATH=str(HERE.parent))
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)
    assert done.returncode == 130, done.stderr
    assert "Traceback" not in done.stderr and "evpipe: interrupted" in done.stderr
    batch_size = int(done.stdout.split()[0])
    with Store(str(db), read_only=True) as store:
        [status] = store.read_sql("SELECT status FROM runs")["status"]
        assert status == "interrupted"
        designs = store.designs()
        assert len(designs) == batch_size  # the batch in the write was stored whole
        per_design = store.read_sql("SELECT design_id, count(*) AS n FROM metrics GROUP BY 1")
        assert set(per_design["design_id"]) == set(designs["design_id"])
        assert per_design["n"].nunique() == 1


def test_no_scenario_and_no_performance_test_is_one_line_and_either_alone_runs(tmp_path):
    from evpipe import app
    from tests.conftest import compose_cfg

    db = tmp_path / "ev.duckdb"
    cfg = compose_cfg(f"db.url=duckdb:///{db}", "scenario=[]", "performance=[]")
    with pytest.raises(EvpipeError) as err:
        app.run(cfg)
    assert _one_line(err.value).startswith("scenario: nothing to run")
    assert not db.exists()
    assert list(compose_cfg("performance=[]").scenario) == ["nedc"]
    assert list(compose_cfg("scenario=[]").performance) == ["acceleration", "max_speed"]
