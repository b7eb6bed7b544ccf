"""Compiled kernels that cost nothing until one is called.

Importing numba takes ~0.5–1 s, which commands such as ``skelarm --version``,
``plugins`` or ``validate`` never need. So the kernel modules mark their functions with
`kernel` instead of ``numba.njit``: each stays a plain function behind a small proxy
(its first few calls from Python, `CALL_BUDGET`, run as plain Python) until a kernel
is called more often than that, or `materialize` is called. Then numba is
imported once, every marked function becomes ``numba.njit(cache=True, nogil=True)``
of itself, and the proxies are replaced by those dispatchers in the globals of every
module that holds one — numba resolves a kernel's callees from its globals when it
compiles it, and Python callers then call the dispatcher directly, at no extra cost.
Nothing is compiled here: each dispatcher compiles (or loads from the on-disk cache)
the signatures it is called with, so a run compiles only what it calls.

Code outside skelarm that wants the kernels inside its own ``numba.njit`` functions
imports `skelarm.kernels`, which materializes them on import.

Compiling is not always worth it: a short run finishes interpreted before numba could
even be imported. `python_function` gives any kernel as plain Python — its own source
(``py_func``) run by the interpreter, every kernel it calls likewise — without
importing numba, and `prefer_python` is the rule for when to use it (see
``docs/kernel.md``, "Tiered runs"). Both tiers run the same function, so results
agree (bit for bit wherever numba and CPython round alike, which is everywhere in
skelarm's laws but a libm call here and there).
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import threading
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "CALL_BUDGET",
    "COMPILE_COST",
    "IMPORT_COST",
    "INTERPRETED_LIMIT",
    "LOAD_COST",
    "LazyKernel",
    "always_compile",
    "cached_on_disk",
    "compiled_here",
    "compiling",
    "inline_kernel",
    "kernel",
    "materialize",
    "materialized",
    "on_materialize",
    "prefer_python",
    "python_function",
    "source_function",
]

_pending: list[LazyKernel] = []
_hooks: list[Callable[[], None]] = []
_jit: Callable[[Callable[..., Any]], Any] | None = None  # numba.njit(...) once materialized
_inline: set[Callable[..., Any]] = set()  # the py_funcs of `inline_kernel`s

CALL_BUDGET = 64
"""Calls of a kernel from Python that run as plain Python before numba is loaded: a
controller's set-up calls (sizes, views, a start pose's Jacobian) need no numba, a
kernel called per step (a Python loop) gets compiled."""

IMPORT_COST = 0.6
"""CPU seconds to import numba (measured: 0.5–0.9 s with bytecode compiled)."""
LOAD_COST = 0.4
"""CPU seconds, at least, to get a run's compiled kernels (loop, law, plant) from a
warm on-disk cache."""
COMPILE_COST = 1.5
"""CPU seconds, at least, to compile one kernel and its callees (measured 1.8 s for the
run loop, 4 s for computed torque, 5 s for the plant step, 10 s for the IK)."""
INTERPRETED_LIMIT = 10.0
"""CPU seconds of interpreted work beyond which `prefer_python` always says compile."""


class LazyKernel:
    """A function to be compiled by numba when first needed; calls and attributes go to
    the dispatcher (``py_func`` is the Python function).

    Its first `CALL_BUDGET` calls from Python, while numba is not loaded, run the
    function as plain Python (`python_function`); the next one materializes.
    """

    def __init__(self, func: Callable[..., Any]) -> None:
        self.py_func = func
        self.dispatcher: Any = None
        self.python: Callable[..., Any] | None = None  # python_function(self), once made
        self.calls = 0  # calls run as plain Python (up to CALL_BUDGET)
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__doc__ = func.__doc__
        self.__wrapped__ = func

    def __call__(self, *args: Any) -> Any:
        if self.dispatcher is None:
            # Before numba is loaded, a few calls from Python (setting a controller up:
            # sizes, views, a Jacobian) run as plain Python; more of them compile.
            if self.calls < CALL_BUDGET:
                self.calls += 1
                if self.python is None:
                    self.python = python_function(self)
                return self.python(*args)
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


def kernel(
    func: Callable[..., Any] | None = None, *, interpreted: Callable[..., Any] | None = None
) -> Any:
    """Mark ``func`` as a numba kernel (``njit(cache=True, nogil=True)``), compiled lazily.

    Once kernels are materialized this is ``numba.njit`` itself. ``interpreted`` is what
    `python_function` runs instead of ``func``, for a kernel whose body only numba can
    run (one calling an intrinsic): ``@kernel(interpreted=time.monotonic)``.
    """
    if func is None:
        return functools.partial(kernel, interpreted=interpreted)
    if interpreted is not None:
        _stand_ins[func] = interpreted
    if _jit is not None:
        return _jit(func)
    proxy = LazyKernel(func)
    _pending.append(proxy)
    return proxy


def inline_kernel(
    func: Callable[..., Any] | None = None, *, interpreted: Callable[..., Any] | None = None
) -> Any:
    """`kernel`, inlined by numba into every kernel that calls it (``inline="always"``).

    For the small helpers a law calls once per arm and step: a call that passes arrays
    costs their reference counting (a runtime call per array, each way), more than a
    two-link helper's own arithmetic; inlined, numba drops those pairs. The caller's
    code (and its on-disk cache) then holds the helper's body. ``interpreted`` as for
    `kernel`.
    """
    if func is None:
        return functools.partial(inline_kernel, interpreted=interpreted)
    if interpreted is not None:
        _stand_ins[func] = interpreted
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
    """Import numba and turn every pending kernel into its dispatcher (idempotent, and
    safe from any thread: a study builds references on a thread of its own)."""
    if _jit is not None:
        return
    with _materialize_lock:
        if _jit is None:
            _materialize()


_materialize_lock = threading.RLock()


def _materialize() -> None:
    global _jit
    import numba

    from skelarm.kernelcache import guard

    guard()  # before anything compiles or loads: no cache entry with stale callees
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


# --------------------------------------------------------------------------------------
# The interpreted tier
# --------------------------------------------------------------------------------------
_stand_ins: dict[Callable[..., Any], Callable[..., Any]] = {}
_twins: dict[Callable[..., Any], Callable[..., Any]] = {}  # py_func -> its plain-Python twin
_shadows: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}  # id(globals) -> (them, twin's)
_twin_lock = threading.RLock()
_spent: dict[tuple[Any, ...], float] = {}  # estimated interpreted seconds, per function set
_always_compile = False
_compiling = 0  # open `compiling` blocks


def always_compile(value: bool = True) -> None:
    """Make `prefer_python` always say compile (``False``: back to tiering), for a
    process that knows it will run long (a benchmark of the compiled paths)."""
    global _always_compile
    _always_compile = bool(value)


@contextmanager
def compiling() -> Iterator[None]:
    """Inside this block (in any thread) `prefer_python` says compile: for work that
    repeats and must run compiled, such as a study's runs (nestable)."""
    global _compiling
    with _twin_lock:
        _compiling += 1
    try:
        yield
    finally:
        with _twin_lock:
            _compiling -= 1


