"""Rendering an env with skelarm-gui's scene renderer (``pip install skelarm-gym[render]``).

``rgb_array`` draws offscreen (`skelarm_gui.scene.render_scene`: the arm, its COMs,
the task overlay with the episode's target, a moving target's marker, a HUD with the
time and the distance) and returns the pixels; ``human`` shows the same image in a
window, which needs a display (`skelarm_gui.scene.require_display`).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:
    from PySide6.QtWidgets import QApplication

    from skelarm_gui.scene import (
        DisplayUnavailable,
        Scene,
        ViewBox,
        ensure_application,
        render_scene,
        require_display,
    )
    from skelarm_gui.session import task_overlay
    from skelarm_gui.video import image_to_array
except ImportError as exc:  # pragma: no cover - depends on what is installed
    raise ImportError(
        "rendering a skelarm env needs skelarm-gui (Qt): pip install 'skelarm-gym[render]'"
    ) from exc

from skelarm import Overlay, TargetMarker

__all__ = ["Renderer"]


class Renderer:
    """Draws a `SkelarmEnv`'s current state; with ``human``, into a window too."""

    def __init__(self, env: Any, *, human: bool = False) -> None:
        if human:
            require_display()
        elif QApplication.instance() is None and "QT_QPA_PLATFORM" not in os.environ:
            # rgb_array never opens a window: without a usable display (a headless
            # training machine) Qt would abort the whole process creating the application.
            try:
                require_display()
            except DisplayUnavailable:
                os.environ["QT_QPA_PLATFORM"] = "offscreen"
        self.app = ensure_application()
        self.width = env.width
        self.height = env.height
        self.human = human
        self.window: Any = None
        self.label: Any = None
        self._start: Any = None
        self._overlay = Overlay()
        self._view: ViewBox | None = None

    def _frame_setup(self, env: Any) -> tuple[Overlay, ViewBox]:
        start = env._start
        if start is not self._start or self._view is None:
            scenario = env.problem.scenario
            task = env.episode_task() if start is not None else scenario.task
            self._overlay = task_overlay(scenario, task)
            self._view = ViewBox.fit(scenario.skeleton.model, self._overlay)
            self._start = start
        return self._overlay, self._view

    def render(self, env: Any) -> NDArray[np.uint8]:
        """The current frame as an (height, width, 3) uint8 RGB array."""
        overlay, view = self._frame_setup(env)
        if env.problem.moving:
            target = env.target
            overlay = Overlay(
                targets=[
                    *overlay.targets,
                    TargetMarker((float(target[0]), float(target[1])), 0.01, "red", None),
                ],
                paths=overlay.paths,
            )
        skeleton = env.skeleton()
        distance = float(np.hypot(*(env.target - skeleton.tip)))
        scene = Scene.from_skeleton(
            skeleton,
            overlay=overlay,
            show_com=True,
            hud=(f"t = {env.time:.3f} s", f"distance {1000 * distance:.1f} mm"),
        )
        image = render_scene(scene, view, self.width, self.height)
        if self.human:
            self._show(image)
        return image_to_array(image)

    def _show(self, image: Any) -> None:
        from PySide6.QtGui import QPixmap
        from PySide6.QtWidgets import QLabel

        if self.label is None:
            self.label = QLabel()
            self.label.setWindowTitle("skelarm-gym")
            self.label.resize(self.width, self.height)
            self.label.show()
        self.label.setPixmap(QPixmap.fromImage(image))
        self.app.processEvents()

    def close(self) -> None:
        if self.label is not None:
            self.label.close()
            self.label = None
