"""A modal dialog of the simulator (Export…, Video…, the question before closing)
pauses the run while it is open and resumes it after: its own event loop goes on
firing the window's timer, so the run went on recording behind the dialog, and the
log exported held what happened while its name was being chosen. Real widgets; the
dialog's event loop is played by ticks of the window's timer on a fake clock."""

from __future__ import annotations

from typing import Any

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFileDialog

from skelarm import StateLog, load_scenario
from skelarm_gui.live import TICK_MS
from skelarm_gui.simulator import SimulatorWindow


class FakeClock:
    """A wall clock that moves only when told to (s)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def running(qtbot, registry, reach_file):
    """A simulator running on a fake clock, 20 ticks into its run."""
    clock = FakeClock()
    window = SimulatorWindow(
        load_scenario(reach_file, registry=registry), autostart=False, clock=clock
    )
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()

    def ticks(count: int) -> None:
        for _ in range(count):
            clock.now += TICK_MS / 1000
            window._tick()
            window.settle()  # the first step runs in the worker

    window.ticks = ticks  # type: ignore[attr-defined]
    ticks(20)
    assert window.running and window.session.simulation.step_index > 100
    return window


def _dialog(window: SimulatorWindow, seen: list[Any], answer: Any):
    """A stand-in for a modal dialog: notes whether the run is paused when it opens,
    lets the timer fire 30 times (half a second) as the dialog's event loop does, and
    answers ``answer``."""

    def dialog(*_args: Any, **_kwargs: Any) -> Any:
        steps = window.session.simulation.step_index
        seen.append((window.running, window.pause_button.text()))
        window.ticks(30)
        seen.append(window.session.simulation.step_index - steps)
        return answer

    return dialog


def test_export_pauses_the_run_while_its_dialog_is_open(running, tmp_path, monkeypatch, qtbot):
    window = running
    steps = window.session.simulation.step_index
    seen: list[Any] = []
    path = tmp_path / "run.sklog.npz"
    monkeypatch.setattr(QFileDialog, "getSaveFileName", _dialog(window, seen, (str(path), "")))
    qtbot.mouseClick(window.export_button, Qt.MouseButton.LeftButton)
    assert seen == [(False, "Resume"), 0]  # paused while open: no step behind it
    assert len(StateLog.load(path)) == steps  # the run until the click
    assert window.running and window.pause_button.text() == "Pause"  # resumed after
    window.ticks(5)
    assert window.session.simulation.step_index > steps


def test_a_cancelled_video_dialog_resumes_the_run(running, monkeypatch, qtbot):
    window = running
    steps = window.session.simulation.step_index
    seen: list[Any] = []
    monkeypatch.setattr(QFileDialog, "getSaveFileName", _dialog(window, seen, ("", "")))
    qtbot.mouseClick(window.video_button, Qt.MouseButton.LeftButton)
    assert seen == [(False, "Resume"), 0]
    assert window.session.simulation.step_index == steps and window.running


def test_a_paused_run_stays_paused_after_the_dialog(running, tmp_path, monkeypatch, qtbot):
    window = running
    qtbot.keyClick(window.view, Qt.Key.Key_Space)
    seen: list[Any] = []
    path = tmp_path / "run.sklog.npz"
    monkeypatch.setattr(QFileDialog, "getSaveFileName", _dialog(window, seen, (str(path), "")))
    qtbot.mouseClick(window.export_button, Qt.MouseButton.LeftButton)
    assert seen == [(False, "Resume"), 0] and not window.running


def test_the_question_before_closing_pauses_the_run_and_a_cancel_resumes_it(running, monkeypatch):
    window = running
    window.ticks(60)  # over a second recorded: closing asks
    steps = window.session.simulation.step_index
    seen: list[Any] = []
    monkeypatch.setattr(window, "confirm_close", _dialog(window, seen, "cancel"))
    window.close()
    assert seen == [(False, "Resume"), 0]
    assert window.isVisible() and window.running  # not closed; running again
    assert window.session.simulation.step_index == steps
