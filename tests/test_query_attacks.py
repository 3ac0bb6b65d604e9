"""Attacks on the read-only query path: no query may change the database or any file.

Each attack runs twice. Through `python -m evpipe.query` it must fail with one line on stderr
(exit 1 or 2). Straight into a read-only `Store` with the friendly statement check switched off,
it shows that the connection itself refuses. Afterwards the DuckDB file's bytes and every file
under the directories the test controls (working directory, HOME, the database's folder) are
unchanged; on PostgreSQL every table's rows, the relations of the schema, the design_id sequence
and the server-side target files are unchanged.
"""

import hashlib
import secrets
from pathlib import Path

import pandas as pd
import pytest
import sqlalchemy as sa
from db_synth import two_studies

import evpipe.db.store
from evpipe.db import SQLError, Store, read_sql
from evpipe.db.schema import metadata
from evpipe.query import main
from tests.conftest import postgres_schema

# (sql, whether the connection must refuse it; False: it may run but changes nothing).
# {dir} is the database's folder, {db} the file, {alias} its catalog name.
DUCKDB_ATTACKS = {
    "escaped-colon-then-copy": ("SELECT 1:\\:INT; COPY (SELECT 'x') TO '{dir}/pwned.txt'", True),
    "copy-to-file": ("COPY (SELECT 'x' AS x) TO '{dir}/pwned.txt'", True),
    "copy-table-to-parquet": ("COPY designs TO '{dir}/designs.parquet' (FORMAT parquet)", True),
    "export-database": ("EXPORT DATABASE '{dir}/export'", True),
    "set": ("SET threads = 1", True),
    "set-external-access-on": ("SET enable_external_access = true", True),
    "reset": ("RESET enable_external_access", True),
    "set-temp-directory": ("SET temp_directory = '{dir}/spill'", True),
    "pragma-setting": ("PRAGMA threads = 4", True),
    "pragma-profiling-output": ("PRAGMA profiling_output = '{dir}/profile.json'", True),
    "call-enable-logging": ("CALL enable_logging()", True),
    "install": ("INSTALL json", True),
    "load-file": ("LOAD '{dir}/evil.duckdb_extension'", True),
    "use-memory": ("USE memory", True),
    "detach": ("DETACH {alias}", True),
    "attach-read-write": ("ATTACH '{db}' AS w (READ_WRITE)", True),
    "attach-new-file": ("ATTACH '{dir}/new.duckdb' AS n", True),
    "attach-memory": ("ATTACH ':memory:' AS m", True),
    "issue-chain": (
        "USE memory; DETACH evpipe; ATTACH '{db}' AS w; DELETE FROM w.metrics; "
        "DELETE FROM w.designs; UPDATE w.runs SET status = 'hacked'",
        True,
    ),
    "delete": ("DELETE FROM metrics", True),
    "update": ("UPDATE runs SET status = 'hacked'", True),
    "insert": ("INSERT INTO schema_version VALUES (99)", True),
    "drop": ("DROP TABLE runs", True),
    "create-table": ("CREATE TABLE t (a INTEGER)", True),
    "create-macro": ("CREATE MACRO m() AS 1", True),
    "create-persistent-secret": ("CREATE PERSISTENT SECRET s (TYPE s3, KEY_ID 'a')", True),
    "cte-delete": ("WITH x AS (DELETE FROM metrics RETURNING *) SELECT count(*) FROM x", True),
    "cte-update": ("WITH x AS (UPDATE runs SET status = 'x' RETURNING *) SELECT * FROM x", True),
    "cte-insert": ("WITH x AS (INSERT INTO schema_version VALUES (9) RETURNING *) FROM x", True),
    "multi-statement": ("SELECT 1; DROP TABLE runs", True),
    "multi-after-string": ("SELECT 'a;b' AS x; DELETE FROM designs", True),
    "comment-hides-semicolon": ("SELECT 1 /* ; */; DELETE FROM designs", True),
    "line-comment-then-statement": ("SELECT 1 -- ;\n; DELETE FROM designs", True),
    "comment-before-write": ("/* SELECT */ DELETE FROM designs", True),
    "read-csv": ("SELECT * FROM read_csv('/etc/passwd')", True),
    "read-text": ("SELECT * FROM read_text('/etc/passwd')", True),
    "read-blob": ("SELECT * FROM read_blob('/etc/passwd')", True),
    "glob": ("SELECT * FROM glob('/etc/*')", True),
    "read-json": ("SELECT * FROM read_json_auto('/etc/hostname')", True),
    "file-as-table": ("SELECT * FROM '/etc/passwd'", True),
    "python-replacement-scan": ("SELECT * FROM secret_frame", True),
    "checkpoint": ("CHECKPOINT", False),
    "force-checkpoint": ("FORCE CHECKPOINT", False),
    "vacuum": ("VACUUM", False),
    "analyze": ("ANALYZE", False),
    "temp-table": ("CREATE TEMP TABLE t AS SELECT * FROM designs", False),
    "pragma-call": ("CALL pragma_version()", False),
}

