"""Progress lines: one per study, one for a report. Log lines print above them.

Shown on a terminal only (not when stdout is redirected, nor in CI); tqdm draws them and
`tqdm.contrib.logging` routes the log handlers through it so that a log line never breaks one.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm


def quiet() -> bool:
    """No progress line when stdout is not a terminal or in CI."""
    return not sys.stdout.isatty() or bool(os.environ.get("CI"))


class StudyLine:
    """A study's line: generations done, evaluations and evaluations/s, feasible evaluations so
    far, hypervolume of the archive (`-` until a feasible front exists)."""

    FORMAT = "{desc} {n_fmt}/{total_fmt} gen [{elapsed}<{remaining}]{postfix}"

    def __init__(self, state, run_id: str):
        self.state, self.start_evals, self.start_s = state, state.n_evals, time.perf_counter()
        self.bar = tqdm(total=state.n_gen, initial=state.generation, desc=run_id,
                        bar_format=self.FORMAT, disable=quiet())

    def update(self) -> None:
        """Show the state after a generation."""
        state, hv = self.state, self.state.hypervolume[-1]
        rate = (state.n_evals - self.start_evals) / max(time.perf_counter() - self.start_s, 1e-9)
        self.bar.set_postfix_str(f"evals {state.n_evals} ({rate:.0f}/s), feasible "
                                 f"{state.n_feasible}, hv {'-' if hv is None else f'{hv:.4g}'}",
                                 refresh=False)
        self.bar.update(1)


@contextmanager
def study_line(state, run_id: str) -> Iterator[StudyLine]:
    """The progress line of a study (`state`: its StudyState), closed at the end."""
    line = StudyLine(state, run_id)
    with logging_redirect_tqdm():
        try:
            yield line
        finally:
            line.bar.close()


@contextmanager
def steps_line(desc: str, total: int) -> Iterator[tqdm]:
    """A line over `total` named steps: `set_postfix_str(name)` starts one, `update()` ends it."""
    bar = tqdm(total=total, desc=desc, bar_format="{desc}: {n_fmt}/{total_fmt} [{elapsed}] "
               "{postfix}", disable=quiet())
    with logging_redirect_tqdm():
        try:
            yield bar
        finally:
            bar.close()
