"""Draw and save a report's figures, some of them in a forked helper process at the same time.

matplotlib draws in Python on one core and the figures of a report are independent, so on a
machine with a second core a helper process draws part of them meanwhile (a report's trace
figures take about as long as its front figures). The helper is a fork of this process once the
report's data is read: it starts in milliseconds with everything imported and the data in
memory (a fresh interpreter spent more CPU time importing evpipe than drawing its share). It only
draws and writes its figure files, touching neither the database nor any lock of another thread,
and leaves with `os._exit`. Whatever the helper did not draw (no second core or no fork on this
platform, it failed) is drawn here, so the files are the same either way.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from matplotlib.figure import Figure

from evpipe.report.figures import save

log = logging.getLogger(__name__)

# (file stem, function drawing the figure, its arguments)
Job = tuple[str, Callable[..., Figure], tuple]

#: Drawing time of a figure as PNG in CPU seconds (measured on a 100 x 100 study's report), by
#: the function that draws it; what is not listed counts as 0.5.
DRAW_COST = {"scatter_matrix": 2.0, "traces": 1.9, "parallel": 0.8, "fronts_2d": 1.0,
             "convergence": 0.35}


def draw(out_dir: Path, name: str, make: Callable[..., Figure], args: tuple,
         svg: bool = False) -> None:
    """Draw one figure and write it as PNG (and SVG)."""
    save(make(*args), out_dir, name, svg)


def split(jobs: Sequence[Job]) -> tuple[list[Job], list[Job]]:
    """Jobs for this process and for the helper, of about equal drawing time (longest first)."""
    here, there, load = [], [], [0.0, 0.0]
    for job in sorted(jobs, key=lambda j: -DRAW_COST.get(j[1].__name__, 0.5)):
        side = 0 if load[0] <= load[1] else 1
        (here, there)[side].append(job)
        load[side] += DRAW_COST.get(job[1].__name__, 0.5)
    return here, there


def draw_all(out_dir: Path, jobs: Sequence[Job], helper_jobs: Sequence[Job],
             svg: bool = False) -> None:
    """Draw `jobs` here and `helper_jobs` in the helper meanwhile (here when it fails)."""
    helper = _start(out_dir, helper_jobs, svg) if helper_jobs else None
    for job in jobs:
        draw(out_dir, *job, svg=svg)
    if helper is not None:
        helper.join()
        if helper.exitcode == 0:
            return
        log.info("figure helper failed (exit status %s); drawing its figures here",
                 helper.exitcode)
    for job in helper_jobs:
        draw(out_dir, *job, svg=svg)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _start(out_dir: Path, jobs: Sequence[Job], svg: bool) -> multiprocessing.Process | None:
    """The started helper, or None (one core, no fork on this platform, or it cannot start)."""
    if _cores() < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return None
    helper = multiprocessing.get_context("fork").Process(
        target=_draw_jobs, args=(out_dir, list(jobs), svg), name="evpipe-figures", daemon=True)
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns that a fork of a process with threads (numba's, DuckDB's)
            # may deadlock in a child that takes their locks; the helper takes none of them
            warnings.filterwarnings("ignore", category=DeprecationWarning,
                                    message=".*fork.*")
            helper.start()
    except OSError as exc:
        log.info("no figure helper (%s); drawing every figure here", exc)
        return None
    return helper


def _draw_jobs(out_dir: Path, jobs: Sequence[Job], svg: bool) -> None:
    """The helper's work: draw its jobs."""
    for job in jobs:
        draw(out_dir, *job, svg=svg)
