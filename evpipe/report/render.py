"""Draw and save a report's figures, some of them in a helper process at the same time.

matplotlib draws in Python on one core and the figures of a report are independent, so on a
machine with a second core a helper process draws part of them meanwhile (a report's trace
figures take about as long as its front figures). The helper is a fresh interpreter
(`python -m evpipe.report.render`), started before the report reads the database so that its
imports overlap with that; it then reads the path of a pickle of its jobs on stdin. It inherits no
thread of the study and no open database, and it does not re-run the caller's script. Whatever
the helper did not draw (no second core, it could not start, it failed) is drawn here, so the
files are the same either way.

Where other processes keep the cores busy, two processes of this report would share what the
scheduler gives it, about one core, and the helper's start would be lost time. So the CPU time
the machine spends besides this report is measured while the database is read (`/proc/stat`):
where it kept more than all cores but one and a half busy (half a core of two), the helper is
stopped and every figure is drawn here.
"""

from __future__ import annotations

import logging
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from evpipe.report.figures import save

log = logging.getLogger(__name__)

# (file stem, function drawing the figure, its arguments)
Job = tuple[str, Callable[..., Figure], tuple]


@dataclass
class Helper:
    """A started helper process, the folder its jobs and messages go through, and the CPU
    reading (`_cpu_reading`) taken when it started."""

    process: subprocess.Popen
    tmp: Path
    started: tuple[float, float, float] | None = None


def draw(out_dir: Path, name: str, make: Callable[..., Figure], args: tuple,
         svg: bool = False) -> None:
    """Draw one figure and write it as PNG (and SVG)."""
    save(make(*args), out_dir, name, svg)


@contextmanager
def helper_process() -> Iterator[Helper | None]:
    """Start the helper (None on a single core or when it cannot start); stop it on exit."""
    with tempfile.TemporaryDirectory(prefix="evpipe-figures-") as tmp:
        helper = _start(Path(tmp))
        try:
            yield helper
        finally:
            if helper is not None and helper.process.poll() is None:
                helper.process.kill()  # this process failed, or never handed jobs over
                helper.process.wait()


#: Drawing time of a figure as PNG in CPU seconds (measured on a 100 x 100 study's report), by
#: the function that draws it; what is not listed counts as 0.5.
DRAW_COST = {"scatter_matrix": 0.5, "traces": 0.5, "parallel": 0.22, "fronts_2d": 0.23,
             "convergence": 0.1}
HELPER_START = 0.3  # the helper's interpreter start (CPU s) that the database read does not hide
MIN_READING_S = 0.1  # a shorter CPU reading is a few clock ticks: too coarse to tell


def split(jobs: Sequence[Job]) -> tuple[list[Job], list[Job]]:
    """Jobs for this process and for the helper, of about equal drawing time (longest first)."""
    here, there, load = [], [], [0.0, HELPER_START]
    for job in sorted(jobs, key=lambda j: -DRAW_COST.get(j[1].__name__, 0.5)):
        side = 0 if load[0] <= load[1] else 1
        (here, there)[side].append(job)
        load[side] += DRAW_COST.get(job[1].__name__, 0.5)
    return here, there


def draw_all(out_dir: Path, jobs: Sequence[Job], helper_jobs: Sequence[Job],
             helper: Helper | None, svg: bool = False) -> None:
    """Draw `jobs` here and `helper_jobs` in the helper meanwhile (here when it fails)."""
    handed = helper is not None and bool(helper_jobs) and _hand(helper, out_dir, helper_jobs,
                                                                 svg)
    for job in jobs:
        draw(out_dir, *job, svg=svg)
    if not (handed and _finished(helper)):
        for job in helper_jobs:
            draw(out_dir, *job, svg=svg)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _start(tmp: Path) -> Helper | None:
    if _cores() < 2 or not sys.executable:
        return None
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    try:
        with open(tmp / "stderr", "wb") as stderr:
            process = subprocess.Popen(
                [sys.executable, "-m", __name__], stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL, stderr=stderr, env=env,
            )
    except OSError as exc:
        log.info("no figure helper (%s); drawing every figure here", exc)
        return None
    return Helper(process, tmp, _cpu_reading(process.pid))


def _cpu_reading(pid: int) -> tuple[float, float, float] | None:
    """CPU seconds the machine spent busy (steal included), CPU seconds of this process and of
    process `pid`, and the monotonic time; None where /proc cannot tell."""
    try:
        ticks = [int(t) for t in Path("/proc/stat").read_text().split(None, 9)[1:9]]
        theirs = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, ValueError, IndexError):
        return None
    hz = os.sysconf("SC_CLK_TCK")
    busy = sum(ticks) - ticks[3] - ticks[4]  # user .. steal, less idle and iowait
    ours = time.process_time() + (int(theirs[11]) + int(theirs[12])) / hz  # utime, stime
    return busy / hz, ours, time.monotonic()


def others_cores(helper: Helper) -> float:
    """Cores the rest of the machine kept busy since the helper started (0 if unknown or too
    short a time to tell)."""
    now = _cpu_reading(helper.process.pid)
    if helper.started is None or now is None or now[2] - helper.started[2] < MIN_READING_S:
        return 0.0
    (busy0, ours0, t0), (busy1, ours1, t1) = helper.started, now
    return max((busy1 - busy0) - (ours1 - ours0), 0.0) / (t1 - t0)


def _hand(helper: Helper, out_dir: Path, jobs: Sequence[Job], svg: bool) -> bool:
    """Give the helper its jobs; False when it is already gone, or stopped because other
    processes keep the cores busy."""
    busy = others_cores(helper)
    if busy > _cores() - 1.5:
        log.info("other processes kept %.1f of %d cores busy: drawing every figure here", busy,
                 _cores())
        helper.process.kill()
        return False
    path = helper.tmp / "jobs.pkl"
    path.write_bytes(pickle.dumps((str(out_dir), list(jobs), svg),
                                  protocol=pickle.HIGHEST_PROTOCOL))
    try:
        helper.process.stdin.write(f"{path}\n".encode())
        helper.process.stdin.close()
    except OSError:
        return False
    return True


def _finished(helper: Helper) -> bool:
    """Wait for the helper; False (and the reason logged) when it did not draw everything."""
    if helper.process.wait() == 0:
        return True
    lines = (helper.tmp / "stderr").read_text(errors="replace").strip().splitlines()
    log.info("figure helper failed (%s); drawing its figures here",
             lines[-1] if lines else f"exit status {helper.process.returncode}")
    return False


def main() -> None:
    """The helper: wait for the path of a jobs pickle on stdin, then draw them."""
    path = sys.stdin.readline().strip()
    if not path:
        return
    out_dir, jobs, svg = pickle.loads(Path(path).read_bytes())
    for job in jobs:
        draw(Path(out_dir), *job, svg=svg)


if __name__ == "__main__":
    main()
