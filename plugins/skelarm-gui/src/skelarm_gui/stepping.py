"""`BackgroundStep`: plant steps run in a worker thread, for controllers so slow that a
single step overruns a timer tick's budget (an MPC with a long horizon: ~0.5 s a step).

The live windows step inline while a step is cheap. Once one step costs more than the
tick's budget, they hand each batch of steps to a `BackgroundStep` and keep ticking:
the timer redraws, the mouse and the keys are handled, and the batch's result is
taken (on the GUI thread) once `done`. While a batch runs the GUI thread does not
touch the live plant: it draws the last finished state (and picks on a copy of it),
and anything that changes the run first waits for the batch (`LiveWindow.settle`).

The *first* step of a session always runs in the worker, whatever its cost: it is
the one that compiles (numba compiles a kernel at its first call with a signature, in
seconds to a minute when the on-disk cache is cold). `compiles_started` counts numba's
compilations (cache misses, in any thread), so the window can say that it is
compiling rather than just computing.

A daemon thread per batch (not a pool): a controller that never returns must not
keep the program from exiting when its window is closed.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

__all__ = ["BackgroundStep", "compiles_started"]

T = TypeVar("T")

_compiles = 0
_watching = False
_watch_lock = threading.Lock()


def compiles_started() -> int:
    """How many numba compilations (not loads from its on-disk cache) have started in
    this process since numba was first seen here; 0 while numba is not imported (this
    imports no numba)."""
    global _watching
    if not _watching and "numba" in sys.modules:
        with _watch_lock:
            if not _watching:
                _watch_compiles()
                _watching = True
    return _compiles


def _watch_compiles() -> None:
    from numba.core import event

    class _Counter(event.Listener):
        def on_start(self, _event: Any) -> None:
            global _compiles
            with _watch_lock:  # compiles start on whichever thread calls a kernel
                _compiles += 1

        def on_end(self, _event: Any) -> None:
            pass

    event.register("numba:compile", _Counter())


class BackgroundStep(Generic[T]):
    """Run ``work()`` in a new daemon thread at once; `result` returns its value or
    raises its exception (on the calling thread)."""

    def __init__(self, work: Callable[[], T]) -> None:
        self._work = work
        self._finished = threading.Event()
        self._value: T | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._main, name="skelarm-step", daemon=True)
        self._thread.start()

    def _main(self) -> None:
        try:
            self._value = self._work()
        except BaseException as exc:  # handed to the GUI thread by `result`
            self._error = exc
        finally:
            self._finished.set()

    def done(self) -> bool:
        """Whether the work has finished (returned or raised)."""
        return self._finished.is_set()

    def result(self) -> T:
        """Wait for the work; its return value, or its exception raised here."""
        self._finished.wait()
        if self._error is not None:
            raise self._error
        return self._value  # type: ignore[return-value]
