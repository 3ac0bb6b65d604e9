"""Draw and save a report's figures, some of them in a helper process at the same time.

matplotlib draws in Python on one core and the figures of a report are independent, so on a
machine with a second core a helper process draws figures meanwhile. The helper is a fresh
interpreter (`python -m evpipe.report.render`), started before the report reads the database so
that its imports overlap with that; it then reads the path of a pickle of the jobs on stdin. It
inherits no thread of the study and no open database, and it does not re-run the caller's
script. Both processes take the jobs in one order, longest first (`DRAW_COST`), each job by
whoever claims it first (a file created exclusively), so neither waits for the other however
long each figure takes on the machine. Whatever the helper claimed and did not finish (it
failed) is drawn here afterwards, so the files are the same either way.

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
#: the function that draws it; what is not listed counts as 0.5. It orders the jobs, longest
#: first, so that the two processes finish close together.
DRAW_COST = {"scatter_matrix": 0.85, "traces": 0.9, "parallel": 0.4, "fronts_2d": 0.45,
             "convergence": 0.17}
MIN_READING_S = 0.1  # a shorter CPU reading is a few clock ticks: too coarse to tell


def longest_first(jobs: Sequence[Job]) -> list[Job]:
    """Jobs in the order both processes take them: by drawing time, longest first."""
    return sorted(jobs, key=lambda j: -DRAW_COST.get(j[1].__name__, 0.5))


def draw_all(out_dir: Path, jobs: Sequence[Job], helper: Helper | None,
             svg: bool = False) -> None:
    """Draw every job once, here and in the helper meanwhile (here what the helper failed)."""
    jobs = longest_first(jobs)
    handed = helper is not None and _hand(helper, out_dir, jobs, svg)
    mine = set()
    for i, job in enumerate(jobs):
        if not handed or _claim(helper.tmp, i):
            draw(out_dir, *job, svg=svg)
            mine.add(i)
    if handed:
        _wait(helper)
        for i, job in enumerate(jobs):
            if i not in mine and not (helper.tmp / f"done-{i}").exists():
                draw(out_dir, *job, svg=svg)


def _claim(tmp: Path, i: int) -> bool:
    """Take job i unless the other process did: an exclusive create of claim-i in `tmp`."""
    try:
        os.close(os.open(tmp / f"claim-{i}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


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
    """Give the helper the jobs; False when it is already gone, or stopped because other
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


def _wait(helper: Helper) -> None:
    """Wait for the helper; log why when it failed (what it did not finish is drawn here)."""
    if helper.process.wait() == 0:
        return
    lines = (helper.tmp / "stderr").read_text(errors="replace").strip().splitlines()
    log.info("figure helper failed (%s); drawing its unfinished figures here",
             lines[-1] if lines else f"exit status {helper.process.returncode}")


def main() -> None:
    """The helper: wait for the path of a jobs pickle on stdin, then draw the jobs it claims,
    marking each one done (done-i) once its files are written."""
    path = sys.stdin.readline().strip()
    if not path:
        return
    tmp = Path(path).parent
    out_dir, jobs, svg = pickle.loads(Path(path).read_bytes())
    for i, job in enumerate(jobs):
        if _claim(tmp, i):
            draw(Path(out_dir), *job, svg=svg)
            (tmp / f"done-{i}").touch()


if __name__ == "__main__":
    main()
