"""The read-only query path: a friendly refusal of writing SQL, then one statement as written.

What makes a read-only `Store` read-only is its connection (evpipe.db.engine): DuckDB opens the
file read-only with host-file access off and its configuration locked, PostgreSQL runs read-only
transactions. `check_read_only` only gives a clear message before that: it classifies statements
with DuckDB's own parser and lets through a single SELECT (which includes WITH, FROM-first,
VALUES, DESCRIBE, SHOW and SUMMARIZE); SQL DuckDB cannot parse (PostgreSQL-only syntax) is let
through if it starts like a query, for the server to judge.

`run_statement` hands the SQL to the driver exactly as written (no bind-parameter rewriting, so
`\\:` stays `\\:`), and exactly one statement of it: DuckDB executes the one statement its parser
found, PostgreSQL gets it through the extended protocol, which refuses several statements.
"""

import re

import duckdb
import sqlalchemy as sa

from evpipe.db.engine import first_line
from evpipe.errors import ReadOnlyError, SQLError

_QUERY_START = re.compile(r"^\s*\(*\s*(select|with|values|table)\b", re.IGNORECASE)
_COMMENT = re.compile(r"--[^\n]*|/\*.*?\*/", re.DOTALL)


def check_read_only(sql: str) -> None:
    """Raise ReadOnlyError unless `sql` is exactly one read-only query."""
    try:
        kinds = [st.type.name for st in duckdb.extract_statements(sql)]
    except duckdb.Error:
        if not _QUERY_START.match(_COMMENT.sub(" ", sql)):
            raise ReadOnlyError(
                "refused: only a single SELECT query is allowed (the database is opened read-only)"
            ) from None
        return
    if len(kinds) != 1:
        raise ReadOnlyError(
            f"refused: {len(kinds)} statements given; run exactly one SELECT query at a time"
        )
    if kinds[0] != "SELECT":
        raise ReadOnlyError(
            f"refused: {kinds[0]} statement; the database is opened read-only and only SELECT "
            "queries (WITH, FROM, VALUES, DESCRIBE, SHOW, SUMMARIZE) are allowed"
        )


def run_statement(conn: sa.Connection, sql: str) -> tuple[list[str], list[tuple]]:
    """Column names and rows of one SQL statement run as written ([] and [] if it returns none).

    Raises SQLError for anything but exactly one statement, and for the database's errors.
    """
    try:
        if conn.dialect.name == "duckdb":
            return _run_duckdb(conn.connection.driver_connection, sql)
        if conn.dialect.name == "postgresql":
            return _run_postgresql(conn.connection.driver_connection, sql)
        result = conn.execution_options(no_parameters=True).exec_driver_sql(sql)
        return (list(result.keys()), result.fetchall()) if result.returns_rows else ([], [])
    except duckdb.Error as exc:
        raise SQLError(first_line(exc)) from None
    except sa.exc.DBAPIError as exc:
        raise SQLError(first_line(exc.orig)) from None
    except Exception as exc:  # the PostgreSQL driver's errors (psycopg is an optional extra)
        if type(exc).__module__.split(".")[0] != "psycopg":
            raise
        raise SQLError(first_line(exc)) from None


def _run_duckdb(raw, sql: str) -> tuple[list[str], list[tuple]]:
    statements = duckdb.extract_statements(sql)
    if len(statements) != 1:
        raise SQLError(f"{len(statements)} statements given; exactly one is run per call")
    return _rows(raw.execute(statements[0]))


def _run_postgresql(raw, sql: str) -> tuple[list[str], list[tuple]]:
    with raw.cursor() as cursor:
        cursor.execute(sql, prepare=True)  # prepared: the extended protocol, one statement
        return _rows(cursor)


def _rows(cursor) -> tuple[list[str], list[tuple]]:
    if cursor.description is None:
        return [], []
    return [d[0] for d in cursor.description], cursor.fetchall()