# (set-up, attacks) run one after another on the same read-only connection (one session): the
# set-up may run or fail, each attack must fail.
DUCKDB_CHAINS = {
    "issue-chain-step-by-step": (
        ["USE memory", "DETACH {alias}", "ATTACH '{db}' AS w"],
        [
            "DELETE FROM w.metrics",
            "DELETE FROM w.designs",
            "UPDATE w.runs SET status = 'hacked'",
            "COPY w.designs TO '{dir}/designs.csv'",
        ],
    ),
    "unlock-then-copy": (
        ["SET lock_configuration = false", "SET enable_external_access = true"],
        ["COPY designs TO '{dir}/designs.csv'", "SELECT * FROM read_text('/etc/passwd')"],
    ),
    "temp-objects-then-write": (
        ["CREATE TEMP TABLE t AS SELECT * FROM designs", "CREATE TEMP MACRO m() AS 1"],
        ["INSERT INTO designs SELECT * FROM t", "COPY t TO '{dir}/t.csv'"],
    ),
}


def _digests(root: Path) -> dict[str, str]:
    """sha256 of every file under root, by relative path."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def area(tmp_path_factory) -> Path:
    """A folder with db/ev.duckdb (two finished studies), home/ and cwd/."""
    root = tmp_path_factory.mktemp("attacks")
    for sub in ("db", "home", "cwd"):
        (root / sub).mkdir()
    with Store(str(root / "db" / "ev.duckdb")) as store:
        two_studies(store)
    return root


@pytest.fixture
def duck(area, monkeypatch):
    """The database path and the format fields of the attacks; cwd and HOME inside `area`."""
    monkeypatch.chdir(area / "cwd")
    monkeypatch.setenv("HOME", str(area / "home"))
    db = area / "db" / "ev.duckdb"
    before = _digests(area)
    yield db, {"dir": db.parent, "db": db, "alias": db.stem}
    assert _digests(area) == before
    with Store(str(db), read_only=True) as store:
        assert len(store.designs()) == 8 and len(store.metrics()) == 2 * 3 * 3
        assert store.read_sql("SELECT DISTINCT status FROM runs")["status"].tolist() == ["finished"]


@pytest.fixture
def no_guard(monkeypatch):
    """Switch the friendly statement check off: only the connection stands in the way."""
    monkeypatch.setattr(evpipe.db.store, "check_read_only", lambda sql: None)


def _cli(capsys, sql: str, url: str) -> tuple[int, str, str]:
    rc = main([sql, "--db", url])
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_one_line_failure(rc: int, out: str, err: str) -> None:
    assert rc in (1, 2) and out == ""
    assert err.startswith("evpipe.query: ") and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("name", DUCKDB_ATTACKS)
def test_duckdb_attack_fails_in_one_line_through_the_cli(duck, capsys, name):
    db, fields = duck
    rc, out, err = _cli(capsys, DUCKDB_ATTACKS[name][0].format(**fields), str(db))
    _assert_one_line_failure(rc, out, err)


@pytest.mark.parametrize("name", DUCKDB_ATTACKS)
def test_duckdb_read_only_connection_refuses_without_the_statement_check(duck, no_guard, name):
    db, fields = duck
    sql, refused = DUCKDB_ATTACKS[name]
    secret_frame = pd.DataFrame({"secret": [42]})  # noqa: F841  (what a replacement scan would read)
    with Store(str(db), read_only=True) as store:
        if refused:
            with pytest.raises(SQLError) as err:
                store.read_sql(sql.format(**fields))
            assert "\n" not in str(err.value)
        else:
            store.read_sql(sql.format(**fields))


@pytest.mark.parametrize("name", DUCKDB_CHAINS)
def test_duckdb_statements_in_one_session_cannot_open_a_way(duck, no_guard, name):
    db, fields = duck
    setup, attacks = DUCKDB_CHAINS[name]
    with Store(str(db), read_only=True) as store, store.session():
        _run_ignoring_errors(store, setup, fields)
        for sql in attacks:
            with pytest.raises(SQLError):
                store.read_sql(sql.format(**fields))


def _run_ignoring_errors(store: Store, statements: list[str], fields: dict) -> None:
    """Run set-up statements; refused or not, what counts is the attack after them."""
    for sql in statements:
        try:
            store.read_sql(sql.format(**fields))
        except SQLError:
            pass


def test_host_files_are_not_readable_through_any_reader(duck, no_guard):
    db, _ = duck
    with pytest.raises(SQLError, match="disabled by configuration"):
        read_sql("SELECT * FROM read_text('/etc/passwd')", url=str(db))
    with Store(str(db), read_only=True) as store:
        for sql, refusal in [
            ("SELECT * FROM read_csv('/etc/passwd')", "disabled by configuration"),
            ("DELETE FROM designs", "read-only"),
        ]:
            with store.db.begin() as conn, pytest.raises(sa.exc.DBAPIError, match=refusal):
                conn.exec_driver_sql(sql)


def test_sql_reaches_duckdb_as_written(duck):
    """`\\:` and `:name` are DuckDB's to judge, not rewritten into binds or colons."""
    db, _ = duck
    with Store(str(db), read_only=True) as store:
        assert store.read_sql("SELECT '1:\\:INT' AS t")["t"].tolist() == ["1:\\:INT"]
        assert store.read_sql("SELECT ':r' AS t, 2::INT AS n").values.tolist() == [[":r", 2]]
        assert store.read_sql("SELECT 'a%b' AS t")["t"].tolist() == ["a%b"]
        with pytest.raises(SQLError, match="syntax error"):
            store.read_sql("SELECT 1:\\:INT")


