"""Connections to the results database under an inter-process lock.

DuckDB admits one process at a time on a file (a read-only opener is refused too while a writer
holds it). So evpipe never keeps a DuckDB file open: a *session* takes the OS file lock
`<db file>.lock` (released by the kernel even when the holder is killed), opens the file, runs one
or more transactions and closes the file again before releasing the lock. Every `begin()` outside
a session is a session of one transaction. Waiting for the lock is bounded by `lock_timeout_s`.

A writing `Database` opens a file by an ATTACH to a DuckDB instance kept in memory for it (a few
ms), not a new instance per session (~15 ms); DETACH closes the file and releases DuckDB's own
lock on it, so other processes can open it. Server databases (PostgreSQL) handle concurrency
themselves and keep a normal connection pool; a session holds one pooled connection.

A read-only `Database` is read-only by its connections, whatever SQL they are given: a DuckDB file
is opened by a DuckDB instance of its own per session, read-only, with host-file access, extension
installs and spilling to disk off and its configuration locked (READ_ONLY_DUCKDB_CONFIG); a
PostgreSQL connection runs every transaction READ ONLY (psycopg's `read_only`) and rolls it back,
and a superuser's session runs as the predefined role `pg_read_all_data`, which may read every
table but no server file.
"""

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import duckdb
import sqlalchemy as sa
from filelock import FileLock, Timeout
from sqlalchemy.pool import NullPool, StaticPool

from evpipe.errors import StoreBusy, StoreError

DEFAULT_URL = "duckdb:///runs/evpipe.duckdb"
DEFAULT_LOCK_TIMEOUT_S = 120.0
_RETRY_S = 0.1
_ALIAS = "evpipe"  # catalog name of an attached DuckDB file (views bind inside their own catalog)
_HEADER_BYTES = 16  # a DuckDB file starts with 8 bytes of checksum and the magic "DUCK"
_URL_FORMS = (
    "give a DuckDB file path, duckdb:///<file> or postgresql+psycopg://user@host:5432/dbname"
)
# what DuckDB says when another process holds the file (worth waiting for)
_DUCKDB_LOCKED = "could not set lock on file"
_INTERRUPTED = "Query interrupted"  # DuckDB's RuntimeError when Ctrl-C stops a statement

# Settings of a read-only DuckDB connection, fixed when it opens, before any user SQL runs.
READ_ONLY_DUCKDB_CONFIG = {
    # no host files: read_csv/read_text/read_blob/glob, COPY, EXPORT, ATTACH, LOAD of a file
    "enable_external_access": False,
    "autoinstall_known_extensions": False,
    "autoload_known_extensions": False,
    "temp_directory": "",  # never spill to disk: a query beyond memory_limit fails instead
    "lock_configuration": True,  # no SET, RESET or PRAGMA can change the settings above
}


def normalize_url(url_or_path: str) -> str:
    """Accept a SQLAlchemy URL or a plain path to a DuckDB file."""
    text = str(url_or_path)
    if "://" in text:
        return text
    return "duckdb:///" + text


def parse_url(url_or_path) -> sa.URL:
    """The SQLAlchemy URL of a database given as a URL or a DuckDB file path; StoreError (one
    line saying what is allowed) for an empty or malformed one, or one naming no DuckDB file."""
    text = "" if url_or_path is None else str(url_or_path).strip()
    if not text:
        raise StoreError(f"database URL {text!r} is empty; {_URL_FORMS}")
    try:
        url = sa.make_url(normalize_url(text))
    except sa.exc.ArgumentError:
        raise StoreError(f"database URL {text!r} is not a URL; {_URL_FORMS}") from None
    if url.get_backend_name() == "duckdb" and not url.database:
        raise StoreError(f"database URL {text!r} names no DuckDB file; {_URL_FORMS}")
    return url


def duckdb_file_problem(path: Path) -> str | None:
    """Why the existing `path` cannot be a DuckDB database file, or None if it may be one."""
    if path.is_dir():
        return "is a directory, not a DuckDB database file"
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
    except OSError as exc:
        return f"cannot be read: {exc.strerror}"
    if head.startswith(b"SQLite format 3\0"):
        return "is a SQLite database; evpipe stores into DuckDB files or PostgreSQL"
    if len(head) < _HEADER_BYTES or head[8:12] != b"DUCK":
        return f"is not a DuckDB database file ({len(head)}-byte start without DuckDB's magic)"
    return None


