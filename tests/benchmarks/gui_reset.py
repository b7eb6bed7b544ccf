"""The GUI thread's longest stall around a reset (Backspace) and a loop restart of the
simulator (a script, not a test): offscreen, the ellipse example.

A 16 ms QTimer counts ticks on the GUI thread; the longest gap between two of its
ticks in the 1.5 s after each Backspace (sent as a real key press to the arm view) is
what the user feels as lag. Then, with ``loop`` on, the longest gap in the 0.5 s
around each loop restart. Usage::

    QT_QPA_PLATFORM=offscreen uv run python tests/benchmarks/gui_reset.py [SCENARIO] [--resets N]
"""

from __future__ import annotations

import argparse
import itertools
import os
import time

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QCoreApplication, QEventLoop, Qt, QTimer
from PySide6.QtTest import QTest

from skelarm_gui.app import open_window, prepare_scenario


class Probe:
    """Ticks of a 16 ms timer on the GUI thread, with their wall times."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.timer = QTimer()
        self.timer.setInterval(16)
        self.timer.timeout.connect(lambda: self.times.append(time.perf_counter()))
        self.timer.start()

    def longest_gap(self, start: float, end: float) -> float:
        """The longest interval between ticks (or the window's ends) in [start, end]."""
        inside = [start, *(t for t in self.times if start <= t <= end), end]
        return max(b - a for a, b in itertools.pairwise(inside))


def spin(seconds: float) -> None:
    """Run the event loop for ``seconds`` of wall time."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        QCoreApplication.processEvents(QEventLoop.ProcessEventsFlag.AllEvents, 5)
        time.sleep(0.001)


def main() -> None:
    """Print the longest GUI-thread gap after each reset and around each loop restart."""
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", nargs="?", default="examples/ellipse.toml")
    parser.add_argument("--resets", type=int, default=6)
    parser.add_argument("--loops", type=int, default=2)
    args = parser.parse_args()
    window = open_window(prepare_scenario(args.scenario), kind="simulator", record=False)
    window.show()
    probe = Probe()
    while window.first_step_pending or window.background is not None:
        spin(0.05)
    spin(1.0)
    idle = []
    for _ in range(3):  # the same windows without a reset: what the run alone costs
        start = time.perf_counter()
        spin(1.5)
        idle.append(probe.longest_gap(start, time.perf_counter()))
    print("no reset, same windows (ms):", " ".join(f"{g * 1000:.0f}" for g in idle), flush=True)
    gaps = []
    handler = []  # the key press is delivered at once: its handler's own time
    for _ in range(args.resets):
        start = time.perf_counter()
        QTest.keyClick(window.view, Qt.Key.Key_Backspace)
        handler.append(time.perf_counter() - start)
        spin(1.5)
        gaps.append(probe.longest_gap(start, time.perf_counter()))
    print("reset gaps (ms):", " ".join(f"{g * 1000:.0f}" for g in gaps), flush=True)
    print("Backspace handler (ms):", " ".join(f"{g * 1000:.1f}" for g in handler), flush=True)
    if window.loop_box is not None and args.loops > 0:
        window.speed_box.setValue(4.0)
        window.loop_box.setChecked(True)
        restarts: list[float] = []
        session_restarts = 0
        start = time.perf_counter()
        while len(restarts) < args.loops and time.perf_counter() - start < 60:
            spin(0.005)
            count = sum(1 for r in window.session.retargets if r.get("restart"))
            if count > session_restarts:
                session_restarts = count
                restarts.append(time.perf_counter())
        spin(0.3)
        loop_gaps = [probe.longest_gap(t - 0.25, t + 0.25) for t in restarts]
        print("loop restart gaps (ms):", " ".join(f"{g * 1000:.0f}" for g in loop_gaps))
    window.close()


if __name__ == "__main__":
    main()
