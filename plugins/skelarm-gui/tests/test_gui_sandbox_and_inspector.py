"""The dynamics sandbox (zero torque) and the kinematics inspector (sliders, IK)."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w
from PySide6.QtCore import QPoint, Qt

from skelarm import forward_kinematics, load_scenario
from skelarm_gui.inspector import KinematicsInspector
from skelarm_gui.sandbox import DynamicsSandbox


@pytest.fixture
def sandbox(qtbot, robot_file):
    window = DynamicsSandbox(load_scenario(robot_file), autostart=False)
    qtbot.addWidget(window)
    window.show()
    window.set_running(False)
    return window


def test_sandbox_arm_falls_under_gravity_with_zero_torque(sandbox):
    q0 = sandbox.session.skeleton.q.copy()
    sandbox.advance(200)
    assert np.all(sandbox.session.last_frame["tau"] == 0.0)
    assert not np.allclose(sandbox.session.skeleton.q, q0)
    ke, _ = sandbox.session.energies()
    assert ke > 0.0


def test_sandbox_friction_from_the_robot_file_and_changeable_live(sandbox):
    assert sandbox.friction_box.value() == pytest.approx(0.05)
    sandbox.advance(300)
    lightly_damped = sandbox.session.energies()[0]
    sandbox.reset()
    sandbox.friction_box.setValue(5.0)
    np.testing.assert_array_equal(sandbox.session.friction, [5.0, 5.0])
    sandbox.advance(300)
    assert sandbox.session.energies()[0] < lightly_damped


def test_sandbox_without_friction_keeps_the_total_energy_nearly_constant(sandbox):
    sandbox.friction_box.setValue(0.0)
    e0 = sum(sandbox.session.energies())
    sandbox.advance(150)  # 0.3 s: a free swing, before any joint reaches a hard stop
    assert sandbox.session.energies()[0] > 0.5
    assert sum(sandbox.session.energies()) == pytest.approx(e0, rel=0.02)
    assert "J" in sandbox.total_label.text()


def test_sandbox_step_and_reset(qtbot, sandbox):
    sandbox.step_once()  # the first step: in the worker (it may compile)
    sandbox.settle()
    assert sandbox.session.simulation.step_index == 1
    sandbox.reset()
    assert sandbox.session.time == 0.0


@pytest.fixture
def inspector(qtbot, robot_file):
    window = KinematicsInspector(load_scenario(robot_file))
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    return window


def test_inspector_sliders_pose_the_arm(inspector):
    inspector.sliders[0].setValue(450)  # tenths of a degree
    inspector.sliders[1].setValue(-300)
    np.testing.assert_allclose(inspector.skeleton.q, np.deg2rad([45.0, -30.0]))
    expected = forward_kinematics(inspector.skeleton.model, np.deg2rad([45.0, -30.0])).tip
    assert f"{expected[0]:.4f}" in inspector.tip_label.text()


@pytest.mark.parametrize("method", ["lm_sugihara", "sr_inverse", "nr"])
def test_inspector_ik_moves_the_tip_to_the_point_and_updates_the_sliders(inspector, method):
    inspector.method_box.setCurrentText(method)
    result = inspector.solve_ik([0.2, 0.55])
    assert result.success
    np.testing.assert_allclose(inspector.skeleton.tip, [0.2, 0.55], atol=1e-5)
    sliders = np.array([s.value() for s in inspector.sliders]) / 10.0
    np.testing.assert_allclose(sliders, np.rad2deg(inspector.skeleton.q), atol=0.051)
    assert method in inspector.ik_label.text()


def test_inspector_click_in_the_view_solves_ik_to_the_clicked_point(qtbot, inspector):
    goal = np.array([0.45, 0.3])
    p = inspector.view.screen_at(goal)
    qtbot.mouseClick(
        inspector.view, Qt.MouseButton.LeftButton, pos=QPoint(round(p.x()), round(p.y()))
    )
    clicked = inspector.goal
    assert np.linalg.norm(clicked - goal) < 0.01  # within a pixel or so
    np.testing.assert_allclose(inspector.skeleton.tip, clicked, atol=1e-5)


@pytest.fixture
def three_joint_inspector(qtbot, tmp_path):
    path = tmp_path / "three.toml"
    link = {"length": 0.3, "mass": 0.5, "inertia": 0.01, "com": [0.15, 0.0]}
    path.write_text(
        tomli_w.dumps({"skeleton": {"link": [link, link, link]}, "initial": {"q": [20, 30, 40]}}),
        encoding="utf-8",
    )
    window = KinematicsInspector(load_scenario(path))
    qtbot.addWidget(window)
    window.show()
    return window


def test_inspector_offers_nr_only_for_two_joint_arms(inspector, three_joint_inspector):
    def offered(window: KinematicsInspector) -> list[str]:
        return [window.method_box.itemText(i) for i in range(window.method_box.count())]

    assert "nr" in offered(inspector)
    assert "nr" not in offered(three_joint_inspector)
    assert "lm_sugihara" in offered(three_joint_inspector)


def test_inspector_shows_a_method_that_rejects_the_arm_in_the_last_solve_label(
    three_joint_inspector,
):
    window = three_joint_inspector
    window.method_box.addItem("nr")  # as if offered anyway: the error must not escape
    window.method_box.setCurrentText("nr")
    q_before = window.skeleton.q.copy()
    assert window.solve_ik([0.3, 0.4]) is None
    assert window.ik_label.text().startswith("nr: ")
    assert len(window.ik_label.text()) > len("nr: ")
    np.testing.assert_array_equal(window.skeleton.q, q_before)


def test_enter_in_the_friction_box_hands_the_keys_back_to_the_shortcuts(qtbot, robot_file):
    window = DynamicsSandbox(load_scenario(robot_file), autostart=False)
    qtbot.addWidget(window)
    with qtbot.waitActive(window):
        window.show()
        window.activateWindow()
    window.friction_box.setFocus()
    qtbot.waitUntil(window.friction_box.hasFocus)
    window.friction_box.selectAll()
    qtbot.keyClicks(window.friction_box, "0.2")
    qtbot.keyClick(window.friction_box, Qt.Key.Key_Return)
    assert window.friction_box.value() == pytest.approx(0.2)
    assert window.view.hasFocus()
    assert window.running
    qtbot.keyClick(window.view, Qt.Key.Key_Space)  # reaches the pause shortcut
    assert not window.running


def test_a_divergence_pauses_with_step_enabled_and_reset_clears_the_message(sandbox):
    sandbox.set_running(True)
    sandbox.session.set_friction(float("nan"))  # the next step goes non-finite
    sandbox.advance(3)
    assert not sandbox.running
    assert sandbox.message.startswith("stopped:")
    assert sandbox.step_button.isEnabled()
    assert sandbox.pause_button.text() == "Resume"
    assert "stopped:" in sandbox.status_label.text()
    sandbox.friction_box.setValue(0.1)
    sandbox.reset()
    assert sandbox.message == ""
    assert "stopped:" not in sandbox.status_label.text()


def test_zero_gravity_energies_never_read_minus_zero(qtbot, tmp_path):
    robot = tmp_path / "flat.toml"
    robot.write_text(
        tomli_w.dumps(
            {
                "skeleton": {"link": [{"length": 0.5, "mass": 1.0, "inertia": 0.02}] * 2},
                "simulator": {"gravity": [0.0, 0.0]},
            }
        ),
        encoding="utf-8",
    )
    window = DynamicsSandbox(load_scenario(robot), autostart=False)
    qtbot.addWidget(window)
    window.refresh()
    texts = [window.kinetic_label.text(), window.potential_label.text(), window.total_label.text()]
    assert texts == ["0.0000 J"] * 3
    assert not any("-0.0000" in line for line in window.view.scene().hud)


def test_inspector_at_640x420_still_labels_every_slider(qtbot, robot_file):
    from PySide6.QtWidgets import QLabel

    window = KinematicsInspector(load_scenario(robot_file))
    qtbot.addWidget(window)
    window.resize(640, 420)
    with qtbot.waitExposed(window):
        window.show()
    # It fits: its layout asks for no more than 640 px (a window manager honours that,
    # and without one the labels were squeezed out under X).
    assert window.minimumSizeHint().width() <= 640 and window.width() == 640
    for name in ("q1", "q2"):
        (label,) = [w for w in window.findChildren(QLabel) if w.text() == name]
        assert label.isVisible() and label.width() >= label.sizeHint().width()


def test_the_inspector_view_keeps_its_size_while_the_tip_moves(qtbot, robot_file):
    # Seen under Xvfb: dragging the tip to x < 0 widened the tip readout ("x = -0.2230"),
    # the panel with it, and the view shrank (724 → 718 → 712 px) under the mouse.
    from PySide6.QtWidgets import QApplication

    window = KinematicsInspector(load_scenario(robot_file))
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    QApplication.processEvents()
    width = window.view.width()
    texts = []
    for point in [(-0.223, 0.529), (-0.8, -0.6), (0.1, -0.9), (0.9, 0.2)]:
        window.solve_ik(np.array(point))
        QApplication.processEvents()  # the layout takes the label's new size
        texts.append(window.tip_label.text())
        assert window.view.width() == width, texts
    assert any("x = -" in text for text in texts) and any("y = -" in text for text in texts)
