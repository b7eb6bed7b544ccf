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
    """One `compile_notice`'s state and the thread that reports a long stretch."""

    def __init__(self, notify: Callable[[str | None], None], after: float, every: float) -> None:
        self.notify = notify
        self.after = after
        self.every = every
        self.lock = threading.Lock()
        self.depth = 0  # compiles in progress, nested ones included, on any thread
        self.since: float | None = None  # when the current stretch began
        self.ended = 0.0  # when the last compile ended
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None

    # What `_events` calls, on the compiling thread.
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

    def begin(self) -> None:
        """Start reporting (once numba's events reach `_events`)."""
        with self.lock:
            if self.stop.is_set() or self.thread is not None:
                return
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
        with self.lock:
            self.stop.set()
            thread = self.thread
        if thread is not None:
            thread.join()


class _Events:
    """numba's compile events, listened to once per process (from the first call of
    `compile_notice` or `compiles_started`): they count the compilations and reach every
    open watch."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.compiles = 0
        self.watches: list[_Watch] = []
        self.asked = False  # listening has been asked for (now, or once numba is imported)
        self.listening = False  # registered with numba

    def listen(self) -> None:
        """Register with numba's events now if numba is imported, else when skelarm's
        kernels import it (`skelarm.lazyjit.on_materialize`); once."""
        with self.lock:
            if self.asked:
                return
            self.asked = True
        if "numba" in sys.modules:
            self._register()
        else:
            lazyjit.on_materialize(self._register)

    def _register(self) -> None:
        from numba.core import event

        events = self

        class Listener(event.Listener):
            def on_start(self, _event: Any) -> None:
                events.started()

            def on_end(self, _event: Any) -> None:
                events.finished()

        event.register("numba:compile", Listener())
        with self.lock:
            self.listening = True
            watches = list(self.watches)
        for watch in watches:
            watch.begin()

    def add(self, watch: _Watch) -> None:
        with self.lock:
            self.watches.append(watch)
            listening = self.listening
        if listening:
            watch.begin()
        else:
            self.listen()

    def drop(self, watch: _Watch) -> None:
        with self.lock:
            self.watches.remove(watch)

    def started(self) -> None:
        with self.lock:
            self.compiles += 1
            watches = list(self.watches)
        for watch in watches:
            watch.started()

    def finished(self) -> None:
        with self.lock:
            watches = list(self.watches)
        for watch in watches:
            watch.finished()


_events = _Events()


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
    _events.add(watch)
    try:
        yield
    finally:
        _events.drop(watch)
        watch.close()


def compiles_started() -> int:
    """How many numba compilations (not loads from its on-disk cache) have started in
    this process, on any thread, since skelarm began listening to numba's compile events
    (the first call of this function or of `compile_notice`; from when skelarm's kernels
    import numba, if it is not imported yet: this imports no numba)."""
    _events.listen()
    with _events.lock:
        return _events.compiles
