"""Refuse SQL that could write, before it reaches a read-only connection.

A read-only DuckDB connection still lets ATTACH open another file for writing and COPY write
files, so statements are classified with DuckDB's own parser and only a single SELECT (which
includes WITH, FROM-first, VALUES, DESCRIBE, SHOW and SUMMARIZE) is let through. SQL DuckDB cannot
parse (PostgreSQL-only syntax) is let through only if it starts like a query; PostgreSQL
connections of a read-only Store are additionally read-only transactions.
"""

import re

import duckdb

from evpipe.errors import ReadOnlyError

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
