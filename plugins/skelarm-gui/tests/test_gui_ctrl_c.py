"""Ctrl-C in the terminal while a window is open: the windows close as their close
buttons close them (asking first where they ask), then 130 and one line; a close the
user refuses keeps the window and cancels the interrupt. Real widgets, a real SIGINT."""

from __future__ import annotations

import os
import signal

import pytest
from PySide6.QtCore import QTimer
from PySide6.QtGui import QCloseEvent
from PySide6.QtWidgets import QWidget

from skelarm_gui.scene import ensure_application, run_until_closed


class Window(QWidget):
    """Refuses the first ``refusals`` closes, as a window whose save dialog was cancelled;
    after a refusal the user closes it again (from the event loop, as a click would)."""

    def __init__(self, refusals: int = 0) -> None:
        super().__init__()
        self.refusals = refusals
        self.asked = 0

    def closeEvent(self, event: QCloseEvent) -> None:
        self.asked += 1
        if self.asked <= self.refusals:
            event.ignore()
            QTimer.singleShot(0, self.close)
        else:
            event.accept()


def _interrupt_after(ms: int) -> None:
    QTimer.singleShot(ms, lambda: os.kill(os.getpid(), signal.SIGINT))


def test_ctrl_c_closes_the_windows_and_returns_130(capsys: pytest.CaptureFixture[str]) -> None:
    app = ensure_application()
    before = signal.getsignal(signal.SIGINT)
    window = Window()
    window.show()
    _interrupt_after(50)
    assert run_until_closed(app, "skelarm-gui") == 130
    assert window.asked == 1 and not window.isVisible()
    assert capsys.readouterr().err == "skelarm-gui: interrupted\n"
    assert signal.getsignal(signal.SIGINT) is before  # Ctrl-C is the caller's again


def test_a_refused_close_keeps_the_window_and_cancels_the_interrupt(
    capsys: pytest.CaptureFixture[str],
) -> None:
    app = ensure_application()
    window = Window(refusals=1)
    window.show()
    _interrupt_after(50)
    assert run_until_closed(app, "skelarm-gui") == 0
    assert window.asked == 2 and not window.isVisible()
    assert capsys.readouterr().err == ""


def _second_ctrl_c_when_a_dialog_is_up(app) -> tuple[list[str], QTimer]:
    """Once a modal dialog is up (the close asking about a recording), send a second
    SIGINT, as a user pressing Ctrl-C again in the terminal; returns the dialogs'
    titles seen and the polling timer (stop it after the event loop). If the windows
    are still open long after that, end the event loop with 99 so a regression fails
    the test instead of hanging it."""
    seen: list[str] = []
    polls_after = [0]
    poll = QTimer(app)

    def check() -> None:
        box = app.activeModalWidget()
        if not seen and box is not None:
            seen.append(box.windowTitle())
            os.kill(os.getpid(), signal.SIGINT)
        elif seen:
            polls_after[0] += 1
            if polls_after[0] > 400:
                poll.stop()
                app.exit(99)

    poll.timeout.connect(check)
    poll.start(10)
    return seen, poll


def _simulator_with_a_recording(registry, reach_file):
    from skelarm import load_scenario
    from skelarm_gui.simulator import SimulatorWindow

    window = SimulatorWindow(load_scenario(reach_file, registry=registry), autostart=False)
    window.advance(600)  # 1.2 s recorded, not exported
    return window


def _recorder_with_a_recording(registry, reach_file):
    import numpy as np

    from skelarm import Skeleton
    from skelarm_gui.recorder import TeachRecorderWindow
    from skelarm_gui.recorder_session import TeachRecorder

    arm = Skeleton.from_toml(reach_file)
    window = TeachRecorderWindow(TeachRecorder(arm, mode="ik"), autostart=False)
    window.record()
    window.recorder.grab(arm.tip)
    window.recorder.drag(arm.tip + np.array([0.0, -0.1]))
    window.advance(0.5)  # still recording: Ctrl-C must not lose it either
    return window


