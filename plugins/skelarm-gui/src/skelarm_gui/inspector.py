"""`KinematicsInspector`: pose the arm with joint sliders, or click/drag the tip and
let inverse kinematics follow the mouse (method of your choice, warm-started from the
current pose). The readout shows the tip, the joint angles and the last IK result
(status, residual, iterations, joint limits hit). The viewer keys of every window
work here (`skelarm_gui.viewer`): F fit, wheel zoom, right/middle-drag pan, ? or F1
help, Ctrl+P screenshot, Ctrl+W/Ctrl+Q close.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QSlider,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from skelarm import IKResult, Scenario, Skeleton, inverse_kinematics
from skelarm_gui.arm_view import ArmView
from skelarm_gui.scene import Scene, ViewBox, wrapped_degrees
from skelarm_gui.viewer import ViewerWindow

__all__ = ["IK_METHODS", "KinematicsInspector", "methods_for"]

IK_METHODS = ("lm_sugihara", "lm", "sr_inverse", "pseudoinverse", "nr")
"""The numerical IK methods of `skelarm.inverse_kinematics` offered in the chooser."""

SLIDER_STEPS_PER_DEGREE = 10


def methods_for(num_joints: int) -> tuple[str, ...]:
    """The IK methods that can solve an arm of ``num_joints`` joints: all of `IK_METHODS`,
    except ``nr`` (Newton–Raphson needs a square Jacobian) unless there are exactly 2."""
    return tuple(m for m in IK_METHODS if m != "nr" or num_joints == 2)


class KinematicsInspector(ViewerWindow):
    """Joint sliders, click/drag-the-tip IK, IK method choice and a tip readout.

    Args:
        scenario: a robot file loaded as a scenario (only the arm is used).
        show_com: draw the link centres of mass.
    """

    def __init__(self, scenario: Scenario, *, show_com: bool = False) -> None:
        super().__init__()
        self.skeleton: Skeleton = scenario.skeleton.clone()
        self.last_result: IKResult | None = None
        self.goal: NDArray[np.float64] | None = None
        name = Path(scenario.source).name if scenario.source else "robot"
        self.setWindowTitle(f"skelarm kinematics inspector — {name}")

        self.view = ArmView()
        self.view.set_view_box(ViewBox.fit(self.skeleton.model))
        self.view.pressed.connect(self.solve_ik)
        self.view.dragged.connect(self.solve_ik)

        panel = QWidget()
        layout = QVBoxLayout(panel)
        joints = QGroupBox("joint angles")
        form = QFormLayout(joints)
        self.sliders: list[QSlider] = []
        self.angle_labels: list[QLabel] = []
        limits = np.rad2deg(self.skeleton.model.limits)
        for i in range(self.skeleton.num_joints):
            slider = QSlider(Qt.Orientation.Horizontal)
            slider.setRange(
                round(limits[i, 0] * SLIDER_STEPS_PER_DEGREE),
                round(limits[i, 1] * SLIDER_STEPS_PER_DEGREE),
            )
            slider.setMinimumWidth(100)  # at 640 px wide the q1, q2 labels still fit
            slider.valueChanged.connect(self._slider_moved)
            label = QLabel()
            label.setMinimumWidth(70)
            row = QWidget()
            row_layout = QHBoxLayout(row)
            row_layout.setContentsMargins(0, 0, 0, 0)
            row_layout.addWidget(slider, 1)
            row_layout.addWidget(label)
            form.addRow(f"q{i + 1}", row)
            self.sliders.append(slider)
            self.angle_labels.append(label)
        layout.addWidget(joints)
        ik = QGroupBox("IK: click or drag in the view")
        ik_form = QFormLayout(ik)
        self.method_box = QComboBox()
        self.method_box.addItems(methods_for(self.skeleton.num_joints))
        self.method_box.setToolTip(
            "nr (offered for 2-joint arms only) needs as many joints as task coordinates"
        )
        ik_form.addRow("method", self.method_box)
        self.ik_label = QLabel("–")
        self.ik_label.setWordWrap(True)
        # A full-width row of its own: beside a form label the long text was clipped.
        ik_form.addRow(QLabel("last solve"))
        ik_form.addRow(self.ik_label)
        layout.addWidget(ik)
        self.tip_label = QLabel()
        font = self.tip_label.font()
        font.setPointSizeF(font.pointSizeF() * 1.15)
        font.setBold(True)
        self.tip_label.setFont(font)
        # As wide as its widest text from the start: a minus sign or a digit more (the
        # tip dragged to x < 0) widened the panel, and the view shrank under the mouse.
        digits = len(str(int(float(np.sum(self.skeleton.model.lengths)))))
        widest = _tip_text(-float("8" * digits + ".8888"), -float("8" * digits + ".8888"))
        self.tip_label.setMinimumWidth(self.tip_label.fontMetrics().horizontalAdvance(widest) + 4)
        layout.addWidget(self.tip_label)
        self.com_box = QCheckBox("show centres of mass")
        self.com_box.setChecked(show_com)
        self.com_box.toggled.connect(lambda _on: self.refresh())
        layout.addWidget(self.com_box)
        layout.addStretch(1)

        splitter = QSplitter(Qt.Orientation.Horizontal)
        splitter.addWidget(self.view)
        splitter.addWidget(panel)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 1)
        self.setCentralWidget(splitter)
        self.install_viewer_keys()
        self.resize(1000, 600)
        self._sync_sliders()
        self.refresh()

    def window_help(self) -> list[str]:
        """The inspector's mouse action and controls."""
        return [
            "left click / drag\tmove the tip there by inverse kinematics",
            "sliders\tset the joint angles",
        ]

    # -- posing --------------------------------------------------------------------
    def set_joint_angles(self, q: ArrayLike) -> None:
        """Pose the arm at ``q`` (rad; clamped into the limits) and update the sliders."""
        q = self.skeleton.model.clip(np.asarray(q, dtype=np.float64))
        self.skeleton.set_state(q, np.zeros_like(q))
        self._sync_sliders()
        self.refresh()

    def solve_ik(self, point: ArrayLike) -> IKResult | None:
        """Move the tip to ``point`` (m) by IK with the chosen method, from the current pose.

        Returns the result, or None when the method rejects the arm (the reason is shown
        in the "last solve" label)."""
        self.goal = np.asarray(point, dtype=np.float64).reshape(2)
        method = self.method_box.currentText()
        try:
            result = inverse_kinematics(self.skeleton, self.goal, method=method, q0=self.skeleton.q)
        except ValueError as exc:  # a method that cannot solve this arm: say so, keep the pose
            self.last_result = None
            self.ik_label.setText(f"{method}: {exc}")
            self.refresh()
            return None
        self.last_result = result
        self.skeleton.set_state(
            np.asarray(result.q, dtype=np.float64), np.zeros(self.skeleton.num_joints)
        )
        hit_joints = ", ".join(f"q{i + 1}" for i in result.joint_limits_hit)
        hit = f", on the limit: {hit_joints}" if hit_joints else ""
        self.ik_label.setText(
            f"{method}: {result.status} after {result.iterations} iterations, "
            f"residual {result.residual_norm * 1000:.3f} mm{hit}"
        )
        self._sync_sliders()
        self.refresh()
        return result

    def _slider_moved(self, _value: int) -> None:
        q = np.deg2rad([s.value() / SLIDER_STEPS_PER_DEGREE for s in self.sliders])
        self.skeleton.set_state(q, np.zeros_like(q))
        self.goal = None
        self.refresh()

    def _sync_sliders(self) -> None:
        for slider, value in zip(self.sliders, np.rad2deg(self.skeleton.q), strict=True):
            slider.blockSignals(True)
            slider.setValue(round(value * SLIDER_STEPS_PER_DEGREE))
            slider.blockSignals(False)

    # -- drawing -------------------------------------------------------------------
    def refresh(self) -> None:
        """Redraw the arm and the readouts."""
        sk = self.skeleton
        for label, value in zip(self.angle_labels, np.rad2deg(sk.q), strict=True):
            label.setText(f"{value:8.2f}°")
        self.tip_label.setText(_tip_text(sk.tip[0], sk.tip[1]))
        hud = [f"tip ({sk.tip[0]:.3f}, {sk.tip[1]:.3f}) m"]
        hud.append("q = (" + ", ".join(f"{v:.1f}" for v in wrapped_degrees(sk.q)) + ") deg")
        self.view.set_scene(
            Scene.from_skeleton(sk, show_com=self.com_box.isChecked(), highlight=self.goal, hud=hud)
        )


def _tip_text(x: float, y: float) -> str:
    """The tip readout: ``tip  x = 0.8014 m   y = 1.3646 m``."""
    return f"tip  x = {x:.4f} m   y = {y:.4f} m"
