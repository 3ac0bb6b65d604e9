"""Pareto reports: decision-rule picks with traces, and an offline HTML/Markdown report.

`select_and_trace(cfg, store, run_id)` runs at the end of a study (it simulates the picks);
`write_report(store, run_id)` needs only the database and writes
`reports/<experiment>/<run_id>/{index.html, report.md, *.png, *.svg}`. Both are imported on
first use, so importing the figure code (`evpipe.report.figures`) pulls in neither the simulator
nor the database.
"""

from evpipe._lazy import lazy_names

_API = {"report_dir": "evpipe.report.write", "select_and_trace": "evpipe.report.trace",
        "write_report": "evpipe.report.write"}

__all__ = ["report_dir", "select_and_trace", "write_report"]

__getattr__, __dir__ = lazy_names(globals(), _API)
