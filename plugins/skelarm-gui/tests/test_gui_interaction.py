"""Issue 15, driven through real widgets: picking only on the arm (any link, the force
where it was grabbed), a slow controller that cannot freeze the window, retargets that
continue the motion and re-run bit for bit, a raising controller and an absurd state
that pause with a message."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt

from skelarm import (
    Controller,
    ControllerSpec,
    Registry,
    Skeleton,
    StateLog,
    compare_logs,
    load_scenario,
    rerun_log,
    run_scenario,
    scenario_from_config,
)
from skelarm.task import with_active_target
from skelarm_gui.live import STEP_BUDGET
from skelarm_gui.simulator import SimulatorWindow


@pytest.fixture
def open_simulator(qtbot, registry):
    def _open(path: Path, reg: Registry | None = None, **kwargs: Any) -> SimulatorWindow:
        scenario = load_scenario(path, registry=reg or registry)
        window = SimulatorWindow(scenario, autostart=False, **kwargs)
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        window.set_running(False)
        return window

    return _open


def _pixel(window: SimulatorWindow, point: Any) -> QPoint:
    p = window.view.screen_at(point)
    return QPoint(round(p.x()), round(p.y()))


def test_a_press_away_from_the_arm_grabs_nothing_and_pushes_nothing(
    qtbot, open_simulator, reach_file
):
    window = open_simulator(reach_file)
    far = np.array([-0.3, 0.45])  # 0.5 m from the base, 0.5 m from link 1: clear of the arm
    qtbot.mousePress(window.view, Qt.MouseButton.LeftButton, pos=_pixel(window, far))
    assert window.session.grip is None and window.session.tip_force is None
    qtbot.mouseMove(window.view, pos=_pixel(window, far + np.array([0.3, 0.0])))
    window.advance(75)  # a 0.15 s "press" 0.45 m away
    qtbot.mouseRelease(window.view, Qt.MouseButton.LeftButton, pos=_pixel(window, far))
    log = window.session.recorded_log()
    assert np.all(log["f_ext"] == 0.0) and np.all(log["tau_ext"] == 0.0)
    assert window.view.hasFocus()  # the click still gave the keys to the view


@pytest.mark.parametrize("edge", ["top", "left", "right", "bottom", "corner"])
def test_a_pull_to_the_edge_of_the_view_keeps_the_force_label_inside_it(
    qtbot, open_simulator, reach_file, edge
):
    # Seen under Xvfb in the sandbox: a link pulled up to the top of the view printed
    # "157.5 N" half under the toolbar (beyond the arrow head, off the view); and on the
    # ellipse, a pull off the bottom-right corner printed "385.3 N" over the grid's
    # tick labels "2.5" and "m".
    from PySide6.QtCore import QRectF
    from PySide6.QtGui import QFont, QFontMetricsF

    from skelarm_gui.scene import tick_labels

    window = open_simulator(reach_file)
    view = window.view
    tip = _pixel(window, window.session.skeleton.tip)
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=tip)
    assert window.session.grip is not None
    w, h = view.width(), view.height()
    to = {
        "top": QPoint(tip.x(), 2),
        "left": QPoint(2, tip.y()),
        "right": QPoint(w - 3, tip.y()),
        "bottom": QPoint(tip.x(), h - 3),
        "corner": QPoint(w - 3, h - 3),
    }[edge]
    qtbot.mouseMove(view, pos=to)
    view.repaint()
    box = view.painted_labels["force"]
    rect = QRectF(view.rect())
    assert rect.contains(box), (box, view.rect())
    font = QFont()
    font.setPointSizeF(7.5)
    metrics = QFontMetricsF(font)
    for at, text in tick_labels(rect, view.view_box(), metrics):
        drawn = QRectF(
            at.x(), at.y() - metrics.ascent(), metrics.horizontalAdvance(text), metrics.height()
        )
        assert not box.intersects(drawn), (text, drawn, box)
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=to)


def test_grabbing_the_first_link_pushes_there_and_the_recording_reruns_bit_for_bit(
    qtbot, open_simulator, reach_file, registry, tmp_path
):
    window = open_simulator(reach_file)
    session = window.session
    sk = session.skeleton
    middle = 0.5 * (sk.joint_positions[0] + sk.joint_positions[1])  # mid link 1
    qtbot.mousePress(window.view, Qt.MouseButton.LeftButton, pos=_pixel(window, middle))
    assert session.grip is not None and session.grip.link == 0
    assert session.grip.distance == pytest.approx(0.25, abs=0.01)
    qtbot.mouseMove(window.view, pos=_pixel(window, middle + np.array([0.15, -0.15])))
    window.advance(100)
    qtbot.mouseRelease(window.view, Qt.MouseButton.LeftButton)
    window.advance(50)
    log = StateLog.load(window.export_to(tmp_path / "link.sklog.npz"))
    tau_ext = log["tau_ext"]
    # A push on link 1 turns joint 1 only, and only the tip force channel stays zero.
    assert np.all(tau_ext[:100, 0] != 0.0) and np.all(tau_ext[:, 1] == 0.0)
    assert np.all(log["f_ext"] == 0.0) and np.all(tau_ext[100:] == 0.0)
    assert log.extra["run"]["interactive"]["reproducible"] is True
    assert compare_logs(log, rerun_log(log, registry=registry)) == []


def test_the_force_arrow_starts_at_the_grabbed_point(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    sk = window.session.skeleton
    middle = 0.5 * (sk.joint_positions[1] + sk.tip)
    qtbot.mousePress(window.view, Qt.MouseButton.LeftButton, pos=_pixel(window, middle))
    qtbot.mouseMove(window.view, pos=_pixel(window, middle + np.array([0.2, 0.0])))
    scene = window.view.scene()
    np.testing.assert_allclose(scene.force_point, window.session.grip_point)
    assert np.hypot(*scene.tip_force) > 1.0


class _SlowLaw(Controller):
    """A controller whose every call costs 10 ms of (fake) wall time."""

    def __init__(self, clock: list[float]) -> None:
        self.clock = clock

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        self.clock[0] += 0.010
        return -5.0 * skeleton.dq


class _Raising(Controller):
    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        if t > 0.05:
            raise ZeroDivisionError("gain schedule hit zero")
        return np.zeros(skeleton.num_joints)


class _Exploding(Controller):
    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        return 1e4 * skeleton.dq + np.array([1e3, 0.0])


_CLOCK = [0.0]
_SPECS = (
    ControllerSpec("slow", lambda p, s, t: _SlowLaw(_CLOCK)),
    ControllerSpec("raising", lambda p, s, t: _Raising()),
    ControllerSpec("exploding", lambda p, s, t: _Exploding()),
)


@pytest.fixture
def slow_registry(registry_with) -> Registry:
    return registry_with(*_SPECS)


def _reach(scenario_file: Any, controller: str) -> Path:
    task = {"type": "gui_reach", "target": [0.3, 0.6]}
    return scenario_file(f"{controller}.toml", task, {"type": controller})


def test_a_slow_controller_gets_a_bounded_step_budget_per_tick_and_the_rtf_drops(
    qtbot, open_simulator, slow_registry, scenario_file
):
    clock = _CLOCK
    window = open_simulator(_reach(scenario_file, "slow"), slow_registry, clock=lambda: clock[0])
    window.set_running(True)
    window.start_first_step()  # the first step runs in the worker (it may compile)
    window.settle()
    per_tick = []
    for _ in range(30):
        before = window.session.simulation.step_index
        clock[0] += 0.016  # the timer's 16 ms between ticks
        window._tick()
        per_tick.append(window.session.simulation.step_index - before)
    # 8 steps were owed per tick; only those fitting the budget ran (10 ms each).
    assert max(per_tick) <= int(STEP_BUDGET / 0.010) + 1
    assert min(per_tick[1:]) >= 1  # (the first tick has no elapsed time yet)
    rtf = window.pacer.rtf
    assert rtf is not None and rtf < 0.2
    assert f"RTF {rtf:.2f}×" in window.rtf_label.text()


def test_a_raising_controller_pauses_once_with_a_message_naming_it(
    qtbot, open_simulator, slow_registry, scenario_file, capsys
):
    window = open_simulator(_reach(scenario_file, "raising"), slow_registry)
    window.set_running(True)
    window.advance(100)
    assert not window.running
    text = window.status_label.text()  # the whole text (the tooltip is it, wrapped)
    assert "'raising'" in text and "ZeroDivisionError" in text and "gain schedule" in text
    steps = window.session.simulation.step_index
    window._tick()  # paused: no further calls, no traceback every tick
    assert window.session.simulation.step_index == steps
    assert window.session.has_recording  # the frames so far are kept for Export…
    window.reset()
    assert "stopped" not in window.message


def test_an_absurd_state_pauses_with_a_message(qtbot, open_simulator, slow_registry, scenario_file):
    path = _reach(scenario_file, "exploding")
    text = path.read_text(encoding="utf-8").replace(
        "dt = 0.002", "dt = 0.002\nenforce_limits = false"
    )
    path.write_text(text, encoding="utf-8")  # no hard stops: nothing caps the speed
    window = open_simulator(path, slow_registry)
    window.set_running(True)
    window.advance(500)
    assert not window.running
    assert "beyond any physical range" in window.message
    assert np.max(np.abs(window.session.skeleton.dq)) > 500.0


def test_retargeting_a_joint_tracker_keeps_the_tip_moving_and_reruns_bit_for_bit(
    qtbot, open_simulator, tmp_path
):
    path = Path(__file__).resolve().parents[3] / "examples" / "multi_target.toml"
    installed = Registry.from_entry_points()
    window = open_simulator(path, installed)
    window.advance(500)  # mid-reach (1 s of 2): the tip is moving fast
    sk = window.session.skeleton
    before = np.hypot(*sk.tip_velocity)
    assert before > 0.25
    qtbot.keyClick(window, Qt.Key.Key_2)
    window.advance(20)  # 40 ms later
    after = np.hypot(*window.session.skeleton.tip_velocity)
    assert after > 0.8 * before  # no slam to a stop
    window.advance(1200)
    log = StateLog.load(window.export_to(tmp_path / "retarget.sklog.npz"))
    tau = np.abs(log["tau"])
    assert np.abs(log["tau"][500] - log["tau"][499]).max() < 0.01  # no torque step at the switch
    # No spike: the redirected reach needs no more torque than reaching target 2 from rest.
    scenario = load_scenario(path, registry=installed)
    config = with_active_target(scenario.config, 1)
    direct = run_scenario(scenario_from_config(config, registry=installed))
    assert tau[500:].max() < 1.2 * np.abs(direct["tau"]).max()
    assert log.extra["run"]["interactive"]["retargets"][0]["step"] == 500
    assert compare_logs(log, rerun_log(log, registry=installed)) == []