class Database:
    """An engine plus the locking discipline that fits its backend."""

    def __init__(
        self, url: str, read_only: bool = False, lock_timeout_s: float = DEFAULT_LOCK_TIMEOUT_S
    ):
        self.url = parse_url(url)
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
        # one DuckDB connection serves every thread, so sessions of threads take turns
        self._threads = threading.RLock()
        self._session = threading.local()
        self._file_id: tuple[int, int] | None = None  # (device, inode) of the file first opened
        try:
            self.engine = self._create_engine()
        except sa.exc.NoSuchModuleError:
            raise StoreError(
                f"database URL {self.label}: unknown kind {self.dialect!r}; {_URL_FORMS}"
            ) from None
        except ModuleNotFoundError as exc:
            raise StoreError(
                f"database URL {self.label}: its driver {exc.name!r} is not installed (evpipe "
                f"brings those of DuckDB and PostgreSQL); {_URL_FORMS}"
            ) from None

    @property
    def _attaches(self) -> bool:
        """Whether sessions ATTACH the file to a kept in-memory instance (a writing Database)."""
        return self.path is not None and not self.read_only

    def _create_engine(self) -> sa.Engine:
        if self.dialect == "duckdb" and self.read_only and self.path is not None:
            # the URL's own settings may not override the read-only ones
            config = {**self.url.query, **READ_ONLY_DUCKDB_CONFIG}
            return sa.create_engine(
                self.url.set(query={}),
                poolclass=NullPool,  # closing the session's connection closes the file
                connect_args={"read_only": True, "config": config},
            )
        if self.dialect == "duckdb":
            url = self.url.set(database=":memory:") if self._attaches else self.url
            return sa.create_engine(url, poolclass=StaticPool)
        if self.read_only and self.dialect == "postgresql":
            options = f"{self.url.query.get('options', '')} -c default_transaction_read_only=on"
            engine = sa.create_engine(self.url, connect_args={"options": options.strip()})
            sa.event.listen(engine, "connect", _read_only_postgresql)
            return engine
        return sa.create_engine(self.url)

    @property
    def label(self) -> str:
        """What to call the database in messages (the file path, or the URL without password)."""
        return str(self.path) if self.path else self.url.render_as_string(hide_password=True)

    def exists(self) -> bool:
        """False only for a database file that has not been created yet."""
        return self.path is None or self.path.exists()

    @property
    def in_session(self) -> bool:
        """Whether this thread holds a session (and so, for a file, the lock)."""
        return getattr(self._session, "conn", None) is not None

    @contextmanager
    def session(self) -> Iterator[sa.Connection]:
        """One connection for several transactions, the file lock held throughout.

        Nested sessions (and `begin()` inside one) reuse the outer session's connection.
        """
        if self.in_session:
            yield self._session.conn
            return
        deadline = time.monotonic() + self.lock_timeout_s
        with self._exclusive():
            conn = self._connect(deadline)
            self._session.conn = conn
            try:
                yield conn
            except RuntimeError as exc:
                if str(exc) == _INTERRUPTED:  # Ctrl-C inside a DuckDB statement
                    raise KeyboardInterrupt from exc
                raise
            except sa.exc.DBAPIError as exc:
                if isinstance(exc, _BUGS):
                    raise
                raise StoreError(f"database {self.label}: {first_line(exc.orig)}") from None
            finally:
                self._session.conn = None
                self._disconnect(conn)

    @contextmanager
    def begin(self) -> Iterator[sa.Connection]:
        """One transaction (in the current session, or a session of its own); commits unless it
        raises. A read-only Database always rolls back, so no statement's effect on the session
        (a SET) outlives its transaction."""
        with self.session() as conn:
            if not self.read_only:
                with conn.begin():
                    yield conn
                return
            transaction = conn.begin()
            try:
                yield conn
            finally:
                transaction.rollback()

    def dispose(self) -> None:
        self.engine.dispose()

    @contextmanager
    def _exclusive(self) -> Iterator[None]:
        if self.dialect != "duckdb":
            yield
            return
        with self._threads, self._locked():
            yield

    @contextmanager
    def _locked(self) -> Iterator[None]:
        if self._lock is None:
            yield
            return
        if not self.read_only:
            self._prepare_lock_file()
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

    def _prepare_lock_file(self) -> None:
        """Create the file's folder and lock file, so that a place evpipe may not write to fails
        at once (filelock would wait the whole lock timeout for it)."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            open(self._lock.lock_file, "a").close()
        except OSError as exc:
            raise StoreError(
                f"database {self.label}: cannot create {exc.filename or self._lock.lock_file}: "
                f"{exc.strerror} (choose a db.url in a folder you may write to)"
            ) from None

    def _connect(self, deadline: float) -> sa.Connection:
        """Connect (for a file: attach it), retrying while a process outside our lock (a duckdb
        shell) holds the file."""
        while True:
            try:
                return self._open()
            except (sa.exc.DBAPIError, duckdb.Error) as exc:
                self._give_up(first_line(getattr(exc, "orig", exc)), deadline)

    def _open(self) -> sa.Connection:
        if self.path is not None:
            self._check_file()
        conn = self.engine.connect()
        if self._attaches:
            try:
                self._attach(conn)
            except BaseException:
                conn.close()
                raise
        return conn

    def _check_file(self) -> None:
        """Refuse a file that is not a DuckDB database, and (when writing) a file that is no
        longer the one this Database first opened: moved, deleted or replaced while in use."""
        exists = self.path.exists()
        problem = duckdb_file_problem(self.path) if exists else None
        if problem:
            raise StoreError(f"database {self.label} {problem}")
        if not self._attaches:
            return
        if self._file_id is not None:
            stat = self.path.stat() if exists else None
            if stat is None or (stat.st_dev, stat.st_ino) != self._file_id:
                raise StoreError(
                    f"database {self.label} was moved, deleted or replaced while in use; its "
                    "running runs are marked 'interrupted' when evpipe next opens it to write"
                )

    def _give_up(self, reason: str, deadline: float) -> None:
        """Raise unless the failure is a lock that may still be released before the deadline."""
        if _DUCKDB_LOCKED not in reason.lower():
            raise StoreError(f"database {self.label} cannot be opened: {reason}") from None
        if time.monotonic() > deadline:
            raise StoreBusy(f"database {self.label} stayed locked: {reason}") from None
        time.sleep(_RETRY_S)

    def _attach(self, conn: sa.Connection) -> None:
        raw = conn.connection.driver_connection
        raw.execute(f"DETACH DATABASE IF EXISTS {_ALIAS}")  # left over by an interrupted DETACH
        mode = " (READ_ONLY)" if self.read_only else ""
        raw.execute(f"ATTACH {_literal(str(self.path))} AS {_ALIAS}{mode}")
        raw.execute(f"USE {_ALIAS}")
        if self._file_id is None:
            stat = self.path.stat()
            self._file_id = (stat.st_dev, stat.st_ino)

    def _disconnect(self, conn: sa.Connection) -> None:
        try:
            if self._attaches and not conn.closed:
                raw = conn.connection.driver_connection
                raw.execute("USE memory")
                raw.execute(f"DETACH DATABASE IF EXISTS {_ALIAS}")
        finally:
            conn.close()


_PG_LOGIN_ROLE_SQL = (  # superuser (and pg_read_all_data exists)? the search path, quoted
    "SELECT rolsuper AND to_regrole('pg_read_all_data') IS NOT NULL, "
    "(SELECT string_agg(quote_ident(name), ', ' ORDER BY k) "
    "FROM unnest(current_schemas(false)) WITH ORDINALITY AS s(name, k)) "
    "FROM pg_roles WHERE rolname = session_user"
)


def _read_only_postgresql(dbapi_conn, _record) -> None:
    """Make a new psycopg connection read-only for good: psycopg starts every transaction with
    BEGIN READ ONLY, and a superuser's session takes the role `pg_read_all_data` (reads every
    table, may not touch server files); the schema search path stays the one of the login role.
    A statement that resets the role is undone by the rollback that ends each transaction."""
    dbapi_conn.read_only = True
    with dbapi_conn.cursor() as cur:
        cur.execute(_PG_LOGIN_ROLE_SQL)
        drop_privileges, search_path = cur.fetchone() or (False, None)
        if drop_privileges:
            if search_path:
                cur.execute(f"SET search_path TO {search_path}")
            cur.execute("SET ROLE pg_read_all_data")
    dbapi_conn.commit()


def _literal(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


# driver errors that point at evpipe's own SQL; any other (a damaged file, a lost server) is a
# StoreError the user can act on
_BUGS = (sa.exc.ProgrammingError, sa.exc.IntegrityError, sa.exc.DataError)


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type name if it has none)."""
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
