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
seconds to a minute when the on-disk cache is cold). The kernel's
`skelarm.compilewatch.compiles_started` counts numba's compilations (cache misses, on
any thread), so the window can say that it is compiling rather than just computing.

A daemon thread per batch (not a pool): a controller that never returns must not
keep the program from exiting when its window is closed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["BackgroundStep"]

T = TypeVar("T")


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
