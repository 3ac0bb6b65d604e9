"""Numerical primitives for the compiled physics."""

import numpy as np
from numba import njit
from numba.core import types
from numba.extending import intrinsic


@intrinsic
def sqrt(typingctx, x):
    """IEEE square root as LLVM's `llvm.sqrt` (NaN below zero).

    Same correctly rounded result as `math.sqrt`, which numba compiles to an opaque libm call;
    the intrinsic is what lets LLVM vectorise a loop over designs that takes square roots.
    """
    if not isinstance(x, types.Float):
        return None

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [context.get_value_type(x)])
        return builder.call(fn, args)

    return x(x), codegen


#: Points a component table may have (motor efficiency map, battery efficiency table): the
#: compiled interpolation runs over this many segments, so that its loop has a fixed length.
TABLE_POINTS = 24
#: Rows of a compiled table (`segment_table`): breakpoint, value at the segment's start, slope
#: over the segment, step at the segment's end.
TX, TV, TS, TD = range(4)
#: The batch tables (`Model.tables`): the motor's drive and regeneration efficiency maps, the
#: battery's efficiency factor against C-rate.
TAB_DRIVE, TAB_REGEN, TAB_BATTERY = range(3)


def segment_table(points, values, interpolation: str):
    """A 1-D table as the compiled `table_value` reads it: (4, TABLE_POINTS) floats.

    `linear` interpolates between points, `previous` holds each point's value up to the next
    (FASTSim's `Step: Lower`); both hold the end values beyond the ends. Padding repeats the
    last point with zero slope and step.
    """
    x, y = np.asarray(points, float), np.asarray(values, float)
    tab = np.zeros((4, TABLE_POINTS))
    tab[TX] = x[-1]
    tab[TX, :len(x)] = x
    tab[TV] = y[-1]
    for i in range(len(x) - 1):
        rise = y[i + 1] - y[i]
        if interpolation == "linear":
            tab[TV, i], tab[TS, i] = y[i], rise / (x[i + 1] - x[i])
        else:
            tab[TV, i], tab[TD, i] = y[i], rise
    return tab


def constant_table(value: float):
    """A `segment_table` holding one value everywhere."""
    return segment_table((0.0, 1.0), (value, value), "linear")


@njit(cache=True, error_model="numpy", inline="always")
def table_value(tab, x):
    """The value of a `segment_table` at x: a fixed-length sum over its segments, no search."""
    y = tab[TV, 0]
    for i in range(TABLE_POINTS - 1):
        lo, hi = tab[TX, i], tab[TX, i + 1]
        y += tab[TS, i] * (min(max(x, lo), hi) - lo) + (tab[TD, i] if x >= hi else 0.0)
    return y
