"""`python -m evpipe.query`: output formats, read-only refusal, queries during a running study."""

import hashlib
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from db_synth import batch, run_kwargs, two_studies_db
from filelock import FileLock

from evpipe.db import Store
from evpipe.query import main
from tests.conftest import docs_page

HERE = Path(__file__).parent
DOC = docs_page("database")
DOC_QUERIES = re.findall(r"```sql\n(.*?)```", DOC, re.DOTALL)
SQL = "SELECT design_id, ns, emf, status, failure_reason FROM designs ORDER BY design_id"


@pytest.fixture
def db(tmp_path) -> Path:
    path = tmp_path / "ev.duckdb"
    store = Store(str(path))
    run_id = store.start_run(**run_kwargs())
    d, m = batch(3)
    d.loc[1, ["status", "failure_reason", "feasible"]] = [
        "failed",
        "motor limit, no solution",
        False,
    ]
    store.write_designs(run_id, d, m[m["row"] != 1])
    store.finish_run(run_id)
    store.close()
    return path


def _run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_table_is_aligned_under_the_header(db, capsys):
    rc, out, _ = _run(capsys, SQL, "--db", str(db))
    expected = Store(str(db), read_only=True).read_sql(SQL)
    lines = out.splitlines()
    assert rc == 0 and lines[-1] == "(3 rows)"
    spans = [m.span() for m in re.finditer(r"-+", lines[1])]
    assert [lines[0][a:b].strip() for a, b in spans] == list(expected.columns)
    for line, (_, row) in zip(lines[2:-1], expected.iterrows(), strict=True):
        cells = [line[a:b].strip() for a, b in spans]
        assert cells[0] == str(row["design_id"]) and cells[3] == row["status"]
        assert cells[4] == ("" if pd.isna(row["failure_reason"]) else row["failure_reason"])
        assert float(cells[2]) == pytest.approx(row["emf"], rel=1e-5)


def test_csv_and_json_carry_the_exact_rows(db, capsys):
    expected = Store(str(db), read_only=True).read_sql(SQL)
    rc, out, _ = _run(capsys, SQL, "--db", str(db), "--format", "csv")
    got = pd.read_csv(io.StringIO(out))
    assert rc == 0 and list(got.columns) == list(expected.columns)
    assert got["emf"].tolist() == expected["emf"].tolist()
    assert got["failure_reason"].isna().tolist() == expected["failure_reason"].isna().tolist()
    rc, out, _ = _run(capsys, SQL, "--db", f"duckdb:///{db}", "--format", "json")
    records = json.loads(out)
    assert rc == 0 and [r["design_id"] for r in records] == expected["design_id"].tolist()
    assert [r["emf"] for r in records] == expected["emf"].tolist()
    assert records[1]["failure_reason"] == "motor limit, no solution"
    assert records[0]["failure_reason"] is None


def test_markdown_is_a_pipe_table(db, capsys):
    rc, out, _ = _run(capsys, SQL, "--db", str(db), "--format", "markdown")
    lines = out.splitlines()
    assert rc == 0 and len(lines) == 2 + 3
    assert all(line.startswith("|") and line.endswith("|") for line in lines)
    assert re.fullmatch(r"\|[-:|]+\|", lines[1])
    assert [c.strip() for c in lines[0].strip("|").split("|")][0] == "design_id"


def test_default_db_is_runs_evpipe_duckdb_in_the_working_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Store().close()
    assert (tmp_path / "runs" / "evpipe.duckdb").exists()
    rc, out, _ = _run(capsys, "SELECT count(*) AS n FROM runs", "--format", "csv")
    assert rc == 0 and out.splitlines() == ["n", "0"]


@pytest.mark.parametrize(
    "sql",
    [
        "DROP TABLE runs",
        "DELETE FROM designs",
        "UPDATE runs SET status = 'finished'",
        "INSERT INTO metrics VALUES (1, 'nedc', 'soc_end', 0.5)",
        "CREATE TABLE t (a INTEGER)",
        "ATTACH '{tmp}/other.duckdb' AS other",
        "COPY designs TO '{tmp}/designs.csv'",
        "EXPORT DATABASE '{tmp}/export'",
        "SELECT 1; DROP TABLE runs",
        "INSTALL httpfs",
        "CHECKPOINT",
        "SET threads = 1",
    ],
)
def test_writing_statements_refused_and_database_unchanged(db, capsys, sql):
    before_files = sorted(p.name for p in db.parent.iterdir())
    before = _digest(db)
    rc, out, err = _run(capsys, sql.format(tmp=db.parent), "--db", str(db))
    assert rc == 2 and out == ""
    assert err.startswith("evpipe.query: refused:") and err.count("\n") == 1
    assert _digest(db) == before
    assert sorted(p.name for p in db.parent.iterdir()) == before_files
    assert len(Store(str(db), read_only=True).designs()) == 3


def test_sql_error_and_missing_database_give_one_line(db, tmp_path, capsys):
    rc, _, err = _run(capsys, "SELECT nope FROM designs", "--db", str(db))
    assert rc == 1 and err.startswith("evpipe.query: SQL error:") and err.count("\n") == 1
    rc, _, err = _run(capsys, "SELECT 1", "--db", str(tmp_path / "absent.duckdb"))
    assert rc == 2 and "no evpipe database" in err and err.count("\n") == 1


def test_busy_database_waits_a_bounded_time_then_says_so(db, capsys):
    with FileLock(f"{db}.lock"):
        rc, _, err = _run(capsys, "SELECT 1", "--db", str(db), "--timeout", "0.3")
    assert rc == 2 and "busy" in err and "lock_timeout_s" in err and err.count("\n") == 1


@pytest.mark.slow
def test_cli_subprocess_queries_succeed_while_a_study_writes(tmp_path):
    path = tmp_path / "live.duckdb"
    env = dict(os.environ, PYTHONPATH=str(HERE))
    size = 4
    writer = subprocess.Popen(
        [
            sys.executable,
            str(HERE / "db_writer.py"),
            str(path),
            "live",
            "0",
            str(size),
            "--forever",
        ],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        writer.stdout.readline()
        writer.stdout.readline()
        counts = []
        for _ in range(3):
            done = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "evpipe.query",
                    "--db",
                    str(path),
                    "--format",
                    "json",
                    "SELECT (SELECT count(*) FROM designs) AS d,"
                    " (SELECT count(*) FROM metrics) AS m",
                ],
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert done.returncode == 0, done.stderr
            [row] = json.loads(done.stdout)
            counts.append(row["d"])
            assert row["d"] % size == 0 and row["m"] == row["d"] * 3
        assert counts == sorted(counts) and counts[-1] > 0
    finally:
        writer.kill()
        writer.wait()


def test_docs_has_the_example_queries():
    text = " ".join(DOC_QUERIES)
    assert len(DOC_QUERIES) >= 6
    assert "pareto" in text and "failure_reason" in text and "feasible" in text


@pytest.fixture(scope="module")
def studies_db(tmp_path_factory) -> Path:
    return two_studies_db(tmp_path_factory.mktemp("docs") / "two.duckdb")


@pytest.mark.parametrize("sql", DOC_QUERIES, ids=lambda q: " ".join(q.split())[:40])
def test_docs_example_queries_work_as_written(studies_db, capsys, sql):
    rc, out, err = _run(capsys, sql, "--db", str(studies_db), "--format", "json")
    assert rc == 0, err
    assert len(json.loads(out)) >= 1
