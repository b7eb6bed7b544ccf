"""The compile notice: a long stretch of numba compiling is reported while it lasts."""

from __future__ import annotations

import threading
import time

import pytest

from skelarm.compilewatch import GAP, compile_notice, notice_text

numba = pytest.importorskip("numba")
from numba.core import event  # noqa: E402


class _Notes:
    def __init__(self) -> None:
        self.seen: list[str | None] = []
        self.changed = threading.Condition()

    def __call__(self, text: str | None) -> None:
        with self.changed:
            self.seen.append(text)
            self.changed.notify_all()

    def wait_for(self, predicate: object, timeout: float = 30.0) -> bool:
        with self.changed:
            return self.changed.wait_for(lambda: predicate(self.seen), timeout)  # type: ignore[operator]


def test_a_long_compile_is_noted_while_it_lasts_and_cleared_after() -> None:
    notes = _Notes()
    with compile_notice(notes, after=0.2, every=0.2):
        event.start_event("numba:compile", data={})
        # A compile of two kernels, nested (a loop and its callee), as numba reports them.
        event.start_event("numba:compile", data={})
        assert notes.wait_for(lambda seen: len(seen) >= 2)  # noted, then again with the time
        event.end_event("numba:compile", data={})
        event.end_event("numba:compile", data={})
        assert notes.wait_for(lambda seen: seen[-1] is None)
    texts = notes.seen[:-1]
    assert all(text is not None and text.startswith("compiling numba kernels, ") for text in texts)
    assert notes.seen.count(None) == 1


def test_a_short_compile_is_not_noted_and_nothing_is_watched_after_leaving() -> None:
    notes = _Notes()
    with compile_notice(notes, after=30.0):
        event.start_event("numba:compile", data={})
        event.end_event("numba:compile", data={})
        time.sleep(GAP + 0.3)  # the stretch is over before it was worth a note
    event.start_event("numba:compile", data={})
    event.end_event("numba:compile", data={})
    assert notes.seen == []


def test_the_notice_says_what_and_why() -> None:
    assert notice_text(41.6) == (
        "compiling numba kernels, 42 s (first use after an install or upgrade; "
        "cached for later runs)"
    )


def test_compiles_started_counts_each_compilation_numba_starts() -> None:
    from skelarm.compilewatch import compiles_started

    before = compiles_started()
    event.start_event("numba:compile", data={})
    event.end_event("numba:compile", data={})
    numba.njit(lambda x: x + 1)(1)  # a real compile, of a function never seen
    assert compiles_started() == before + 2


def test_before_numba_is_imported_both_start_listening_when_the_kernels_import_it() -> None:
    # In a fresh process: the notice and the counter are set up before numba is
    # imported (as `skelarm run` and the GUI do), and numba's events reach both once
    # skelarm's kernels import it.
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(
        """
        import sys
        from skelarm import lazyjit
        from skelarm.compilewatch import compile_notice, compiles_started

        notes = []
        assert compiles_started() == 0
        with compile_notice(notes.append, after=0.0, every=60.0):
            assert "numba" not in sys.modules
            lazyjit.materialize()
            from numba.core import event
            event.start_event("numba:compile", data={})
            import time
            deadline = time.monotonic() + 30
            while not notes and time.monotonic() < deadline:
                time.sleep(0.05)
            event.end_event("numba:compile", data={})
        print(compiles_started(), notes[0] is not None and notes[0][:24], notes[-1])
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "compiling", "numba", "kernels,", "None"]
