"""Telling a user that numba is compiling, while it compiles.

On a cold kernel cache — the first run after installing or upgrading skelarm, or
after a change to a kernel file (`skelarm.kernelcache`) — a study's batched loop or an
MPC controller compiles for up to a minute before its first step, and a command shows
nothing meanwhile: no step is done, so no progress bar moves. `compile_notice` watches
numba's compile events (``numba:compile``) and, from a thread of its own (compiling
holds the caller's thread), reports a stretch of compiling that lasts: ``notify(text)``
after ``after`` seconds and every ``every`` seconds after with the time so far, and
``notify(None)`` when it is over. `skelarm.cli.ProgressBar.note` shows it on the bar's
line. Nothing is imported and no thread started until then: a command that never
compiles pays nothing. `compiles_started` counts the compilations instead, for a
program that asks (the GUI says "compiling" rather than "computing" while its first
step runs).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from skelarm import lazyjit

__all__ = ["GAP", "compile_notice", "compiles_started", "notice_text"]

GAP = 0.5
"""Seconds between two kernels' compiles that still count as one stretch of compiling
(a loop compiles its callees, then itself, then the next kernel…)."""


def notice_text(elapsed: float) -> str:
    """The notice for a stretch of compiling that has taken ``elapsed`` seconds."""
    return (
        f"compiling numba kernels, {elapsed:.0f} s (first use after an install or "
        "upgrade; cached for later runs)"
    )


class _Watch:
    """The compile events' listener and the thread that reports a long stretch."""

    def __init__(self, notify: Callable[[str | None], None], after: float, every: float) -> None:
        self.notify = notify
        self.after = after
        self.every = every
        self.lock = threading.Lock()
        self.depth = 0  # compiles in progress, nested ones included, on any thread
        self.since: float | None = None  # when the current stretch began
        self.ended = 0.0  # when the last compile ended
        self.stop = threading.Event()
        self.listener: Any = None
        self.thread: threading.Thread | None = None

    # The listener's side (numba calls these on the compiling thread).
    def started(self) -> None:
        with self.lock:
            self.depth += 1
            if self.since is None:
                self.since = time.monotonic()

    def finished(self) -> None:
        with self.lock:
            self.depth = max(0, self.depth - 1)
            if self.depth == 0:
                self.ended = time.monotonic()

    def listen(self) -> None:
        """Register with numba's events (numba is imported by now) and start reporting."""
        if self.stop.is_set() or self.listener is not None:
            return
        from numba.core import event

        watch = self

        class Listener(event.Listener):
            def on_start(self, _event: Any) -> None:
                watch.started()

            def on_end(self, _event: Any) -> None:
                watch.finished()

        self.listener = Listener()
        event.register("numba:compile", self.listener)
        self.thread = threading.Thread(target=self._report, name="compile-notice", daemon=True)
        self.thread.start()

    def _report(self) -> None:
        shown = False
        last = 0.0
        while not self.stop.wait(0.1):
            now = time.monotonic()
            with self.lock:
                if self.since is not None and self.depth == 0 and now - self.ended > GAP:
                    self.since = None  # the stretch is over
                since = self.since
            if since is None:
                if shown:
                    self.notify(None)
                    shown = False
                continue
            if now - since >= self.after and (not shown or now - last >= self.every):
                self.notify(notice_text(now - since))
                shown, last = True, now
        if shown:
            self.notify(None)

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
        if self.listener is not None:
            from numba.core import event

            event.unregister("numba:compile", self.listener)


@contextmanager
def compile_notice(
    notify: Callable[[str | None], None], *, after: float = 1.0, every: float = 1.0
) -> Iterator[None]:
    """Inside, call ``notify(text)`` once numba has been compiling for ``after`` seconds
    (and every ``every`` seconds after, the time so far in the text, `notice_text`), and
    ``notify(None)`` when that stretch of compiling ends. ``notify`` is called from a
    thread of its own. If numba is not imported yet, watching starts when skelarm's
    kernels import it (`skelarm.lazyjit.on_materialize`); nothing is watched after
    leaving."""
    watch = _Watch(notify, after, every)
    if "numba" in sys.modules:
        watch.listen()
    else:
        lazyjit.on_materialize(watch.listen)
    try:
        yield
    finally:
        watch.close()


_compiles = 0
_counting = False
_count_lock = threading.Lock()


def compiles_started() -> int:
    """How many numba compilations (not loads from its on-disk cache) have started in
    this process, on any thread, since the first call of this function; counted from
    when skelarm's kernels import numba if it is not imported yet (this imports no
    numba)."""
    global _counting
    with _count_lock:
        start = not _counting
        _counting = True
    if start:
        if "numba" in sys.modules:
            _count()
        else:
            lazyjit.on_materialize(_count)
    return _compiles


def _count() -> None:
    from numba.core import event

    class Counter(event.Listener):
        def on_start(self, _event: Any) -> None:
            global _compiles
            with _count_lock:
                _compiles += 1

        def on_end(self, _event: Any) -> None:
            pass

    event.register("numba:compile", Counter())
