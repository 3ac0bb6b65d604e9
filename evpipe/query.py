"""Query the results database: `python -m evpipe.query "SELECT ..." [--format F] [--db URL]`.

The database is opened read-only and statements that could write are refused, so it is safe to
run while a study is writing (it waits, bounded, for the writer's current batch).
"""

import argparse
import json
import sys
from decimal import Decimal

import numpy as np
import pandas as pd
from pandas.api.types import is_numeric_dtype
from tabulate import tabulate

from evpipe.db import DEFAULT_LOCK_TIMEOUT_S, DEFAULT_URL, SQLError, Store, StoreError

FORMATS = ("table", "csv", "json", "markdown")


def render(frame: pd.DataFrame, fmt: str) -> str:
    """The result rows as text in one of FORMATS."""
    if fmt == "csv":
        return frame.to_csv(index=False)
    if fmt == "json":  # JSON has no inf/NaN: both become null
        finite = _python_cells(frame.replace([np.inf, -np.inf], np.nan))
        return json.dumps(finite.to_dict("records"), default=_json_value) + "\n"
    cells = _python_cells(frame)
    tablefmt = "github" if fmt == "markdown" else "simple"
    text_cols = [i for i, c in enumerate(frame.columns) if not is_numeric_dtype(frame[c])]
    text = tabulate(
        cells.values.tolist(),
        headers=list(frame.columns),
        tablefmt=tablefmt,
        missingval="",
        disable_numparse=text_cols,
    )
    if fmt == "table":
        text += f"\n({len(frame)} row{'' if len(frame) == 1 else 's'})"
    return text + "\n"


def _python_cells(frame: pd.DataFrame) -> pd.DataFrame:
    """Object frame with None for every missing value."""
    return frame.astype(object).where(frame.notna(), None)


def _json_value(value):
    """JSON for what json cannot write: timestamps as ISO text, numpy/Decimal as numbers."""
    if hasattr(value, "isoformat"):
        return value.isoformat()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Decimal):
        return float(value)
    return str(value)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="evpipe-query", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "sql",
        help="one SELECT query (tables: runs, designs, metrics, traces, "
        "generations, pareto, selections; view design_metrics)",
    )
    parser.add_argument("--format", choices=FORMATS, default="table", help="output format")
    parser.add_argument(
        "--db",
        default=DEFAULT_URL,
        help=f"SQLAlchemy URL or DuckDB file path (default {DEFAULT_URL})",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_LOCK_TIMEOUT_S,
        help="seconds to wait for a writing process (default %(default)g)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        with Store(args.db, read_only=True, lock_timeout_s=args.timeout) as store:
            frame = store.read_sql(args.sql)
    except SQLError as exc:
        print(f"evpipe.query: SQL error: {exc}", file=sys.stderr)
        return 1
    except StoreError as exc:
        print(f"evpipe.query: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(render(frame, args.format))
    return 0


if __name__ == "__main__":
    sys.exit(main())
