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