@pytest.mark.parametrize("first", ["ctrl-c", "ctrl-q"])
@pytest.mark.parametrize("opened", [_simulator_with_a_recording, _recorder_with_a_recording])
def test_a_ctrl_c_while_the_close_asks_keeps_the_recording_and_exits_130(
    qtbot, registry, reach_file, tmp_path, monkeypatch, capsys, opened, first
):
    # Seen under Xvfb: a Ctrl-C while "save the recording?" was up (the second one, or
    # one after Ctrl+Q asked) closed the dialog as Cancel, the window ran on and the
    # terminal said nothing.
    from skelarm import StateLog
    from skelarm_gui.session import recovery_dir

    monkeypatch.undo()  # the real dialogs (conftest answers them otherwise)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    app = ensure_application()
    window = opened(registry, reach_file)
    qtbot.addWidget(window)
    window.show()
    seen, poll = _second_ctrl_c_when_a_dialog_is_up(app)
    if first == "ctrl-c":
        _interrupt_after(50)
    else:
        QTimer.singleShot(50, window.close)  # what Ctrl+Q does
    code = run_until_closed(app, "skelarm-gui")
    poll.stop()
    # A window a regression left open must not ask again when the test closes it.
    from skelarm_gui.recorder import TeachRecorderWindow
    from skelarm_gui.simulator import SimulatorWindow

    monkeypatch.setattr(SimulatorWindow, "confirm_close", lambda self: "discard")
    monkeypatch.setattr(TeachRecorderWindow, "confirm_discard", lambda self: True)
    assert code == 130
    assert len(seen) == 1 and not window.isVisible()
    kept = sorted(recovery_dir().glob("recording-*.sklog.npz"))
    assert len(kept) == 1 and len(StateLog.load(kept[0])) > 10
    assert capsys.readouterr().err == (
        f"skelarm-gui: the unsaved recording is kept in {kept[0]}\nskelarm-gui: interrupted\n"
    )


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
@pytest.mark.parametrize("opened", [_simulator_with_a_recording, _recorder_with_a_recording])
def test_sigterm_or_sighup_keeps_the_unsaved_recording_and_exits(
    qtbot, registry, reach_file, tmp_path, monkeypatch, capsys, opened, signame
):
    # Seen under Xvfb: `kill PID` of the teach recorder with a recording not saved
    # ended the process at once and the recording was gone (nothing in the recovery
    # folder, nothing said); closing the terminal (SIGHUP) did the same.
    from skelarm import StateLog
    from skelarm_gui.recorder import TeachRecorderWindow
    from skelarm_gui.session import recovery_dir
    from skelarm_gui.simulator import SimulatorWindow

    monkeypatch.undo()  # the real dialogs: there must be none
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    app = ensure_application()
    window = opened(registry, reach_file)
    qtbot.addWidget(window)
    window.show()
    signum = getattr(signal, signame)
    unhandled: list[int] = []
    asked: list[str] = []

    def stand_in(number: int, frame: object) -> None:  # what the signal did unhandled
        unhandled.append(number)
        QTimer.singleShot(0, lambda: app.exit(99))

    def no_question() -> None:  # a dialog up: the signal waited for an answer
        box = app.activeModalWidget()
        if box is not None:
            asked.append(box.windowTitle())
            box.close()
            app.exit(98)

    poll = QTimer(app)
    poll.timeout.connect(no_question)
    poll.start(10)
    previous = signal.signal(signum, stand_in)
    try:
        QTimer.singleShot(50, lambda: os.kill(os.getpid(), signum))
        code = run_until_closed(app, "skelarm-gui")
    finally:
        poll.stop()
        signal.signal(signum, previous)
        monkeypatch.setattr(SimulatorWindow, "confirm_close", lambda self: "discard")
        monkeypatch.setattr(TeachRecorderWindow, "confirm_discard", lambda self: True)
    assert unhandled == [] and asked == []
    assert code == 128 + signum and not window.isVisible()
    kept = sorted(recovery_dir().glob("recording-*.sklog.npz"))
    assert len(kept) == 1 and len(StateLog.load(kept[0])) > 10
    assert capsys.readouterr().err == (
        f"skelarm-gui: the unsaved recording is kept in {kept[0]}\n"
        f"skelarm-gui: terminated ({signame})\n"
    )
    assert signal.getsignal(signum) is previous