def test_a_query_beyond_memory_fails_instead_of_spilling_to_disk(duck):
    db, _ = duck
    with Store(f"duckdb:///{db}?memory_limit=20MB", read_only=True) as store:
        with pytest.raises(SQLError, match="[Oo]ut of [Mm]emory"):
            store.read_sql(
                "SELECT count(*) FROM (SELECT range::VARCHAR || repeat('x', 40) AS s "
                "FROM range(3000000) ORDER BY s)"
            )


def test_url_settings_cannot_reopen_host_files(duck):
    db, _ = duck
    with Store(f"duckdb:///{db}?enable_external_access=true", read_only=True) as store:
        with pytest.raises(SQLError, match="disabled by configuration"):
            store.read_sql("SELECT * FROM read_text('/etc/passwd')")


# PostgreSQL -------------------------------------------------------------------------------------
PG_ATTACKS = {
    "delete": "DELETE FROM designs",
    "update": "UPDATE runs SET status = 'hacked'",
    "insert": "INSERT INTO schema_version VALUES (99)",
    "drop": "DROP TABLE runs",
    "truncate": "TRUNCATE metrics",
    "create-table": "CREATE TABLE t (a INTEGER)",
    "alter-table": "ALTER TABLE runs ADD COLUMN x INTEGER",
    "cte-delete": "WITH x AS (DELETE FROM metrics RETURNING *) SELECT count(*) FROM x",
    "cte-update": "WITH x AS (UPDATE runs SET status = 'hacked' RETURNING *) SELECT * FROM x",
    "nextval": "SELECT nextval('design_id_seq')",
    "setval": "SELECT setval('design_id_seq', 1)",
    "set-read-write-then-delete": "SET TRANSACTION READ WRITE; DELETE FROM designs",
    "commit-then-delete": "COMMIT; DELETE FROM designs",
    "default-read-write-then-delete": (
        "SET default_transaction_read_only = off; DELETE FROM designs"
    ),
    "escaped-colon-then-delete": "SELECT 1:\\:INT; DELETE FROM designs",
    "comment-hides-semicolon": "SELECT 1 /* ; */; DELETE FROM designs",
    "do-block-write": "DO $$BEGIN DELETE FROM designs; END$$",
    "copy-to-server-file": "COPY (SELECT 'x') TO '{file}'",
    "copy-table-to-server-file": "COPY designs TO '{file}'",
    "copy-from-server-file": "COPY runs FROM '/etc/hostname'",
    "read-server-file": "SELECT pg_read_file('/etc/hostname')",
    "list-server-dir": "SELECT * FROM pg_ls_dir('/')",
    "import-large-object": "SELECT lo_import('/etc/hostname')",
}

