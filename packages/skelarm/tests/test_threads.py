"""`share_out`: every range once, the first on the calling thread, errors after the rest."""

from __future__ import annotations

import threading

import pytest

from skelarm.threads import share_out


def test_every_range_runs_once_and_the_first_on_the_calling_thread() -> None:
    seen: list[tuple[int, int, str]] = []
    lock = threading.Lock()

    def part(a0: int, a1: int) -> None:
        with lock:
            seen.append((a0, a1, threading.current_thread().name))

    share_out(part, [0, 3, 7, 12])
    assert sorted((a0, a1) for a0, a1, _ in seen) == [(0, 3), (3, 7), (7, 12)]
    assert (
        dict(((a0, a1), name) for a0, a1, name in seen)[(0, 3)] == threading.current_thread().name
    )
    assert all(name.startswith("skelarm-passes") for a0, _, name in seen if a0 > 0)
    seen.clear()
    share_out(part, [0, 5])  # one range: here, no pool
    assert seen == [(0, 5, threading.current_thread().name)]


def test_an_error_in_a_range_is_raised_once_every_range_is_done() -> None:
    done: list[int] = []
    release = threading.Event()

    def part(a0: int, a1: int) -> None:
        if a0 == 4:
            raise ValueError("range 4")
        if a0 == 0:
            release.wait(5.0)  # the failing range finishes first, this one after
        done.append(a0)

    def failing_then_release(a0: int, a1: int) -> None:
        try:
            part(a0, a1)
        finally:
            if a0 == 4:
                release.set()

    with pytest.raises(ValueError, match="range 4"):
        share_out(failing_then_release, [0, 2, 4, 6])
    assert sorted(done) == [0, 2]


def test_a_forked_child_shares_out_on_threads_of_its_own() -> None:
    import multiprocessing

    share_out(lambda a0, a1: None, [0, 1, 2])  # the parent's pool exists now
    context = multiprocessing.get_context("fork")
    with context.Pool(1) as pool:
        assert pool.apply_async(_shares_out_here).get(timeout=60) == [(0, 1), (1, 2)]


def _shares_out_here() -> list[tuple[int, int]]:
    seen: list[tuple[int, int]] = []
    lock = threading.Lock()

    def part(a0: int, a1: int) -> None:
        with lock:
            seen.append((a0, a1))

    share_out(part, [0, 1, 2])
    return sorted(seen)
