"""Compiled passes shared out over threads: one pool per process, the caller working too.

Kernels that release the GIL (the path IK of many paths, `skelarm.ik`; the reaching
references and the batched metric passes of skelarm-tasks-reaching) cut their work
into ranges that are computed alone, so the split changes no number, and run the
ranges of one call at once. In a study they run while another thread runs Python (the
main thread building scenarios, holding the GIL most of the time). Every thread start
and every hand-over then waits for the GIL — up to the interpreter's switch interval,
5 ms, each — so a pool started per call, whose threads each run Python to start and to
take their range, cost a batch of 128 references ~20 ms of such waits on top of its
~20 ms of work (measured). Here the threads are started once, and the calling thread
takes the first range itself.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

__all__ = ["share_out"]

_pools: dict[int, ThreadPoolExecutor] = {}
_lock = threading.Lock()


def _forget_pools() -> None:
    """In a forked child: the parent's pool threads do not exist there, and a pool that
    thinks it has idle threads would queue work nobody runs; the child makes its own."""
    global _lock
    _lock = threading.Lock()
    _pools.clear()


os.register_at_fork(after_in_child=_forget_pools)


def _pool(threads: int) -> ThreadPoolExecutor:
    """The process's pool of ``threads`` threads (made on first use, kept: idle, they
    wait on their queue and cost nothing)."""
    with _lock:
        pool = _pools.get(threads)
        if pool is None:
            pool = _pools[threads] = ThreadPoolExecutor(
                threads, thread_name_prefix="skelarm-passes"
            )
        return pool


def share_out(part: Callable[[int, int], None], bounds: Sequence[int]) -> None:
    """``part(bounds[w], bounds[w + 1])`` for every range w, at once: the first on this
    thread, the others on the process's pool (``part`` should release the GIL: a
    compiled nogil pass). Returns when every range is done; an error in any range is
    raised here (after the others finished)."""
    ranges = len(bounds) - 1
    if ranges <= 1:
        if ranges == 1:
            part(bounds[0], bounds[1])
        return
    others = [_pool(ranges - 1).submit(part, bounds[w], bounds[w + 1]) for w in range(1, ranges)]
    try:
        part(bounds[0], bounds[1])
    finally:
        for other in others:
            other.result()
