"""Compiled kernels that cost nothing until one is called.

Importing numba takes ~0.5–1 s, which commands such as ``skelarm --version``,
``plugins`` or ``validate`` never need. So the kernel modules mark their functions with
`kernel` instead of ``numba.njit``: each stays a plain function behind a small proxy
until the first call of any kernel from Python (or `materialize`). Then numba is
imported once, every marked function becomes ``numba.njit(cache=True, nogil=True)``
of itself, and the proxies are replaced by those dispatchers in the globals of every
module that holds one — numba resolves a kernel's callees from its globals when it
compiles it, and Python callers then call the dispatcher directly, at no extra cost.
Nothing is compiled here: each dispatcher compiles (or loads from the on-disk cache)
the signatures it is called with, so a run compiles only what it calls.

Code outside skelarm that wants the kernels inside its own ``numba.njit`` functions
imports `skelarm.kernels`, which materializes them on import.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

__all__ = [
    "LazyKernel",
    "inline_kernel",
    "kernel",
    "materialize",
    "materialized",
    "on_materialize",
]

_pending: list[LazyKernel] = []
_hooks: list[Callable[[], None]] = []
_jit: Callable[[Callable[..., Any]], Any] | None = None  # numba.njit(...) once materialized
_inline: set[Callable[..., Any]] = set()  # the py_funcs of `inline_kernel`s


class LazyKernel:
    """A function to be compiled by numba on first use; calls and attributes go to the
    dispatcher (``py_func`` is the Python function)."""

    def __init__(self, func: Callable[..., Any]) -> None:
        self.py_func = func
        self.dispatcher: Any = None
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__doc__ = func.__doc__
        self.__wrapped__ = func

    def __call__(self, *args: Any) -> Any:
        if self.dispatcher is None:
            materialize()
        return self.dispatcher(*args)

    def __getattr__(self, name: str) -> Any:
        # "dispatcher" is not set yet during __init__; dunder lookups (staticmethod()
        # copying __annotations__, copy, pickle) must not import numba.
        if name == "dispatcher" or (name.startswith("__") and name.endswith("__")):
            raise AttributeError(name)
        if self.dispatcher is None:
            materialize()
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        state = "compiled" if self.dispatcher is not None else "not yet compiled"
        return f"<kernel {self.__module__}.{self.__qualname__} ({state})>"


def kernel(func: Callable[..., Any]) -> Any:
    """Mark ``func`` as a numba kernel (``njit(cache=True, nogil=True)``), compiled lazily.

    Once kernels are materialized this is ``numba.njit`` itself.
    """
    if _jit is not None:
        return _jit(func)
    proxy = LazyKernel(func)
    _pending.append(proxy)
    return proxy


def inline_kernel(func: Callable[..., Any]) -> Any:
    """`kernel`, inlined by numba into every kernel that calls it (``inline="always"``).

    For the small helpers a law calls once per arm and step: a call that passes arrays
    costs their reference counting (a runtime call per array, each way), more than a
    two-link helper's own arithmetic; inlined, numba drops those pairs. The caller's
    code (and its on-disk cache) then holds the helper's body.
    """
    _inline.add(func)
    if _jit is not None:
        return _jit_inline(func)
    return kernel(func)


def _jit_inline(func: Callable[..., Any]) -> Any:
    import numba

    return numba.njit(cache=True, nogil=True, inline="always")(func)


def on_materialize(hook: Callable[[], None]) -> None:
    """Call ``hook()`` once numba is imported, before the kernels become dispatchers
    (now, if that has happened): for what a kernel needs from numba itself, e.g. a
    ``numba.extending.intrinsic`` it calls, defined into its module's globals."""
    if _jit is not None:
        hook()
    else:
        _hooks.append(hook)


def materialized() -> bool:
    """Whether numba has been imported and the kernels turned into dispatchers."""
    return _jit is not None


def materialize() -> None:
    """Import numba and turn every pending kernel into its dispatcher (idempotent)."""
    global _jit
    if _jit is not None:
        return
    import numba

    jit = numba.njit(cache=True, nogil=True)
    for hook in _hooks:
        hook()
    _hooks.clear()
    for proxy in _pending:
        func = proxy.py_func
        proxy.dispatcher = _jit_inline(func) if func in _inline else jit(func)
    # Replace the proxies wherever a module holds one: in the kernel modules themselves
    # and in every module that imported a kernel by name.
    for module in list(sys.modules.values()):
        namespace = getattr(module, "__dict__", None)
        if not isinstance(namespace, dict):
            continue
        for name, value in list(namespace.items()):
            if type(value) is LazyKernel:
                namespace[name] = value.dispatcher
    _pending.clear()
    _jit = jit
