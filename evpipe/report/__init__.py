"""Pareto reports: decision-rule picks with traces, and an offline HTML/Markdown report.

`select_and_trace(cfg, store, run_id)` runs at the end of a study (it simulates the picks);
`write_report(store, run_id)` needs only the database and writes
`reports/<experiment>/<run_id>/{index.html, report.md, *.png, *.svg}`.
"""

from evpipe.report.trace import select_and_trace
from evpipe.report.write import report_dir, write_report

__all__ = ["report_dir", "select_and_trace", "write_report"]