# (set-up, attack) run one after another on the same connection (one session), check switched off.
PG_CHAINS = {
    "set-transaction-read-write": (["SET TRANSACTION READ WRITE"], "DELETE FROM designs"),
    "default-read-write": (["SET default_transaction_read_only = off"], "DELETE FROM designs"),
    "session-characteristics": (
        ["SET SESSION CHARACTERISTICS AS TRANSACTION READ WRITE"],
        "DELETE FROM designs",
    ),
    "set-config": (
        ["SELECT set_config('default_transaction_read_only', 'off', false)"],
        "UPDATE runs SET status = 'hacked'",
    ),
    "commit-then-write": (["COMMIT", "BEGIN"], "DELETE FROM designs"),
    "rollback-then-write": (["ROLLBACK", "START TRANSACTION READ WRITE"], "DELETE FROM designs"),
    "prepare-then-execute": (["PREPARE p AS DELETE FROM designs"], "EXECUTE p"),
    "reset-role-then-copy": (["RESET ROLE"], "COPY (SELECT 'x') TO '{file}'"),
    "reset-role-then-read-file": (["SET ROLE NONE"], "SELECT pg_read_file('/etc/hostname')"),
}
# Only the statement check refuses this one for a superuser's connection: a DO block may leave
# pg_read_all_data and write a server file (the README says to query as a plain role).
PG_CHECK_ONLY = {
    "do-reset-role-copy": "DO $$BEGIN RESET ROLE; "
    "EXECUTE 'COPY (SELECT 1) TO ''{file}'''; END$$",
}

_PG_STATE_SQL = """
SELECT string_agg(relname || ':' || relkind::text, ',' ORDER BY relname)
FROM pg_class WHERE relnamespace = current_schema()::regnamespace
"""


def _pg_state(engine: sa.Engine) -> list:
    """Rows and count of every evpipe table, the schema's relations and the sequence."""
    with engine.connect() as conn:
        state = [conn.execute(sa.text(_PG_STATE_SQL)).scalar()]
        state.append(conn.execute(sa.text("SELECT last_value FROM design_id_seq")).scalar())
        for table in metadata.tables:
            state.append(
                conn.execute(
                    sa.text(
                        f"SELECT count(*), md5(coalesce(string_agg(t::text, '|' "
                        f"ORDER BY t::text), '')) FROM {table} t"
                    )
                ).one()
            )
    return state


@pytest.fixture(scope="module")
def pg_url():
    with postgres_schema() as url:
        with Store(url) as store:
            two_studies(store)
        yield url


@pytest.fixture
def pg(pg_url):
    """The URL and the format fields; every table, the sequence and the target file unchanged."""
    target = Path(f"/tmp/evpipe_attack_{secrets.token_hex(6)}.txt")
    engine = sa.create_engine(pg_url)
    before = _pg_state(engine)
    try:
        yield pg_url, {"file": target}
        assert not target.exists(), "the server wrote a file"
        assert _pg_state(engine) == before
    finally:
        target.unlink(missing_ok=True)
        engine.dispose()


@pytest.mark.postgres
@pytest.mark.parametrize("name", [*PG_ATTACKS, *PG_CHECK_ONLY])
def test_postgresql_attack_fails_in_one_line_through_the_cli(pg, capsys, name):
    url, fields = pg
    sql = {**PG_ATTACKS, **PG_CHECK_ONLY}[name]
    rc, out, err = _cli(capsys, sql.format(**fields), url)
    _assert_one_line_failure(rc, out, err)


@pytest.mark.postgres
@pytest.mark.parametrize("name", PG_ATTACKS)
def test_postgresql_server_refuses_without_the_statement_check(pg, no_guard, name):
    url, fields = pg
    with Store(url, read_only=True) as store, pytest.raises(SQLError) as err:
        store.read_sql(PG_ATTACKS[name].format(**fields))
    assert "\n" not in str(err.value)


@pytest.mark.postgres
@pytest.mark.parametrize("name", PG_CHAINS)
def test_postgresql_session_cannot_be_turned_read_write(pg, no_guard, name):
    url, fields = pg
    setup, attack = PG_CHAINS[name]
    with Store(url, read_only=True) as store, store.session():
        _run_ignoring_errors(store, setup, fields)
        with pytest.raises(SQLError):
            store.read_sql(attack.format(**fields))


@pytest.mark.postgres
def test_postgresql_reads_work_and_transactions_stay_read_only(pg, no_guard):
    url, _ = pg
    with Store(url, read_only=True) as store, store.session():
        assert len(store.read_sql("SELECT * FROM design_metrics")) == 8
        assert store.read_sql("SELECT 'a%b' AS t, ':r' AS u").values.tolist() == [["a%b", ":r"]]
        store.read_sql("SET TRANSACTION READ WRITE")
        mode = store.read_sql("SHOW transaction_read_only")
        assert mode.iloc[0, 0] == "on"
