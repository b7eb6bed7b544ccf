"""The interpreted tier of `skelarm.lazyjit`: kernels as plain Python, and when to use them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm import lazyjit


@lazyjit.kernel
def _square_into(x, out):
    for i in range(x.shape[0]):
        out[i] = _square(x[i])


@lazyjit.kernel
def _square(v):
    return v * v


@lazyjit.kernel(interpreted=lambda: -1.0)
def _numba_only():
    return math.nan


def test_a_python_function_calls_its_callees_as_plain_python_too() -> None:
    python = lazyjit.python_function(_square_into)
    assert python is lazyjit.python_function(_square_into)  # made once
    assert type(python).__name__ == "function"
    assert type(python.__globals__["_square"]).__name__ == "function"
    x, out = np.array([1.5, -2.0, 3.0]), np.empty(3)
    python(x, out)
    compiled = np.empty(3)
    _square_into(x, compiled)  # whichever tier the proxy picks: the same numbers
    np.testing.assert_array_equal(out, x * x)
    np.testing.assert_array_equal(compiled, out)
    assert lazyjit.python_function(_numba_only)() == -1.0  # its stand-in


def test_python_function_refuses_what_is_not_a_function() -> None:
    with pytest.raises(TypeError, match="not a kernel or a function"):
        lazyjit.python_function(42)


def test_prefer_python_rents_until_compiling_would_have_been_cheaper() -> None:
    @lazyjit.kernel
    def _fresh(v):  # compiled nowhere, cached nowhere
        return v + 1.0

    assert not lazyjit.compiled_here(_fresh)
    assert not lazyjit.cached_on_disk(_fresh)
    cost = lazyjit.LOAD_COST + lazyjit.COMPILE_COST
    cost += 0.0 if lazyjit.materialized() else lazyjit.IMPORT_COST
    piece = 0.6 * cost
    assert lazyjit.prefer_python(piece, _fresh)  # 0.6 of the cost: interpret
    assert not lazyjit.prefer_python(piece, _fresh)  # 1.2 of it: compile now
    assert not lazyjit.prefer_python(lazyjit.INTERPRETED_LIMIT * 1.01)


def test_always_compile_switches_the_interpreted_tier_off() -> None:
    @lazyjit.kernel
    def _other(v):
        return v - 1.0

    lazyjit.always_compile()
    try:
        assert not lazyjit.prefer_python(1e-6, _other)
    finally:
        lazyjit.always_compile(False)
    with lazyjit.compiling(), lazyjit.compiling():
        assert not lazyjit.prefer_python(1e-6, _other)
    assert lazyjit.prefer_python(1e-6, _other)
