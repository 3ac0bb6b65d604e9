"""`frozen()`: garbage collections that skip the objects already alive.

A study or a report allocates many short-lived container objects (pandas frames, pymoo
individuals, matplotlib artists), and each of Python's full collections walks every object alive,
some 270,000 after a 100 x 100 study (its imports, numba's types, the study's archive). Inside
`frozen()` those objects sit in the permanent generation (`gc.freeze`): collections walk only what
was made since. A 100 x 100 study spent 0.2-0.4 s collecting and a report 0.16 s; frozen, 0.08 s
and 0.03-0.07 s. Garbage among the frozen objects waits for the exit to be collected.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

_depth = [0]  # nested uses freeze once and unfreeze at the outermost exit


@contextmanager
def frozen() -> Iterator[None]:
    """Freeze the objects alive now for the duration (see the module docstring)."""
    if _depth[0] == 0:
        gc.freeze()
    _depth[0] += 1
    try:
        yield
    finally:
        _depth[0] -= 1
        if _depth[0] == 0:
            gc.unfreeze()
