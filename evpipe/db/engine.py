"""Connections to the results database under an inter-process lock.

DuckDB admits one process at a time on a file (a read-only opener is refused too while a writer
holds it). So for a file database every operation opens a connection, runs one transaction and
closes it again, all while holding `<db file>.lock` (an OS file lock, released by the kernel even
when the holder is killed). Waiting for the lock is bounded by `lock_timeout_s`. Server databases
(PostgreSQL) handle concurrency themselves and keep a normal connection pool.
"""

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import sqlalchemy as sa
from filelock import FileLock, Timeout
from sqlalchemy.pool import NullPool, StaticPool

DEFAULT_URL = "duckdb:///runs/evpipe.duckdb"
DEFAULT_LOCK_TIMEOUT_S = 120.0
_RETRY_S = 0.1


class StoreError(RuntimeError):
    """A results-database problem the user can act on (message is one line)."""


class StoreBusy(StoreError):
    """The database stayed locked by another process for longer than the lock timeout."""


def normalize_url(url_or_path: str) -> str:
    """Accept a SQLAlchemy URL or a plain path to a DuckDB file."""
    text = str(url_or_path)
    if "://" in text:
        return text
    return "duckdb:///" + text


class Database:
    """An engine plus the locking discipline that fits its backend."""

    def __init__(
        self, url: str, read_only: bool = False, lock_timeout_s: float = DEFAULT_LOCK_TIMEOUT_S
    ):
        self.url = sa.make_url(normalize_url(url))
        self.read_only = read_only
        self.lock_timeout_s = float(lock_timeout_s)
        self.dialect = self.url.get_backend_name()
        database = self.url.database or ""
        self.in_memory = self.dialect == "duckdb" and database in ("", ":memory:")
        self.path = None
        if self.dialect == "duckdb" and not self.in_memory:
            # absolute, so a later chdir (Hydra job.chdir) cannot switch to another file
            self.path = Path(database).expanduser().resolve()
            self.url = self.url.set(database=str(self.path))
        self._lock = (
            FileLock(f"{self.path}.lock", timeout=self.lock_timeout_s) if self.path else None
        )
        self.engine = sa.create_engine(self.url, **self._engine_args())

    def _engine_args(self) -> dict:
        if self.in_memory:
            return {"poolclass": StaticPool}
        if self.path is not None:
            args = {"read_only": True} if self.read_only else {}
            return {"poolclass": NullPool, "connect_args": args}
        if self.read_only and self.dialect == "postgresql":
            options = f"{self.url.query.get('options', '')} -c default_transaction_read_only=on"
            return {"connect_args": {"options": options.strip()}}
        return {}

    @property
    def label(self) -> str:
        """What to call the database in messages (the file path, or the URL without password)."""
        return str(self.path) if self.path else self.url.render_as_string(hide_password=True)

    def exists(self) -> bool:
        """False only for a database file that has not been created yet."""
        return self.path is None or self.path.exists()

    @contextmanager
    def begin(self) -> Iterator[sa.Connection]:
        """One transaction on a fresh connection, under the file lock; commits unless it raises."""
        deadline = time.monotonic() + self.lock_timeout_s
        with self._locked():
            conn = self._connect(deadline)
            try:
                with conn.begin():
                    yield conn
            finally:
                conn.close()

    def dispose(self) -> None:
        self.engine.dispose()

    @contextmanager
    def _locked(self) -> Iterator[None]:
        if self._lock is None:
            yield
            return
        if not self.read_only:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire()
        except Timeout:
            raise StoreBusy(
                f"database {self.label} is busy: no lock on {self._lock.lock_file} within "
                f"{self.lock_timeout_s:g} s (raise db.lock_timeout_s or retry later)"
            ) from None
        except OSError:  # lock file not creatable (read-only directory): rely on retries alone
            yield
            return
        try:
            yield
        finally:
            self._lock.release()

    def _connect(self, deadline: float) -> sa.Connection:
        """Connect, retrying while a process outside our lock (a duckdb shell) holds the file."""
        while True:
            try:
                return self.engine.connect()
            except sa.exc.DBAPIError as exc:
                reason = _first_line(exc.orig)
                if "lock" not in reason.lower():
                    raise StoreError(f"database {self.label} cannot be opened: {reason}") from None
                if time.monotonic() > deadline:
                    raise StoreBusy(f"database {self.label} stayed locked: {reason}") from None
                time.sleep(_RETRY_S)


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
