"""Draw and save a report's figures, some of them in a forked helper process at the same time.

matplotlib draws in Python on one core and the figures of a report are independent, so on a
machine with a second core a copy of this process draws figures meanwhile. `draw_all` forks
once it holds the jobs: the helper has matplotlib imported and the data in memory from its
first instant (a fresh interpreter spent 0.6-0.8 s, and as much CPU, importing matplotlib and
pandas before it could draw), and the objects frozen by `evpipe.heap.frozen` stay shared,
untouched by its collections. Both processes take the jobs in one order, longest first
(`DRAW_COST`), each job by whoever claims it first (a file created exclusively), so neither
waits for the other however long each figure takes on the machine. Whatever the helper claimed
and did not finish (it failed) is drawn here afterwards, so the files are the same either way.

The helper runs drawing code only (matplotlib, numpy, pandas, PIL) on its one thread, never the
simulator's thread pool or the database, and it leaves by `os._exit`: no atexit handler, no
flush of the buffers it inherited, no database close. It forks on Linux only (macOS' system
libraries are not safe to use after a fork, Windows has none); elsewhere, and on one core,
every figure is drawn here. Where other processes keep the cores busy the two processes share
what the scheduler gives the report, which costs nothing now that the helper starts in
milliseconds.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import tempfile
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from matplotlib.figure import Figure

from evpipe.report.figures import save

log = logging.getLogger(__name__)

# (file stem, function drawing the figure, its arguments)
Job = tuple[str, Callable[..., Figure], tuple]

#: Drawing time of a figure as PNG in CPU seconds (measured on a 100 x 100 study's report), by
#: the function that draws it; what is not listed counts as 0.5. It orders the jobs, longest
#: first, so that the two processes finish close together.
DRAW_COST = {"scatter_matrix": 0.55, "traces": 0.5, "parallel": 0.25, "fronts_2d": 0.25,
             "convergence": 0.11}


def draw(out_dir: Path, name: str, make: Callable[..., Figure], args: tuple,
         svg: bool = False) -> None:
    """Draw one figure and write it as PNG (and SVG)."""
    save(make(*args), out_dir, name, svg)


def longest_first(jobs: Sequence[Job]) -> list[Job]:
    """Jobs in the order both processes take them: by drawing time, longest first."""
    return sorted(jobs, key=lambda j: -DRAW_COST.get(j[1].__name__, 0.5))


def draw_all(out_dir: Path, jobs: Sequence[Job], svg: bool = False) -> None:
    """Draw every job once, here and in the helper meanwhile (here what the helper failed)."""
    jobs = longest_first(jobs)
    with tempfile.TemporaryDirectory(prefix="evpipe-figures-") as tmp:
        queue = Path(tmp)
        pid = _fork(out_dir, jobs, queue, svg) if len(jobs) > 1 and _can_fork() else None
        mine = set()
        try:
            for i, job in enumerate(jobs):
                if pid is None or _claim(queue, i):
                    draw(out_dir, *job, svg=svg)
                    mine.add(i)
        except BaseException:
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            raise
        if pid is not None:
            _wait(pid, queue)
            for i, job in enumerate(jobs):
                if i not in mine and not (queue / f"done-{i}").exists():
                    draw(out_dir, *job, svg=svg)


def _claim(queue: Path, i: int) -> bool:
    """Take job i unless the other process did: an exclusive create of claim-i in `queue`."""
    try:
        os.close(os.open(queue / f"claim-{i}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _can_fork() -> bool:
    return sys.platform.startswith("linux") and _cores() >= 2


def _fork(out_dir: Path, jobs: list[Job], queue: Path, svg: bool) -> int | None:
    """Start the helper (its pid; None when it cannot start)."""
    try:
        with warnings.catch_warnings():  # Python >= 3.12 warns of any fork with threads alive;
            warnings.simplefilter("ignore", DeprecationWarning)  # the helper uses none of them
            pid = os.fork()
    except OSError as exc:
        log.info("no figure helper (%s); drawing every figure here", exc)
        return None
    if pid == 0:
        _helper(out_dir, jobs, queue, svg)
    return pid


def _helper(out_dir: Path, jobs: list[Job], queue: Path, svg: bool) -> NoReturn:
    """The helper: draw the jobs it claims, marking each one done (done-i) once its files are
    written; on a failure, leave the traceback in `queue`/error."""
    status = 1
    try:
        for i, job in enumerate(jobs):
            if _claim(queue, i):
                draw(out_dir, *job, svg=svg)
                (queue / f"done-{i}").touch()
        status = 0
    except BaseException:
        (queue / "error").write_text(traceback.format_exc())
    finally:
        os._exit(status)


def _wait(pid: int, queue: Path) -> None:
    """Wait for the helper; log why when it failed (what it did not finish is drawn here)."""
    _, status = os.waitpid(pid, 0)
    if status == 0:
        return
    error = queue / "error"
    lines = error.read_text(errors="replace").strip().splitlines() if error.exists() else []
    log.info("figure helper failed (%s); drawing its unfinished figures here",
             lines[-1] if lines else f"wait status {status}")
