"""`ArmView`: the widget that shows a `Scene` and reports left-button mouse drags in
world coordinates (metres, y up).

Zoom and pan (every window): the wheel zooms about the point under the mouse, a drag
with the right or middle button pans, and `fit` (key F in the windows) goes back to
the window's fitted view (`set_view_box`). `set_help` lays a panel of key and mouse
help over the picture (? or F1 in the windows).

Every window shares it: the simulators turn a drag into a tip spring force, the
kinematics inspector into an IK goal, the teach recorder into a recorded path::

    view = ArmView()
    view.set_view_box(ViewBox.fit(skeleton.model, overlay))
    view.set_scene(Scene.from_skeleton(skeleton, overlay=overlay))
    view.pressed.connect(lambda p: ...)    # p: np.ndarray (2,) in metres
    view.dragged.connect(lambda p: ...)
    view.released.connect(lambda p: ...)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PySide6.QtCore import QPointF, QRectF, QSize, Qt, Signal
from PySide6.QtGui import (
    QColor,
    QFont,
    QFontMetricsF,
    QMouseEvent,
    QPainter,
    QPaintEvent,
    QPen,
    QWheelEvent,
)
from PySide6.QtWidgets import QSizePolicy, QWidget

from skelarm_gui.scene import Scene, ViewBox, paint_scene, screen_to_world, world_to_screen

__all__ = ["ArmView"]


class ArmView(QWidget):
    """Draws a `Scene` in a fixed `ViewBox`; emits ``pressed`` / ``dragged`` / ``released``
    with the mouse position in metres (np.ndarray (2,)) for the left button."""

    pressed = Signal(object)
    dragged = Signal(object)
    released = Signal(object)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._scene: Scene | None = None
        self._view = ViewBox(-1.0, 1.0, -1.0, 1.0)
        self._home = self._view
        self._dragging = False
        self._panning: QPointF | None = None
        self._help: list[str] = []
        self.painted_labels: dict[str, QRectF] = {}
        """Where the last paint put its labels (``"force"``: the push's, in pixels)."""
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(320, 260)
        self.setMouseTracking(False)
        self.setCursor(Qt.CursorShape.CrossCursor)

    def sizeHint(self) -> QSize:  # Qt API name
        """A comfortable default size."""
        return QSize(620, 560)

    # -- content -------------------------------------------------------------------
    def set_scene(self, scene: Scene) -> None:
        """Show ``scene`` (repaints)."""
        self._scene = scene
        self.update()

    def scene(self) -> Scene | None:
        """The scene shown (None before the first `set_scene`)."""
        return self._scene

    def set_view_box(self, view: ViewBox) -> None:
        """The world window to show, and to go back to with `fit` (it stays fixed while
        the arm moves, so the picture does not jump)."""
        self._view = view
        self._home = view
        self.update()

    def fit(self) -> None:
        """Back to the view given to `set_view_box` (undo zoom and pan)."""
        self._view = self._home
        self.update()

    def zoom(self, factor: float, at: QPointF | None = None) -> None:
        """Magnify by ``factor`` (> 1 zooms in) keeping the world point under pixel ``at``
        (default the centre) where it is."""
        rect = QRectF(self.rect())
        pixel = rect.center() if at is None else at
        wx, wy = self.world_at(pixel.x(), pixel.y())
        v = self._view
        factor = float(np.clip(factor, 1e-3, 1e3))
        self._view = ViewBox(
            wx - (wx - v.xmin) / factor,
            wx + (v.xmax - wx) / factor,
            wy - (wy - v.ymin) / factor,
            wy + (v.ymax - wy) / factor,
        )
        self.update()

    def pan(self, dx: float, dy: float) -> None:
        """Move the picture by (dx, dy) pixels (the world moves with the mouse)."""
        m = self.metres_per_pixel()
        v = self._view
        self._view = ViewBox(v.xmin - dx * m, v.xmax - dx * m, v.ymin + dy * m, v.ymax + dy * m)
        self.update()

    def set_help(self, lines: list[str]) -> None:
        """Show ``lines`` in a panel over the picture; an empty list hides it."""
        self._help = list(lines)
        self.update()

    @property
    def help_shown(self) -> bool:
        """Whether the help panel is up."""
        return bool(self._help)

    def view_box(self) -> ViewBox:
        """The world window shown."""
        return self._view

    @property
    def dragging(self) -> bool:
        """Whether the left button is held down."""
        return self._dragging

    # -- coordinates ---------------------------------------------------------------
    def world_at(self, x: float, y: float) -> NDArray[np.float64]:
        """The world point (m) under widget pixel (x, y)."""
        return screen_to_world(self._view, QRectF(self.rect()), np.array([x, y], dtype=np.float64))

    def metres_per_pixel(self) -> float:
        """The world length (m) of one pixel at the current zoom."""
        a = self.world_at(0.0, 0.0)
        b = self.world_at(1.0, 0.0)
        return float(abs(b[0] - a[0]))

    def screen_at(self, point: ArrayLike) -> QPointF:
        """The widget pixel of a world point (m)."""
        x, y = world_to_screen(self._view, QRectF(self.rect()), np.asarray(point, dtype=np.float64))
        return QPointF(float(x), float(y))

    # -- events --------------------------------------------------------------------
    def paintEvent(self, event: QPaintEvent) -> None:
        """Draw the scene (or just the background before one is set)."""
        painter = QPainter(self)
        try:
            if self._scene is not None:
                self.painted_labels = paint_scene(
                    painter, QRectF(self.rect()), self._scene, self._view
                )
            if self._help:
                _paint_help(painter, QRectF(self.rect()), self._help)
        finally:
            painter.end()

    def _world(self, event: QMouseEvent) -> NDArray[np.float64]:
        pos = event.position()
        return self.world_at(pos.x(), pos.y())

    def mousePressEvent(self, event: QMouseEvent) -> None:
        """Left button: start a drag (``pressed``); right or middle: start panning."""
        if event.button() == Qt.MouseButton.LeftButton:
            self._dragging = True
            self.pressed.emit(self._world(event))
            event.accept()
        elif event.button() in (Qt.MouseButton.RightButton, Qt.MouseButton.MiddleButton):
            self._panning = event.position()
            self.setCursor(Qt.CursorShape.ClosedHandCursor)
            event.accept()
        else:
            super().mousePressEvent(event)

    def wheelEvent(self, event: QWheelEvent) -> None:
        """Zoom about the point under the mouse (one notch: ×1.2)."""
        notches = event.angleDelta().y() / 120.0
        if notches:
            self.zoom(1.2**notches, event.position())
        event.accept()

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        """While the left button is down: ``dragged``; right/middle: pan."""
        if self._panning is not None:
            pos = event.position()
            self.pan(pos.x() - self._panning.x(), pos.y() - self._panning.y())
            self._panning = pos
            event.accept()
        elif self._dragging:
            self.dragged.emit(self._world(event))
            event.accept()
        else:
            super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        """Left button up: end of the drag (``released``)."""
        if event.button() == Qt.MouseButton.LeftButton and self._dragging:
            self._dragging = False
            self.released.emit(self._world(event))
            event.accept()
        elif self._panning is not None and event.button() in (
            Qt.MouseButton.RightButton,
            Qt.MouseButton.MiddleButton,
        ):
            self._panning = None
            self.setCursor(Qt.CursorShape.CrossCursor)
            event.accept()
        else:
            super().mouseReleaseEvent(event)


def _paint_help(painter: QPainter, rect: QRectF, lines: list[str]) -> None:
    """A centred panel of ``lines`` ("key\tmeaning" pairs, or plain headings)."""
    font = QFont(painter.font())
    font.setPointSizeF(9.0)
    painter.setFont(font)
    metrics = QFontMetricsF(font)
    rows = [line.split("\t", 1) for line in lines]
    key_w = max((metrics.horizontalAdvance(r[0]) for r in rows if len(r) == 2), default=0.0)
    text_w = max(metrics.horizontalAdvance(r[-1]) for r in rows)
    width = min(rect.width() - 20, key_w + text_w + 44)
    height = min(rect.height() - 20, metrics.lineSpacing() * len(rows) + 24)
    box = QRectF(rect.center().x() - width / 2, rect.center().y() - height / 2, width, height)
    painter.setPen(QPen(QColor("#8a94a3"), 1.0))
    painter.setBrush(QColor(255, 255, 255, 238))
    painter.drawRoundedRect(box, 8, 8)
    y = box.top() + 12 + metrics.ascent()
    for row in rows:
        if len(row) == 2:
            painter.setPen(QColor("#1d4a80"))
            painter.drawText(QPointF(box.left() + 16, y), row[0])
            painter.setPen(QColor("#222222"))
            painter.drawText(QPointF(box.left() + 28 + key_w, y), row[1])
        else:
            bold = QFont(font)
            bold.setBold(True)
            painter.setFont(bold)
            painter.setPen(QColor("#222222"))
            painter.drawText(QPointF(box.left() + 16, y), row[0])
            painter.setFont(font)
        y += metrics.lineSpacing()
