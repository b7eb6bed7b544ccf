"""A monotonic wall clock callable from compiled code: `monotonic`, for ``solve_time``.

numba offers no clock in nopython mode, and a ctypes function would make every caller
uncacheable (its address is baked into the code). This calls the C library's
``clock_gettime(CLOCK_MONOTONIC)`` by name instead, an external symbol numba's cache
allows (like libm's), so the MPC law — and the compiled run loop calling it — stay
cached on disk. The same clock serves the Python loop, which calls the same law.

Platforms without ``clock_gettime`` (Windows) get NaN: ``solve_time`` is then NaN on
both loop paths alike.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from skelarm.lazyjit import kernel, on_materialize

__all__ = ["CLOCK_AVAILABLE", "monotonic"]

_CLOCK_MONOTONIC = {"linux": 1, "darwin": 6}.get(sys.platform)
"""The clock id of CLOCK_MONOTONIC in <time.h> (None: no clock_gettime here)."""

CLOCK_AVAILABLE = _CLOCK_MONOTONIC is not None
"""Whether `monotonic` reads a clock on this platform (else it returns NaN)."""


def _define_clock_gettime() -> None:
    """Define the intrinsic `_clock_gettime` (needs numba: run when kernels materialize,
    so that loading the plugin imports no numba)."""
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def _clock_gettime(typingctx: Any) -> Any:
        """Seconds of CLOCK_MONOTONIC as a float64 (NaN without clock_gettime)."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            double = ir.DoubleType()
            if _CLOCK_MONOTONIC is None:
                return ir.Constant(double, float("nan"))
            i32 = ir.IntType(32)
            i64 = ir.IntType(64)
            timespec = ir.LiteralStructType([i64, i64])  # time_t tv_sec; long tv_nsec (LP64)
            prototype = ir.FunctionType(i32, [i32, timespec.as_pointer()])
            function = cgutils.get_or_insert_function(builder.module, prototype, "clock_gettime")
            slot = cgutils.alloca_once(builder, timespec)
            builder.call(function, [ir.Constant(i32, _CLOCK_MONOTONIC), slot])
            seconds = builder.sitofp(
                builder.load(cgutils.gep_inbounds(builder, slot, 0, 0)), double
            )
            nanos = builder.sitofp(builder.load(cgutils.gep_inbounds(builder, slot, 0, 1)), double)
            return builder.fadd(seconds, builder.fmul(nanos, ir.Constant(double, 1e-9)))

        return types.float64(), codegen

    globals()["_clock_gettime"] = _clock_gettime


on_materialize(_define_clock_gettime)


def _python_monotonic() -> float:
    """`monotonic` for an interpreted run (`skelarm.lazyjit.python_function`)."""
    return time.monotonic() if CLOCK_AVAILABLE else math.nan


@kernel(interpreted=_python_monotonic)
def monotonic():
    """Seconds since an arbitrary start (CLOCK_MONOTONIC, ns resolution); differences
    of two readings are wall-clock durations. NaN where the platform has no clock."""
    return _clock_gettime()  # type: ignore[name-defined]  # noqa: F821  (see above)
