"""A memory prefetch hint for the numba kernels: ``prefetch(a, i)``.

Inside a compiled kernel it becomes LLVM's ``llvm.prefetch`` of ``a[i]``'s address (a
read, kept in every cache level): the line starts on its way while the kernel computes,
and nothing else changes (a prefetch never faults and returns nothing). In plain Python
(the kernels' twins) it does nothing. The replay loop uses it for the next draws' records
and cached active sets, which otherwise wait on memory one after another.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload

__all__ = ["prefetch"]


def prefetch(a, i) -> None:
    """A hint that ``a[i]`` (1-D array, integer index) will be read soon; no effect."""


@intrinsic
def _prefetch_hint(typingctx, a, i):
    if not (isinstance(a, types.Array) and a.ndim == 1 and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = context.cast(builder, args[1], idxty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
        p8 = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        name = "llvm.prefetch.p0" if str(p8.type) == "ptr" else "llvm.prefetch.p0i8"
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [p8.type, i32, i32, i32]), name
        )
        # read (0), high temporal locality (3), data cache (1)
        builder.call(fn, [p8, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return types.void(a, i), codegen


@overload(prefetch, inline="always")
def _prefetch_overload(a, i):
    def impl(a, i):
        _prefetch_hint(a, i)

    return impl
