"""Small widgets every window shares, built so the viewer's keys always reach the viewer
and no text can resize a window.

* `ViewerSpinBox` — a number box for toolbars and panels: clicking its arrows or
  turning the wheel changes the value *without* keeping the keyboard focus (so Space
  still pauses and Backspace still resets right after an arrow click); clicking into
  its text takes the focus for typing, and Enter, Escape, Space or a click on the view
  hands it back. Space is never typed into a number: it reaches the window's shortcut.
* `ElidedLabel` — a one-line label for status text: a long text is cut with "…" to
  the space it has (the whole text is its tooltip), and it never asks for more width,
  so a long message (an export to a long path) cannot widen the window. A status line
  of `SEPARATOR`-separated parts loses whole parts from its end, so no number is cut in two;
  a *notice* given with `ElidedLabel.set_status` (what just happened: "saved PATH",
  "stopped: …") keeps its place, the status parts before it giving way first. The
  tooltip is the whole text wrapped to a readable width (`wrap_tooltip`): one part a
  line, no line longer than `TOOLTIP_COLUMNS` characters unless one word (a path) is.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Callable

from PySide6.QtCore import QEvent, QSize, Qt
from PySide6.QtGui import (
    QFontMetrics,
    QKeyEvent,
    QMouseEvent,
    QPainter,
    QPaintEvent,
    QWheelEvent,
)
from PySide6.QtWidgets import QDoubleSpinBox, QLabel, QSizePolicy, QWidget

from skelarm_gui.session import SEPARATOR

__all__ = [
    "SEPARATOR",
    "TOOLTIP_COLUMNS",
    "ElidedLabel",
    "ViewerSpinBox",
    "fit_status",
    "wrap_tooltip",
]

TOOLTIP_COLUMNS = 72
"""The widest line (characters) of a status tooltip: Qt shows a plain-text tooltip on
one line however long, across the whole screen."""


def wrap_tooltip(text: str, columns: int = TOOLTIP_COLUMNS) -> str:
    """``text`` as a tooltip: each "·"-separated part on a line of its own, a part
    wider than ``columns`` characters wrapped between words (a word is never cut, so a
    path stays whole and copyable)."""
    lines: list[str] = []
    for part in re.split(r"\s+·\s+", text):  # not the "·" of a unit such as N·m
        part = " ".join(part.split())
        if part:
            lines.extend(
                textwrap.wrap(part, columns, break_long_words=False, break_on_hyphens=False)
            )
    return "\n".join(lines)


def fit_status(text: str, metrics: QFontMetrics, width: int, notice: str = "") -> str:
    """``text`` (and after it ``notice``) cut to ``width`` pixels.

    Without a notice: the leading `SEPARATOR`-separated parts that fit, then "…"; a single
    part (or a first part too wide alone) is elided in its middle, which keeps both
    ends of a file path. A notice is what the user just did or must know (where a file
    went, why the run stopped): the status parts give way to it first, then it is
    elided in its middle beside the first part (the time), or alone.
    """
    if not notice:
        return _fit_parts(text, metrics, width)
    full = text + SEPARATOR + notice if text else notice
    if metrics.horizontalAdvance(full) <= width:
        return full
    parts = text.split(SEPARATOR) if text else []
    for keep in range(len(parts) - 1, 0, -1):
        shown = SEPARATOR.join(parts[:keep]) + SEPARATOR + "…" + SEPARATOR + notice
        if metrics.horizontalAdvance(shown) <= width:
            return shown
    head = parts[0] + SEPARATOR if parts else ""
    room = width - metrics.horizontalAdvance(head)
    if head and room >= width // 2:
        return head + metrics.elidedText(notice, Qt.TextElideMode.ElideMiddle, room)
    return metrics.elidedText(notice, Qt.TextElideMode.ElideMiddle, width)


def _fit_parts(text: str, metrics: QFontMetrics, width: int) -> str:
    if metrics.horizontalAdvance(text) <= width:
        return text
    parts = text.split(SEPARATOR)
    for keep in range(len(parts) - 1, 0, -1):
        shown = SEPARATOR.join(parts[:keep]) + SEPARATOR + "…"
        if metrics.horizontalAdvance(shown) <= width:
            return shown
    return metrics.elidedText(text, Qt.TextElideMode.ElideMiddle, width)


class ViewerSpinBox(QDoubleSpinBox):
    """A `QDoubleSpinBox` that gives the keyboard back to ``home`` (the arm view) after
    an arrow click, a wheel turn, Enter or Escape, and lets Space through to the window.

    Args:
        home: called to focus the widget that owns the keys (e.g. ``view.setFocus``).
    """

    def __init__(self, home: Callable[[], None], parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._home = home
        self._arrow_press = False
        self.setFocusPolicy(Qt.FocusPolicy.ClickFocus)  # no Tab or wheel focus
        self.setKeyboardTracking(False)
        self.editingFinished.connect(self._give_back)

    def _give_back(self) -> None:
        if self.hasFocus():
            self._home()

    def _on_text(self, event: QMouseEvent) -> bool:
        return self.lineEdit().geometry().contains(event.position().toPoint())

    def mousePressEvent(self, event: QMouseEvent) -> None:  # Qt API name
        """Arrow presses step the value; only a press on the text keeps the focus."""
        self._arrow_press = not self._on_text(event)
        super().mousePressEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:  # Qt API name
        """After an arrow click the keys go straight back to the view."""
        super().mouseReleaseEvent(event)
        if self._arrow_press:
            self._arrow_press = False
            self._home()

    def wheelEvent(self, event: QWheelEvent) -> None:  # Qt API name
        """The wheel steps the value without taking the focus."""
        super().wheelEvent(event)
        self._give_back()

    def keyPressEvent(self, event: QKeyEvent) -> None:  # Qt API name
        """Escape hands the keys back (Enter does so through ``editingFinished``)."""
        if event.key() == Qt.Key.Key_Escape:
            self._home()
            return
        super().keyPressEvent(event)

    def event(self, event: QEvent) -> bool:  # Qt API name
        """Space is not part of a number: let it reach the window's shortcut."""
        if (
            event.type() == QEvent.Type.ShortcutOverride
            and isinstance(event, QKeyEvent)
            and event.key() == Qt.Key.Key_Space
        ):
            event.ignore()
            self.interpretText()
            self._home()
            return True
        return super().event(event)