def _py_func(value: Any) -> Callable[..., Any] | None:
    """The Python function behind a lazy kernel or a numba dispatcher (else None)."""
    if type(value) is LazyKernel:
        return value.py_func
    if type(value).__module__.startswith("numba."):
        return getattr(value, "py_func", None)
    return None


def source_function(function: Any) -> Any:
    """The Python function a kernel or numba dispatcher compiles (else ``function``):
    one identity for the same kernel whether it is reached through its lazy proxy
    (held since before numba was loaded) or through the dispatcher that replaced it."""
    return _py_func(function) or function


def python_function(function: Any) -> Callable[..., Any]:
    """``function`` (a `kernel`, any ``numba.njit`` dispatcher, or a plain function) as
    plain Python: its ``py_func`` run by the interpreter, calling every kernel it finds
    in its module's globals as plain Python too. Imports no numba, compiles nothing.

    The twin is made once per function, over a copy of its module's globals taken when
    first needed (numba freezes a kernel's globals when it compiles it, too); calling
    it is a plain function call, safe from any thread. Arrays in, arrays out, the same
    arguments as the kernel.
    """
    func = _py_func(function)
    if func is None:
        if not isinstance(function, types.FunctionType):
            raise TypeError(f"not a kernel or a function: {function!r}")
        func = function
    with _twin_lock:
        return _twin(func)


