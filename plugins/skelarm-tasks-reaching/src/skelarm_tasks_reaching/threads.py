"""Compiled passes shared out over threads: one pool per process, the caller working too.

The reference builder (`skelarm_tasks_reaching.reference`) and the batched metric
passes (`skelarm_tasks_reaching.metrics`) cut their work into ranges that are computed
alone, so the split changes no number, and run the ranges of one call at once. In a
study they run while another thread runs Python (the main thread building scenarios,
holding the GIL most of the time). Every thread start and every hand-over then waits
for the GIL — up to the interpreter's switch interval, 5 ms, each — so a pool started
per call, whose threads each run Python to start and to take their range, cost a batch
of 128 references ~20 ms of such waits on top of its ~20 ms of work (measured). Here
the threads are started once, and the calling thread takes the first range itself.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

__all__ = ["share_out"]

_pools: dict[int, ThreadPoolExecutor] = {}
_lock = threading.Lock()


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
