"""Results database: every evaluated design, queryable with SQL across runs.

`Store` is the read/write API; `read_sql`, `designs` and `metrics` are read-only helpers for
analysis that open the database, run one query and close it again.
"""

import pandas as pd

from evpipe.db.engine import DEFAULT_LOCK_TIMEOUT_S, DEFAULT_URL
from evpipe.db.guard import check_read_only
from evpipe.db.identity import params_json
from evpipe.db.schema import CONTRACT_PAIRS, SCHEMA_VERSION
from evpipe.db.store import Store
from evpipe.errors import ReadOnlyError, SchemaError, SQLError, StoreBusy, StoreError

__all__ = [
    "CONTRACT_PAIRS",
    "DEFAULT_LOCK_TIMEOUT_S",
    "DEFAULT_URL",
    "ReadOnlyError",
    "SCHEMA_VERSION",
    "SQLError",
    "SchemaError",
    "Store",
    "StoreBusy",
    "StoreError",
    "check_read_only",
    "designs",
    "metrics",
    "params_json",
    "read_sql",
]


def read_sql(sql: str, params=None, url: str = DEFAULT_URL) -> pd.DataFrame:
    """Rows of one SQL query on the database at `url` (opened read-only)."""
    with Store(url, read_only=True) as store:
        return store.read_sql(sql, params)


def designs(run_id: str | None = None, url: str = DEFAULT_URL) -> pd.DataFrame:
    """designs rows of one run (or all runs)."""
    with Store(url, read_only=True) as store:
        return store.designs(run_id)


def metrics(run_id: str | None = None, wide: bool = False, url: str = DEFAULT_URL) -> pd.DataFrame:
    """Metrics of one run (or all), long or wide (`<scenario>.<metric>` columns)."""
    with Store(url, read_only=True) as store:
        return store.metrics(run_id, wide=wide)
