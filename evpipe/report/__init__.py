"""Pareto reports: decision-rule picks with traces, and an offline HTML/Markdown report.

`select_and_trace(cfg, store, run_id)` runs at the end of a study (it simulates the picks);
`write_report(store, run_id)` needs only the database and writes
`reports/<experiment>/<run_id>/{index.html, report.md, *.png, *.svg}`. Both are imported on
first use, so the figure helper (`evpipe.report.render`) imports only what draws.
"""

import importlib

_API = {"report_dir": "evpipe.report.write", "select_and_trace": "evpipe.report.trace",
        "write_report": "evpipe.report.write"}

__all__ = ["report_dir", "select_and_trace", "write_report"]


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'evpipe.report' has no attribute {name!r}")
    value = getattr(importlib.import_module(_API[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})
