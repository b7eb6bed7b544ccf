"""`ArmView`: the widget that shows a `Scene` and reports left-button mouse drags in
world coordinates (metres, y up).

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
from PySide6.QtGui import QMouseEvent, QPainter, QPaintEvent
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
        self._dragging = False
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
        """The world window to show (kept fixed so the picture does not jump while the arm moves)."""
        self._view = view
        self.update()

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
                paint_scene(painter, QRectF(self.rect()), self._scene, self._view)
        finally:
            painter.end()

    def _world(self, event: QMouseEvent) -> NDArray[np.float64]:
        pos = event.position()
        return self.world_at(pos.x(), pos.y())

    def mousePressEvent(self, event: QMouseEvent) -> None:
        """Left button: start a drag (``pressed``)."""
        if event.button() == Qt.MouseButton.LeftButton:
            self._dragging = True
            self.pressed.emit(self._world(event))
            event.accept()
        else:
            super().mousePressEvent(event)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        """While the left button is down: ``dragged``."""
        if self._dragging:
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
        else:
            super().mouseReleaseEvent(event)
