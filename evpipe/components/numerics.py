"""Numerical primitives for the compiled physics."""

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