class ElidedLabel(QLabel):
    """One line of text, elided to the width it is given; the full text is the tooltip."""

    def __init__(self, text: str = "", parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._status = ""
        self._notice = ""
        self._full = ""
        self.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
        self.setText(text)

    def setText(self, text: str) -> None:  # Qt API name
        """Show ``text`` (elided when it does not fit), with no notice."""
        self.set_status(text)

    def set_status(self, status: str, notice: str = "") -> None:
        """Show ``status`` then ``notice`` (`SEPARATOR` between): when they do not fit, the
        notice keeps its place and the status gives way (`fit_status`)."""
        full = status + SEPARATOR + notice if status and notice else status or notice
        if (status, notice) == (self._status, self._notice) and full == self._full:
            return
        self._status, self._notice, self._full = status, notice, full
        self.setToolTip(wrap_tooltip(full))
        super().setText(full)

    def text(self) -> str:  # Qt API name
        """The whole text (not the elided one shown)."""
        return self._full

    @property
    def status(self) -> str:
        """The status part of the text (without the notice)."""
        return self._status

    def shown(self) -> str:
        """The text as drawn now: elided to the label's width."""
        return fit_status(
            self._status, self.fontMetrics(), self.contentsRect().width(), self._notice
        )

    def minimumSizeHint(self) -> QSize:  # Qt API name
        """Any width will do: the text is elided."""
        hint = super().minimumSizeHint()
        return QSize(20, hint.height())

    def sizeHint(self) -> QSize:  # Qt API name
        """A modest width: the status bar gives the label whatever is left."""
        hint = super().sizeHint()
        return QSize(min(hint.width(), 200), hint.height())

    def paintEvent(self, event: QPaintEvent) -> None:  # Qt API name
        """Draw the text elided to the label's width."""
        painter = QPainter(self)
        try:
            metrics = painter.fontMetrics()
            rect = self.contentsRect()
            shown = fit_status(self._status, metrics, rect.width(), self._notice)
            painter.drawText(
                rect, int(Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignVCenter), shown
            )
        finally:
            painter.end()
