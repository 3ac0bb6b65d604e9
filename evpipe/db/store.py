"""`Store`: the results database API used by runs, the optimiser, reports and users."""

import datetime as dt
import json
import logging
import math
import os
import secrets
import socket
import subprocess
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import sqlalchemy as sa

from evpipe import __version__
from evpipe.contract import ALIASES, INTEGER_ALIASES, MODES
from evpipe.db import schema as s
from evpipe.db.engine import DEFAULT_LOCK_TIMEOUT_S, DEFAULT_URL, Database, first_line
from evpipe.db.guard import check_read_only, run_statement
from evpipe.db.identity import DESIGN_KEYS, CacheIndex, design_keys, key_tuples
from evpipe.errors import SchemaError, SQLError, StoreError

log = logging.getLogger(__name__)

_REQUIRED_DESIGN_COLUMNS = (*ALIASES, "model_hash", "status", "battery_mass_kg")
# besides `params` (dict of the other varied parameters, read by design_keys)
_OPTIONAL_DESIGN_COLUMNS = ("failure_reason", "feasible", "constraint_violation", "cached_from")
_PG_SCHEMA_LOCK_KEY = 0x65767069  # serialises schema creation between PostgreSQL clients
_PID_START_SLACK_S = 2.0


def utc_now() -> dt.datetime:
    """Naive UTC timestamp, as stored in TIMESTAMP columns."""
    return dt.datetime.now(dt.UTC).replace(tzinfo=None)


def new_run_id() -> str:
    """'YYYYmmdd-HHMMSS-xxxxxx': UTC start time plus 24 random bits, sortable by time."""
    return f"{utc_now():%Y%m%d-%H%M%S}-{secrets.token_hex(3)}"


