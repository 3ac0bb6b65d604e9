"""Shared test helpers: compose the project's Hydra config like the command line does."""

from __future__ import annotations

import importlib.util
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import sqlalchemy as sa

from evpipe.config import CONF_DIR, load_config

ROOT = Path(__file__).resolve().parent.parent
CONF = CONF_DIR
PG_URL = "postgresql+psycopg://@127.0.0.1:5432/test"


def docs_page(name: str) -> str:
    """The text of the documentation page docs/<name>.md (to test its examples as written)."""
    return (ROOT / "docs" / f"{name}.md").read_text()


def compose_cfg(*overrides: str):
    """The composed root config with command-line style overrides."""
    return load_config(overrides)


def needs_extra(extra: str, module: str) -> pytest.MarkDecorator:
    """Skip a test when the optional dependency behind one of evpipe's extras is missing."""
    try:
        missing = importlib.util.find_spec(module) is None
    except ModuleNotFoundError:  # its parent package is missing too
        missing = True
    return pytest.mark.skipif(missing, reason=f"{module} is not installed: this test needs the "
                              f"{extra} extra (pip install 'evpipe[{extra}]'; make install has it)")


@pytest.fixture
def cfg_factory():
    return compose_cfg


@contextmanager
def postgres_schema() -> Iterator[str]:
    """A URL on a fresh schema of database `test` (dropped afterwards); skip if unreachable."""
    pytest.importorskip("psycopg", reason="psycopg is not installed: PostgreSQL tests need the "
                        "postgres extra (pip install 'evpipe[postgres]'; make install has it)")
    engine = sa.create_engine(PG_URL, connect_args={"connect_timeout": 3})
    try:
        with engine.connect():
            pass
    except sa.exc.OperationalError as exc:
        engine.dispose()
        reason = str(exc.orig).strip().splitlines()[0]
        pytest.skip(f"PostgreSQL not reachable at 127.0.0.1:5432 database test: {reason}")
    schema = f"evpipe_test_{secrets.token_hex(5)}"
    with engine.begin() as conn:
        conn.execute(sa.text(f"CREATE SCHEMA {schema}"))
    try:
        yield f"{PG_URL}?options=-csearch_path%3D{schema}"
    finally:
        with engine.begin() as conn:
            conn.execute(sa.text(f"DROP SCHEMA {schema} CASCADE"))
        engine.dispose()


def small_study(experiment: str, tmp_path):
    """Run a 6 x 2 study of `experiment` into a DuckDB file under tmp_path: (cfg, store, run_id)."""
    from evpipe import app
    from evpipe.db import Store

    cfg = compose_cfg(f"+experiment={experiment}", f"db.url=duckdb:///{tmp_path}/r.duckdb",
                      f"optimizer.checkpoint_dir={tmp_path}/ckpt", "optimizer.pop_size=6",
                      "optimizer.n_gen=2", "report=false")
    store = Store(cfg.db.url)
    return cfg, store, app.RUNNERS.lookup("optimize")(cfg, store, tmp_path)
