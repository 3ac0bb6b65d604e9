"""Bad input and a hostile environment: one line naming what is wrong, nothing lost or damaged.

The database half: URLs that name no usable database, files that are not (or no longer) a
DuckDB database, a place evpipe may not write to, the file moved away while a run writes to it,
and Ctrl-C inside a database statement.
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
from db_synth import batch, run_kwargs, two_studies

from evpipe.db import SchemaError, Store, StoreError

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
    path = tmp_path_factory.mktemp("good") / "ev.duckdb"
    with Store(str(path)) as store:
        two_studies(store)
    return path.read_bytes()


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
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            with store.db.begin() as conn:
                conn.exec_driver_sql("SELECT count(*) FROM range(100000000000) a")
    finally:
        timer.cancel()
    store.finish_run(run_id, "interrupted")  # the store is usable right after
    assert store.run(run_id)["status"] == "interrupted"
    store.write_designs(run_id, *batch(2))
    assert len(store.designs(run_id)) == 2
