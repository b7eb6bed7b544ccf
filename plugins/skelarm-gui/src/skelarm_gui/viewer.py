"""`ViewerWindow`: what every window around an `ArmView` shares, so the viewer's keys
mean the same thing in the simulator, the sandbox, the inspector, the player and the
teach recorder.

Keys: F fits the view to the task (undoes zoom and pan), ? or F1 shows the help
panel (Esc hides it, and hands the keys back from a box being typed in), Ctrl+P
saves a screenshot of the window, Ctrl+W / Ctrl+Q close it. Mouse (in `ArmView`):
the wheel zooms about the mouse, a right or middle drag pans.

A window sets ``self.view`` before calling `install_viewer_keys`, lists its own keys
in `window_help` and shows notices with `notify`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut, QShowEvent
from PySide6.QtWidgets import QMainWindow

from skelarm_gui.arm_view import ArmView

__all__ = ["VIEWER_HELP", "ViewerWindow"]

VIEWER_HELP = (
    "wheel\tzoom about the mouse",
    "right / middle drag\tpan",
    "F\tfit the view to the task again",
    "Ctrl+P\tsave a screenshot of the window (PNG)",
    "? or F1\tthis help (Esc hides it)",
    "Ctrl+W, Ctrl+Q\tclose the window",
)
"""The help rows every viewer window shares (after its own)."""


def _stamp() -> str:
    return datetime.now().strftime("%Y%m%d-%H%M%S")


class ViewerWindow(QMainWindow):
    """A main window with an arm view and the shared viewer keys (module docstring)."""

    view: ArmView
    forced_close = False
    """Set by `abandon_unsaved`: the close in progress goes ahead without asking."""
    asking_to_close = False
    """True while a close waits for the user's answer about an unsaved recording (a
    Ctrl-C in the terminal then quits at once, `skelarm_gui.scene.run_until_closed`)."""

    # -- a close that must not wait for an answer ----------------------------------
    def keep_unsaved(self) -> Path | None:
        """Save a recording the user has not saved yet where it can be recovered;
        returns its path (None: nothing to keep). Windows that record override this."""
        return None

    @contextmanager
    def asking(self) -> Iterator[None]:
        """Mark the window as asking whether it may close (`asking_to_close`); the keys
        come back to it after (`keys_back`)."""
        self.asking_to_close = True
        try:
            yield
        finally:
            self.asking_to_close = False
            self.keys_back()

    def keys_back(self) -> None:
        """After a modal dialog of this window closed: take the keyboard back. Without a
        window manager (Xvfb, xvfb-run, a bare VNC session) nothing gives it back, and
        every key was dropped after an Export… or a question until the window was
        clicked."""
        if self.isVisible():
            self.activateWindow()
            self.view.setFocus()

    def abandon_unsaved(self) -> Path | None:
        """A second Ctrl-C while this window asks about an unsaved recording: keep that
        recording for recovery (`keep_unsaved`) and let the close go ahead without an
        answer; returns where the recording went."""
        self.forced_close = True
        return self.keep_unsaved()

    def install_viewer_keys(self) -> None:
        """Bind F, ?, F1, Esc, Ctrl+P, Ctrl+W and Ctrl+Q for this window."""
        self.key(Qt.Key.Key_F, self.view.fit)
        self.key(Qt.Key.Key_Question, self.toggle_help)
        self.key(Qt.Key.Key_F1, self.toggle_help)
        self.key(Qt.Key.Key_Escape, self._escape)
        self.key("Ctrl+W", self.close)
        self.key("Ctrl+Q", self.close)
        self.key("Ctrl+P", self.save_screenshot)

    def key(self, key: Qt.Key | QKeySequence.StandardKey | str, slot: object) -> QShortcut:
        """A window-wide shortcut: ``key`` (a key, a standard key or "Ctrl+X") runs ``slot``."""
        shortcut = QShortcut(QKeySequence(key), self)
        shortcut.setContext(Qt.ShortcutContext.WindowShortcut)
        shortcut.activated.connect(slot)
        return shortcut

    # -- help ----------------------------------------------------------------------
    def window_help(self) -> list[str]:
        """This window's own "key\tmeaning" rows (subclasses list theirs)."""
        return []

    def help_lines(self) -> list[str]:
        """The help panel: a heading, the window's own keys, then the shared ones."""
        return ["Keys and mouse", *self.window_help(), *VIEWER_HELP]

    def toggle_help(self) -> None:
        """Show or hide the help panel over the view."""
        self.view.set_help([] if self.view.help_shown else self.help_lines())

    def _escape(self) -> None:
        # Esc hides the help and, from a box being typed in, hands the keys back.
        self.view.set_help([])
        self.view.setFocus()

    def showEvent(self, event: QShowEvent) -> None:  # Qt API name
        """Ask for the keyboard when the window appears: without a window manager (an
        Xvfb session, ``xvfb-run``) nothing gives a new window the focus, and every key
        pressed over it was dropped until it was clicked."""
        super().showEvent(event)
        self.activateWindow()

    # -- capture -------------------------------------------------------------------
    def notify(self, text: str) -> None:
        """Show ``text`` in the status bar (windows with their own status line override)."""
        self.statusBar().showMessage(text)

    def save_screenshot(self, path: str | Path | None = None) -> Path:
        """Save the whole window as a PNG (default ``skelarm-<time>.png`` in the current
        directory; atomically); returns the path and says so in the status bar."""
        target = Path(path) if path is not None else Path(f"skelarm-{_stamp()}.png")
        # Atomic: written next to the target, then renamed, so no half-written PNG is
        # ever seen under the final name.
        partial = target.with_name(f".{target.name}.partial")
        if self.grab().save(str(partial), "PNG"):
            os.replace(partial, target)
            self.notify(f"screenshot saved to {target}")
        else:
            partial.unlink(missing_ok=True)
            self.notify(f"screenshot failed: cannot write {target}")
        return target