def _twin(func: Callable[..., Any]) -> Callable[..., Any]:
    twin = _twins.get(func)
    if twin is not None:
        return twin
    stand_in = _stand_ins.get(func)
    if stand_in is not None:
        _twins[func] = stand_in
        return stand_in
    code = getattr(func, "__code__", None)
    if code is None:  # a builtin or other callable: already plain Python
        return func
    namespace = _shadow(func.__globals__)
    twin = _twins.get(func)  # made meanwhile if func's module calls it by name
    if twin is None:
        twin = types.FunctionType(
            code,
            namespace,
            func.__name__,
            func.__defaults__,
            func.__closure__,
        )
        functools.update_wrapper(twin, func)
        _twins[func] = twin
    return twin


def _shadow(namespace: dict[str, Any]) -> dict[str, Any]:
    """A copy of a module's globals with each kernel in it replaced by its twin."""
    entry = _shadows.get(id(namespace))
    if entry is not None and entry[0] is namespace:
        return entry[1]
    shadow = dict(namespace)
    _shadows[id(namespace)] = (namespace, shadow)  # before filling: kernels call each other
    for name, value in namespace.items():
        inner = _py_func(value)
        if inner is not None:
            shadow[name] = _twin(inner)
    return shadow


def compiled_here(function: Any) -> bool:
    """Whether ``function`` (a kernel or dispatcher) has compiled code in this process."""
    dispatcher = function.dispatcher if type(function) is LazyKernel else function
    if dispatcher is None or _py_func(dispatcher) is None:
        return False
    return bool(dispatcher.signatures)


def cached_on_disk(function: Any) -> bool:
    """Whether numba's on-disk cache holds code of ``function`` (a kernel) newer than its
    source: the index file numba would read, in ``NUMBA_CACHE_DIR`` or the source's
    ``__pycache__`` (other cache locations read as not cached). Imports no numba."""
    func = _py_func(function) or function
    code = getattr(func, "__code__", None)
    source = getattr(code, "co_filename", None)
    if code is None or not source or not os.path.isfile(source):
        return False
    module = os.path.splitext(os.path.basename(source))[0]
    name = f"{module}.{func.__qualname__}".replace("<", "").replace(">", "")
    version = f"py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}"
    index = f"{name}-{code.co_firstlineno}.{version}.nbi"
    folder = os.path.dirname(os.path.abspath(source))
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:  # numba's UserProvidedCacheLocator
        digest = hashlib.sha1(folder.encode()).hexdigest()
        cache = os.path.join(root, f"{os.path.basename(folder)}_{digest}")
    else:  # its InTreeCacheLocator
        cache = os.path.join(folder, "__pycache__")
    try:
        return os.stat(os.path.join(cache, index)).st_mtime >= os.stat(source).st_mtime
    except OSError:
        return False


def prefer_python(estimate: float, *functions: Any) -> bool:
    """Whether work that takes ``estimate`` CPU seconds interpreted, and that the
    compiled ``functions`` would do, should rather run as plain Python (`python_function`).

    No when the functions are all compiled in this process already, or the estimate
    exceeds `INTERPRETED_LIMIT` (long work gets compiled code, and so warms the cache
    for the next time). Otherwise yes while the interpreted work on these functions in
    this process, this piece included, stays below what getting them compiled costs:
    importing numba (`IMPORT_COST`, unless it is loaded), loading them from the on-disk
    cache (`LOAD_COST`), and `COMPILE_COST` for each not cached there (`cached_on_disk`).
    That is ski rental: a process doing the same work again and again (a benchmark, the
    GUI, a notebook) interprets until it has spent what compiling costs, then compiles,
    so it never pays more than twice the better choice in hindsight.
    """
    if _always_compile or _compiling or estimate > INTERPRETED_LIMIT:
        return False
    if functions and all(compiled_here(f) for f in functions):
        return False
    cost = LOAD_COST + (0.0 if _jit is not None else IMPORT_COST)
    for function in functions:
        if not compiled_here(function) and not cached_on_disk(function):
            cost += COMPILE_COST
    key = tuple(_py_func(f) or f for f in functions)
    with _twin_lock:
        spent = _spent.get(key, 0.0) + estimate
        if spent >= cost:
            return False
        _spent[key] = spent
    return True