def _git_commit() -> str | None:
    """Commit of the evpipe source checkout, if it is one."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def _pid_alive(pid: int, started_at: dt.datetime) -> bool:
    """Whether `pid` on this host is still the process that started a run at `started_at`.

    A zombie counts as dead, and so does a process started after the run (a reused pid).
    """
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        boot_s = next(
            int(line.split()[1])
            for line in Path("/proc/stat").read_text().splitlines()
            if line.startswith("btime")
        )
    except (OSError, StopIteration, IndexError, ValueError):
        return True
    start_s = boot_s + int(stat[19]) / os.sysconf("SC_CLK_TCK")
    run_s = started_at.replace(tzinfo=dt.UTC).timestamp()
    return stat[0] != "Z" and start_s <= run_s + _PID_START_SLACK_S


def _records(frame: pd.DataFrame) -> list[dict]:
    """Rows as dicts of plain Python values, NA -> None."""
    obj = frame.astype(object)
    return obj.where(frame.notna(), None).to_dict("records")


def _bulk_insert(conn: sa.Connection, table: sa.Table, frame: pd.DataFrame) -> None:
    """Insert a DataFrame inside the open transaction; DuckDB reads it directly (much faster)."""
    columns = [c.name for c in table.columns if c.name in frame.columns]
    if conn.dialect.name != "duckdb":
        conn.execute(table.insert(), _records(frame[columns]))
        return
    _evpipe_rows = frame[columns]  # noqa: F841  (read by DuckDB's scan of local DataFrames)
    names = ", ".join(columns)
    conn.connection.driver_connection.execute(
        f"INSERT INTO {table.name} ({names}) SELECT {names} FROM _evpipe_rows"
    )


def _text_codes(values: pd.Series) -> pd.Categorical:
    """Text values as a Categorical: DuckDB scans codes much faster than Python strings."""
    if isinstance(values.dtype, pd.CategoricalDtype):
        return values.cat.rename_categories(values.cat.categories.astype(str)).array
    return pd.Categorical(values.astype(str))


def _is_sequence(value) -> bool:
    """A per-row list or array (not one value for the whole batch)."""
    return isinstance(value, Sequence | np.ndarray | pd.Series) and not isinstance(value, str)


def _frame(result: sa.CursorResult, dtypes: Mapping[str, str] | None = None) -> pd.DataFrame:
    """Rows of a result as a DataFrame, columns cast to `dtypes`.

    With dtypes given, a DuckDB result is fetched as a frame by DuckDB itself (some 20x faster
    than building it from Python tuples); the casts make both paths give the same frame.
    """
    if dtypes is not None and result.dialect.name == "duckdb":
        frame = result.cursor.fetch_df()
    else:
        frame = pd.DataFrame(result.fetchall(), columns=list(result.keys()))
    present = {c: t for c, t in (dtypes or {}).items() if c in frame.columns}
    return frame.astype(present) if present else frame


_DESIGN_DTYPES = {
    "design_id": "int64",
    "generation": "Int64",
    **{a: "int64" if a in INTEGER_ALIASES else "float64" for a in ALIASES},
    "battery_mass_kg": "float64",
    "feasible": "boolean",
    "constraint_violation": "float64",
    "cached_from": "Int64",
}
_METRIC_DTYPES = {"design_id": "int64", "value": "float64"}


class Store:
    """Results database: runs, designs, metrics, traces, generations, pareto, selections.

    `Store(url)` opens (creating if needed) the database, checks its schema version and marks
    runs of this host whose process is gone as 'interrupted'. Every method is one transaction on
    a short-lived connection (or on the connection of a `session()`), so several processes can
    share one DuckDB file.
    """

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        read_only: bool = False,
        lock_timeout_s: float = DEFAULT_LOCK_TIMEOUT_S,
    ):
        self.db = Database(url, read_only=read_only, lock_timeout_s=lock_timeout_s)
        self.read_only = read_only
        self._known_runs: set[str] = set()
        if read_only and not self.db.exists():
            raise StoreError(f"no evpipe database at {self.db.label}")
        with self.db.begin() as conn:
            self._check_schema(conn)
            self.interrupted_runs = [] if read_only else self._mark_dead_runs(conn)

    @classmethod
    def from_config(cls, db_cfg, read_only: bool = False) -> "Store":
        """Store for the `db` config group (url, lock_timeout_s)."""
        timeout = db_cfg.get("lock_timeout_s", DEFAULT_LOCK_TIMEOUT_S)
        return cls(db_cfg.url, read_only=read_only, lock_timeout_s=timeout)

    def close(self) -> None:
        self.db.dispose()

    @contextmanager
    def session(self) -> Iterator["Store"]:
        """Run several Store calls on one connection: for a DuckDB file, one open of the file
        under its lock instead of one per call. Each call stays its own transaction. Other
        processes wait for the whole session, so keep slow work (simulation) out of it."""
        with self.db.session():
            yield self

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # schema ---------------------------------------------------------------------------------
    def _check_schema(self, conn: sa.Connection) -> None:
        if self.db.dialect == "postgresql" and not self.read_only:
            conn.execute(sa.text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_SCHEMA_LOCK_KEY})
        tables = set(
            conn.execute(
                sa.text(
                    "SELECT table_name FROM information_schema.tables "
                    "WHERE table_schema = current_schema()"
                )
            ).scalars()
        )
        if s.schema_version.name not in tables:
            ours = tables & (set(s.metadata.tables) | {s.VIEW_NAME})
            # a DuckDB file is evpipe's alone; a PostgreSQL schema may hold other tables too
            foreign = sorted(tables if self.db.path is not None else ours)
            if foreign or self.read_only:
                raise SchemaError(
                    f"{self.db.label} is not an evpipe database (no schema_version "
                    f"table{'; has ' + ', '.join(foreign[:5]) if foreign else ''}): use another "
                    "db.url"
                )
            self._create_schema(conn)
            return
        versions = conn.execute(sa.select(s.schema_version.c.version)).scalars().all()
        if len(versions) != 1:
            raise SchemaError(
                f"{self.db.label} has {len(versions)} schema_version rows, expected 1"
            )
        found = versions[0]
        if found > s.SCHEMA_VERSION:
            raise SchemaError(
                f"{self.db.label} has schema version {found}, newer than this "
                f"evpipe {__version__} (version {s.SCHEMA_VERSION}): upgrade evpipe "
                "or use another db.url"
            )
        if found < s.SCHEMA_VERSION:
            self._migrate(conn, found)

    def _migrate(self, conn: sa.Connection, found: int) -> None:
        """Upgrade a database of an older schema version in place (`schema.MIGRATIONS`)."""
        steps = range(found, s.SCHEMA_VERSION)
        if any(v not in s.MIGRATIONS for v in steps):
            raise SchemaError(
                f"{self.db.label} has schema version {found}; this evpipe "
                f"{__version__} needs version {s.SCHEMA_VERSION} and has no "
                "migration from it: use another db.url"
            )
        if self.read_only:
            raise SchemaError(
                f"{self.db.label} has schema version {found}; this evpipe {__version__} needs "
                f"version {s.SCHEMA_VERSION}: open it once for writing (any `python -m evpipe` "
                "run with this db.url) to upgrade it in place"
            )
        for version in steps:
            for table in s.MIGRATIONS[version]:
                table.create(conn, checkfirst=True)
        conn.execute(s.schema_version.update().values(version=s.SCHEMA_VERSION))
        log.info("upgraded %s from schema version %d to %d", self.db.label, found,
                 s.SCHEMA_VERSION)

    def _create_schema(self, conn: sa.Connection) -> None:
        s.metadata.create_all(conn, checkfirst=False)
        conn.execute(sa.text(s.design_metrics_view_sql()))
        conn.execute(s.schema_version.insert().values(version=s.SCHEMA_VERSION))

    def _mark_dead_runs(self, conn: sa.Connection) -> list[str]:
        rows = conn.execute(
            sa.select(s.runs.c.run_id, s.runs.c.pid, s.runs.c.started_at).where(
                s.runs.c.status == "running", s.runs.c.hostname == socket.gethostname()
            )
        ).all()
        dead = [r.run_id for r in rows if not _pid_alive(r.pid, r.started_at)]
        if dead:
            log.warning(
                "marked %d run(s) interrupted, their process is gone: %s",
                len(dead),
                ", ".join(dead),
            )
            conn.execute(
                s.runs.update().where(s.runs.c.run_id.in_(dead)).values(status="interrupted")
            )
        return dead

    # runs -----------------------------------------------------------------------------------
    def start_run(
        self,
        *,
        experiment: str,
        mode: str,
        seed: int | None,
        config_yaml: str,
        config_hash: str,
        overrides: Iterable[str] = (),
        output_dir: str | None = None,
        sweep_dir: str | None = None,
        job_num: int | None = None,
    ) -> str:
        """Record a new run with status 'running' (this process and host); returns its run_id."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if not experiment:
            raise ValueError("experiment (config key `name`) must be a non-empty string")
        run_id = new_run_id()
        row = dict(
            run_id=run_id,
            experiment=str(experiment),
            mode=mode,
            started_at=utc_now(),
            status="running",
            seed=None if seed is None else int(seed),
            config_yaml=config_yaml,
            config_hash=config_hash,
            overrides=json.dumps(list(overrides)),
            evpipe_version=__version__,
            git_commit=_git_commit(),
            hostname=socket.gethostname(),
            pid=os.getpid(),
            output_dir=None if output_dir is None else str(output_dir),
            sweep_dir=None if sweep_dir is None else str(sweep_dir),
            job_num=None if job_num is None else int(job_num),
        )
        with self.db.begin() as conn:
            conn.execute(s.runs.insert(), row)
        self._known_runs.add(run_id)
        return run_id

    def resume_run(self, run_id: str) -> None:
        """Mark an interrupted run as running again, owned by this process and host."""
        with self.db.begin() as conn:
            done = conn.execute(
                s.runs.update()
                .where(s.runs.c.run_id == run_id)
                .where(s.runs.c.status.in_(("interrupted", "failed")))
                .values(status="running", pid=os.getpid(), hostname=socket.gethostname(),
                        finished_at=None)
            )
            if done.rowcount == 0:
                raise StoreError(f"run {run_id!r}: not found or not interrupted; cannot resume it")

    def finish_run(self, run_id: str, status: str = "finished") -> None:
        """Set the final status ('finished', 'failed' or 'interrupted') and finish time."""
        if status not in s.RUN_STATUSES or status == "running":
            raise ValueError(f"run status must be finished, failed or interrupted, got {status!r}")
        with self.db.begin() as conn:
            done = conn.execute(
                s.runs.update()
                .where(s.runs.c.run_id == run_id)
                .values(status=status, finished_at=utc_now())
            )
            if done.rowcount == 0:
                raise StoreError(f"unknown run_id {run_id!r}")

    def run(self, run_id: str) -> dict:
        """The runs row of `run_id` as a dict."""
        with self.db.begin() as conn:
            row = conn.execute(s.runs.select().where(s.runs.c.run_id == run_id)).mappings().first()
        if row is None:
            raise StoreError(f"unknown run_id {run_id!r}")
        return dict(row)

    def latest_run(self, experiment: str | None = None, mode: str | None = None) -> str | None:
        """run_id of the most recently started run (optionally of one experiment/mode), or None."""
        query = (
            sa.select(s.runs.c.run_id)
            .order_by(s.runs.c.started_at.desc(), s.runs.c.run_id.desc())
            .limit(1)
        )
        if experiment is not None:
            query = query.where(s.runs.c.experiment == experiment)
        if mode is not None:
            query = query.where(s.runs.c.mode == mode)
        with self.db.begin() as conn:
            return conn.execute(query).scalar()

    # designs and metrics --------------------------------------------------------------------
    def write_designs(
        self,
        run_id: str,
        designs_wide: pd.DataFrame,
        metrics_long: pd.DataFrame,
        generation: int | Sequence[int | None] | None = None,
        design_ids: Sequence[int] | None = None,
    ) -> list[int]:
        """Store one batch of evaluated designs and their metrics in one transaction.

        `metrics_long.row` is the positional index into `designs_wide`; NaN values are not
        stored. `generation` is one for the batch or one per row (several generations written
        together); `design_ids` are ids taken before with `new_design_ids` (default: new ones).
        Returns the design_ids in row order.
        """
        rows = self._design_frame(designs_wide)
        values = self._metric_frame(metrics_long, len(rows))
        if rows.empty:
            return []
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            ids = (np.asarray(design_ids, dtype="int64") if design_ids is not None
                   else self._new_ids(conn, len(rows)))
            if len(ids) != len(rows):
                raise ValueError(f"{len(ids)} design_ids for {len(rows)} designs")
            rows.insert(0, "design_id", ids)
            rows.insert(1, "run_id", run_id)
            rows.insert(2, "generation", pd.array(
                generation if _is_sequence(generation) else [generation] * len(rows),
                dtype="Int64"))
            _bulk_insert(conn, s.designs, rows)
            if len(values):
                values.insert(0, "design_id", ids[values.pop("row").to_numpy()])
                _bulk_insert(conn, s.metrics, values)
        return ids.tolist()

    def new_design_ids(self, n: int) -> list[int]:
        """Take n new design_ids from the database's sequence, ascending (for `write_designs`)."""
        with self.db.begin() as conn:
            return self._new_ids(conn, n).tolist()

    @staticmethod
    def _new_ids(conn: sa.Connection, n: int) -> np.ndarray:
        if n <= 0:
            return np.empty(0, dtype="int64")
        query = f"SELECT nextval('{s.design_id_seq.name}') FROM generate_series(1, {int(n)})"
        return np.sort(np.asarray(conn.execute(sa.text(query)).scalars().all(), dtype="int64"))

    def _design_frame(self, frame: pd.DataFrame) -> pd.DataFrame:
        """The validated designs columns of a batch (without design_id, run_id, generation)."""
        missing = [c for c in _REQUIRED_DESIGN_COLUMNS if c not in frame.columns]
        if missing:
            raise ValueError(
                f"designs_wide lacks column(s) {missing}; required: "
                f"{', '.join(_REQUIRED_DESIGN_COLUMNS)}"
            )
        frame = frame.reset_index(drop=True)
        out = design_keys(frame)
        for col in _OPTIONAL_DESIGN_COLUMNS:
            out[col] = frame[col] if col in frame.columns else None
        out["model_hash"] = frame["model_hash"].astype(str)
        out["status"] = frame["status"]
        out["battery_mass_kg"] = pd.to_numeric(frame["battery_mass_kg"]).astype("float64")
        bad = ~out["status"].isin(s.DESIGN_STATUSES)
        if bad.any():
            raise ValueError(
                f"designs.status must be ok or failed, got {out['status'][bad].iloc[0]!r}"
            )
        failed = out["status"] == "failed"
        reason = out["failure_reason"].astype(object)
        if (failed & (reason.isna() | (reason == ""))).any():
            raise ValueError("designs.failure_reason is required for every failed design")
        feasible = out["feasible"].astype("boolean")
        if (failed & feasible.fillna(False)).any():
            raise ValueError("designs.feasible must be false for failed designs")
        out["feasible"] = feasible.where(~failed, False)
        out["failure_reason"] = reason.where(reason.notna(), None)
        out["constraint_violation"] = pd.to_numeric(out["constraint_violation"]).astype("float64")
        out["cached_from"] = pd.array(out["cached_from"], dtype="Int64")
        return out

    @staticmethod
    def _metric_frame(frame: pd.DataFrame, n_designs: int) -> pd.DataFrame:
        """Long metrics without NaN values: row, scenario, metric, value."""
        missing = [c for c in ("row", "scenario", "metric", "value") if c not in frame.columns]
        if missing:
            raise ValueError(
                f"metrics_long lacks column(s) {missing}; needs row, scenario, metric, value"
            )
        value = pd.to_numeric(frame["value"]).to_numpy("float64")
        keep = ~np.isnan(value)
        row = frame["row"].to_numpy()[keep].astype("int64")
        if len(row) and (row.min() < 0 or row.max() >= n_designs):
            raise ValueError(f"metrics_long.row must index designs_wide (0..{n_designs - 1})")
        return pd.DataFrame(
            {
                "row": row,
                "scenario": _text_codes(frame["scenario"])[keep],
                "metric": _text_codes(frame["metric"])[keep],
                "value": value[keep],
            }
        )

    def _require_run(self, conn: sa.Connection, run_id: str) -> None:
        """Refuse rows of an unknown run (runs are never deleted, so a found one is kept)."""
        if run_id in self._known_runs:
            return
        found = conn.execute(sa.select(s.runs.c.run_id).where(s.runs.c.run_id == run_id)).first()
        if found is None:
            raise StoreError(f"unknown run_id {run_id!r}: call start_run first")
        self._known_runs.add(run_id)

    def cache_index(self, model_hash: str) -> CacheIndex:
        """The cache index of every design stored under `model_hash` (read once by an
        Evaluator, which then looks its batches up in memory)."""
        cols = [s.designs.c[c] for c in (*DESIGN_KEYS, "design_id", "status")]
        query = sa.select(*cols).where(s.designs.c.model_hash == model_hash)
        with self.db.begin() as conn:
            found = _frame(conn.execute(query), _DESIGN_DTYPES)
        index = CacheIndex()
        index.add(key_tuples(found), found["design_id"].tolist(), found["status"].tolist())
        return index

    def metrics_for(self, design_ids: Iterable[int]) -> pd.DataFrame:
        """Long metrics (design_id, scenario, metric, value) of the given designs."""
        ids = sorted({int(i) for i in design_ids})
        query = (
            sa.select(s.metrics)
            .where(s.metrics.c.design_id.in_(ids))
            .order_by(s.metrics.c.design_id, s.metrics.c.scenario, s.metrics.c.metric)
        )
        with self.db.begin() as conn:
            return _frame(conn.execute(query), _METRIC_DTYPES)

    def designs(self, run_id: str | None = None, generation: int | None = None,
                design_ids: Iterable[int] | None = None) -> pd.DataFrame:
        """designs rows (of one run, or all; of one generation; of given ids), by design_id."""
        query = s.designs.select().order_by(s.designs.c.design_id)
        if run_id is not None:
            query = query.where(s.designs.c.run_id == run_id)
        if generation is not None:
            query = query.where(s.designs.c.generation == int(generation))
        if design_ids is not None:
            query = query.where(s.designs.c.design_id.in_(sorted({int(i) for i in design_ids})))
        with self.db.begin() as conn:
            return _frame(conn.execute(query), _DESIGN_DTYPES)

    def stored_generations(self, run_id: str) -> tuple[set[int], set[int]]:
        """The generations of a run that have designs, and those that have statistics."""
        found = []
        with self.db.begin() as conn:
            for table in (s.designs, s.generations):
                query = sa.select(table.c.generation).where(table.c.run_id == run_id).distinct()
                found.append({int(g) for g in conn.execute(query).scalars() if g is not None})
        return found[0], found[1]

    def pareto_ids(self, run_id: str) -> list[int]:
        """design_ids of the run's stored Pareto set, ascending."""
        query = (sa.select(s.pareto.c.design_id).where(s.pareto.c.run_id == run_id)
                 .order_by(s.pareto.c.design_id))
        with self.db.begin() as conn:
            return [int(i) for i in conn.execute(query).scalars()]

    def metrics(self, run_id: str | None = None, wide: bool = False,
                design_ids: Iterable[int] | None = None) -> pd.DataFrame:
        """Metrics in long form, or wide: one row per design, `<scenario>.<metric>` columns (of
        one run, or all; of the given design ids, or all)."""
        m = s.metrics
        columns = (m.c.design_id, (m.c.scenario + "." + m.c.metric).label("column"),
                   m.c.value) if wide else (m,)
        query = sa.select(*columns).join(s.designs, s.designs.c.design_id == m.c.design_id)
        if not wide:  # the wide table places each value by its design and column: any order
            query = query.order_by(m.c.design_id, m.c.scenario, m.c.metric)
        ids_query = sa.select(s.designs.c.design_id).order_by(s.designs.c.design_id)
        if run_id is not None:
            query = query.where(s.designs.c.run_id == run_id)
            ids_query = ids_query.where(s.designs.c.run_id == run_id)
        if design_ids is not None:
            wanted = s.designs.c.design_id.in_(sorted({int(i) for i in design_ids}))
            query, ids_query = query.where(wanted), ids_query.where(wanted)
        with self.db.begin() as conn:
            long = _frame(conn.execute(query), _METRIC_DTYPES)
            ids = conn.execute(ids_query).scalars().all()
        if not wide:
            return long
        codes, names = pd.factorize(long["column"], sort=True)
        ids = pd.Index(ids, name="design_id", dtype="int64")
        table = np.full((len(ids), len(names)), np.nan)
        table[ids.get_indexer(long["design_id"]), codes] = long["value"].to_numpy("float64")
        return pd.DataFrame(table, columns=names, index=ids).reset_index()

    # optimiser / report tables --------------------------------------------------------------
    def write_generation(
        self,
        run_id: str,
        generation: int,
        n_evals: int,
        n_new: int,
        n_feasible: int,
        hypervolume: float | None = None,
        recorded_at: dt.datetime | None = None,
    ) -> None:
        """One generations row: evaluations so far, new (not cached) ones, feasible count, HV,
        and when the generation ended (default: now)."""
        self.write_generations(run_id, [(generation, n_evals, n_new, n_feasible, hypervolume,
                                         recorded_at or utc_now())])

    def write_generations(self, run_id: str, rows: Iterable[tuple]) -> None:
        """Several generations rows in one transaction, each the arguments of
        `write_generation` after run_id: (generation, n_evals, n_new, n_feasible, hypervolume,
        recorded_at)."""
        records = [
            dict(run_id=run_id, generation=int(g), n_evals=int(n), n_new=int(new),
                 n_feasible=int(feasible), recorded_at=at,
                 hypervolume=None if hv is None or math.isnan(hv) else float(hv))
            for g, n, new, feasible, hv, at in rows
        ]
        if not records:
            return
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            conn.execute(s.generations.insert(), records)

    def write_pareto(self, run_id: str, design_ids: Iterable[int]) -> None:
        """Set the run's Pareto front (replacing a previously written one). The run's
        selections are picks from its front, so a new front removes them (a report picks
        again)."""
        rows = [dict(run_id=run_id, design_id=int(i)) for i in design_ids]
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            conn.execute(s.pareto.delete().where(s.pareto.c.run_id == run_id))
            conn.execute(s.selections.delete().where(s.selections.c.run_id == run_id))
            if rows:
                conn.execute(s.pareto.insert(), rows)

    def write_selections(self, run_id: str, rows) -> None:
        """Record decision-rule picks: rows (DataFrame or dicts) of rule, design_id, rank.

        Replaces earlier selections of the same run and rules.
        """
        frame = pd.DataFrame(list(rows) if not isinstance(rows, pd.DataFrame) else rows)
        missing = [c for c in ("rule", "design_id", "rank") if c not in frame.columns]
        if missing:
            raise ValueError(f"selections lack column(s) {missing}; need rule, design_id, rank")
        records = [
            dict(run_id=run_id, rule=str(r), design_id=int(d), rank=int(k))
            for r, d, k in zip(frame["rule"], frame["design_id"], frame["rank"], strict=True)
        ]
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            self._require_on_front(conn, run_id, {r["design_id"] for r in records})
            rules = sorted({r["rule"] for r in records})
            conn.execute(
                s.selections.delete().where(
                    s.selections.c.run_id == run_id, s.selections.c.rule.in_(rules)
                )
            )
            if records:
                conn.execute(s.selections.insert(), records)

    def design(self, design_id: int) -> dict:
        """The designs row of `design_id` as a dict (StoreError if there is none)."""
        query = s.designs.select().where(s.designs.c.design_id == int(design_id))
        with self.db.begin() as conn:
            row = conn.execute(query).mappings().first()
        if row is None:
            raise StoreError(f"design_id {int(design_id)}: no such design in {self.db.label}")
        return dict(row)

    # analyses of picks ----------------------------------------------------------------------
    def write_pick_evaluations(self, run_id: str, rows: pd.DataFrame) -> None:
        """Link evaluations of `run_id` to the picks they re-evaluate (one transaction).

        `rows`: analysis, source_run_id, pick_design_id, design_id, case_label, case_json.
        """
        frame = rows.reset_index(drop=True).assign(run_id=run_id)
        missing = [c.name for c in s.pick_evaluations.columns if c.name not in frame.columns]
        if missing:
            raise ValueError(f"pick evaluations lack column(s) {missing}")
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            _bulk_insert(conn, s.pick_evaluations, frame)

    def selections(self, run_id: str, max_rank: int | None = None) -> pd.DataFrame:
        """The run's stored picks (rule, rank, design_id), by design_id, rule and rank."""
        t = s.selections
        query = (sa.select(t.c.rule, t.c.rank, t.c.design_id).where(t.c.run_id == run_id)
                 .order_by(t.c.design_id, t.c.rule, t.c.rank))
        if max_rank is not None:
            query = query.where(t.c.rank <= int(max_rank))
        with self.db.begin() as conn:
            return _frame(conn.execute(query), {"design_id": "int64", "rank": "int64"})

    def analysed_run(self, run_id: str) -> str | None:
        """The study whose picks an analysis run re-evaluated (None for any other run)."""
        t = s.pick_evaluations
        query = sa.select(t.c.source_run_id).where(t.c.run_id == run_id).limit(1)
        with self.db.begin() as conn:
            return conn.execute(query).scalar()

    def pick_evaluations(self, source_run_id: str, analysis: str | None = None) -> pd.DataFrame:
        """The evaluations linked to the picks of a study (newest analysis run last)."""
        t = s.pick_evaluations
        query = (sa.select(t).where(t.c.source_run_id == source_run_id)
                 .order_by(t.c.run_id, t.c.pick_design_id, t.c.design_id))
        if analysis is not None:
            query = query.where(t.c.analysis == analysis)
        with self.db.begin() as conn:
            return _frame(conn.execute(query), {"pick_design_id": "int64", "design_id": "int64"})

    def write_sensitivity_indices(self, run_id: str, indices: pd.DataFrame) -> None:
        """Store a sensitivity run's indices (replacing any stored for the same run)."""
        t = s.sensitivity_indices
        frame = indices.reset_index(drop=True).assign(run_id=run_id)
        with self.db.begin() as conn:
            self._require_run(conn, run_id)
            conn.execute(t.delete().where(t.c.run_id == run_id))
            if len(frame):
                _bulk_insert(conn, t, frame)

    def sensitivity_indices(self, run_id: str) -> pd.DataFrame:
        """The stored indices of a sensitivity run."""
        t = s.sensitivity_indices
        query = sa.select(t).where(t.c.run_id == run_id)
        with self.db.begin() as conn:
            return _frame(conn.execute(query), {"value": "float64", "conf": "float64"})

    @staticmethod
    def _require_on_front(conn: sa.Connection, run_id: str, design_ids: set[int]) -> None:
        """Refuse picks outside the run's stored Pareto front (when it has one)."""
        front = set(
            conn.execute(sa.select(s.pareto.c.design_id).where(s.pareto.c.run_id == run_id))
            .scalars()
        )
        outside = sorted(design_ids - front) if front else []
        if outside:
            raise StoreError(
                f"selections of run {run_id}: design {outside[0]} is not in the run's Pareto "
                "front; decision rules pick from the front"
            )

    def write_traces(self, design_id: int, traces_df: pd.DataFrame) -> None:
        """Store a design's time series (replacing earlier traces of the same scenarios)."""
        needed = ("scenario", *s.TRACE_COLUMNS)
        missing = [c for c in needed if c not in traces_df.columns]
        if missing:
            raise ValueError(f"traces lack column(s) {missing}; need {', '.join(needed)}")
        frame = traces_df[list(needed)].copy()
        frame[list(s.TRACE_COLUMNS)] = frame[list(s.TRACE_COLUMNS)].astype("float64")
        frame.insert(0, "design_id", int(design_id))
        with self.db.begin() as conn:
            scenarios = sorted(set(frame["scenario"].astype(str)))
            conn.execute(
                s.traces.delete().where(
                    s.traces.c.design_id == int(design_id), s.traces.c.scenario.in_(scenarios)
                )
            )
            if len(frame):
                _bulk_insert(conn, s.traces, frame)

    def traces(self, design_id: int, scenario: str | None = None) -> pd.DataFrame:
        """Stored time series of one design (optionally one scenario), in time order."""
        query = (
            s.traces.select()
            .where(s.traces.c.design_id == int(design_id))
            .order_by(s.traces.c.scenario, s.traces.c.time_s)
        )
        if scenario is not None:
            query = query.where(s.traces.c.scenario == scenario)
        with self.db.begin() as conn:
            return _frame(conn.execute(query), {c: "float64" for c in s.TRACE_COLUMNS})

    # SQL ------------------------------------------------------------------------------------
    def read_sql(self, sql: str, params: Mapping | None = None) -> pd.DataFrame:
        """Rows of one SQL statement. Without `params` the SQL goes to the driver as written;
        `params` bind `:name` placeholders (SQLAlchemy `text()`). Raises SQLError when the
        database refuses or fails it.

        On a read-only Store only a single SELECT query is accepted (ReadOnlyError otherwise),
        and the connection refuses any write whatever it is given.
        """
        if self.read_only:
            check_read_only(sql)
        with self.db.begin() as conn:
            if not params:
                columns, rows = run_statement(conn, sql)
                return pd.DataFrame(rows, columns=columns)
            try:
                result = conn.execute(sa.text(sql), dict(params))
            except sa.exc.DBAPIError as exc:
                raise SQLError(first_line(exc.orig)) from None
            return _frame(result) if result.returns_rows else pd.DataFrame()
