"""The scenario simulator window, driven like a user: mouse drags, keys, Record/Export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt

from skelarm import (
    StateLog,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    tip_position,
)
from skelarm_gui.session import MAX_RECORDING_TIME
from skelarm_gui.simulator import SimulatorWindow


@pytest.fixture
def open_simulator(qtbot, registry):
    """Open a simulator on a scenario file, shown, with the timer off (tests drive it)."""

    def _open(path: Path, **kwargs) -> SimulatorWindow:
        window = SimulatorWindow(load_scenario(path, registry=registry), autostart=False, **kwargs)
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        with qtbot.waitActive(window):
            window.activateWindow()
        window.set_running(False)
        return window

    return _open


def _pixel(window: SimulatorWindow, point) -> QPoint:
    p = window.view.screen_at(point)
    return QPoint(round(p.x()), round(p.y()))


def test_left_drag_pulls_the_tip_and_is_logged_as_the_f_ext_channel(
    qtbot, open_simulator, reach_file
):
    dragged = open_simulator(reach_file)
    free = open_simulator(reach_file)
    start = dragged.session.skeleton.tip.copy()
    grip = start + np.array([0.25, -0.25])
    qtbot.mousePress(dragged.view, Qt.MouseButton.LeftButton, pos=_pixel(dragged, start))
    assert dragged.session.grip.is_tip(dragged.session.skeleton)
    np.testing.assert_allclose(dragged.session.tip_force, 0.0, atol=1e-9)  # slack at the press
    qtbot.mouseMove(dragged.view, pos=_pixel(dragged, grip))
    anchor = dragged.session.spring.anchor.copy()
    assert np.linalg.norm(anchor - grip) < 0.01  # the anchor follows the mouse
    dragged.advance(150)
    free.advance(150)
    pulled, unpulled = dragged.session.skeleton.tip, free.session.skeleton.tip
    assert np.linalg.norm(pulled - anchor) < np.linalg.norm(unpulled - anchor) - 0.02
    qtbot.mouseRelease(dragged.view, Qt.MouseButton.LeftButton, pos=_pixel(dragged, grip))
    assert dragged.session.spring.anchor is None
    dragged.advance(10)

    log = dragged.session.recorded_log()
    f_ext, tip = log["f_ext"], log["tip"]
    k = dragged.session.spring.stiffness
    # While held: the spring law at the recorded tip; after the release: no force.
    np.testing.assert_allclose(f_ext[:150], k * (anchor - tip[:150]), rtol=1e-12, atol=1e-9)
    assert np.all(f_ext[150:] == 0.0)
    assert log.info("f_ext").unit == "N"
    assert log.extra["run"]["interactive"]["tip_force_applied"] is True


def test_drag_spring_stiffness_comes_from_the_toolbar(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    window.stiffness_box.setValue(50.0)
    tip = window.session.skeleton.tip.copy()
    qtbot.mousePress(window.view, Qt.MouseButton.LeftButton, pos=_pixel(window, tip))
    qtbot.mouseMove(window.view, pos=_pixel(window, tip + np.array([0.1, 0.0])))
    force = window.session.tip_force
    np.testing.assert_allclose(
        force, 50.0 * (window.session.spring.anchor - window.session.skeleton.tip)
    )


def test_space_pauses_and_resumes_right_arrow_steps_once_backspace_resets(
    qtbot, open_simulator, reach_file
):
    window = open_simulator(reach_file)
    dt = window.session.simulation.dt
    q0 = window.session.skeleton.q.copy()
    qtbot.keyClick(window, Qt.Key.Key_Right)  # the first step: in the worker
    window.settle()
    assert window.session.simulation.step_index == 1
    assert window.session.time == pytest.approx(dt)
    qtbot.keyClick(window, Qt.Key.Key_Space)
    assert window.running
    qtbot.keyClick(window, Qt.Key.Key_Right)  # ignored while running
    assert window.session.simulation.step_index == 1
    window.advance(99)
    qtbot.keyClick(window, Qt.Key.Key_Space)
    assert not window.running
    assert not np.array_equal(window.session.skeleton.q, q0)
    qtbot.keyClick(window, Qt.Key.Key_Backspace)
    assert window.session.time == 0.0
    np.testing.assert_array_equal(window.session.skeleton.q, q0)
    assert len(window.session.simulation.log) == 0
    assert not window.running  # a reset keeps the run paused


def test_recording_exports_a_log_that_loads_reruns_identically_and_exports_a_config(
    qtbot, open_simulator, reach_file, registry, tmp_path
):
    window = open_simulator(reach_file)
    assert window.record_box.isChecked()  # Record is on by default
    window.advance(300)
    path = window.export_to(tmp_path / "live.sklog.npz")

    loaded = StateLog.load(path)
    assert len(loaded) == 300
    assert set(loaded.extra) >= {"source_config", "run", "provenance"}
    assert loaded.extra["run"]["duration"] == pytest.approx(299 * 0.002)
    again = rerun_log(loaded, registry=registry)
    assert compare_logs(loaded, again, skip=("f_ext",)) == []

    exported = export_scenario_toml(loaded, tmp_path / "edited.toml")
    scenario = load_scenario(exported, registry=registry)
    assert scenario.controller_type == "gui_spring"
    assert scenario.task.target.tolist() == [0.3, 0.6]


def test_a_dragged_recording_reruns_bit_for_bit_and_says_it_is_reproducible(
    qtbot, open_simulator, reach_file, registry, tmp_path
):
    window = open_simulator(reach_file)
    window.advance(50)
    tip = window.session.skeleton.tip.copy()
    assert window.session.grab(tip, 0.01)
    window.session.drag(tip + np.array([0.1, -0.1]))
    window.advance(100)
    window.session.release()
    window.advance(50)
    loaded = StateLog.load(window.export_to(tmp_path / "dragged.sklog.npz"))
    assert np.any(loaded["f_ext"] != 0.0)  # the drag is in the log
    interactive = loaded.extra["run"]["interactive"]
    assert interactive["tip_force_applied"] is True
    assert interactive["reproducible"] is True
    assert compare_logs(loaded, rerun_log(loaded, registry=registry)) == []


def test_a_recording_stops_at_its_length_limit_with_a_notice_and_stays_exportable(
    qtbot, open_simulator, reach_file, registry, tmp_path
):
    window = open_simulator(reach_file)
    session = window.session
    assert session.max_recording_time == MAX_RECORDING_TIME
    session.max_recording_time = 0.2  # 100 steps of 2 ms: frames t = 0 … 0.2 s
    window.advance(150)
    assert not session.recording
    assert "limit" in window.message and "limit" in window.status_label.text()
    assert "REC" not in window.status_label.text()
    assert window.export_button.isEnabled()
    window.advance(3000)  # the window stays open: the log no longer grows
    assert len(session.simulation.log) <= 1001
    loaded = StateLog.load(window.export_to(tmp_path / "capped.sklog.npz"))
    assert len(loaded) == 101
    assert loaded.time[-1] == pytest.approx(0.2)
    assert compare_logs(loaded, rerun_log(loaded, registry=registry)) == []
    window.reset()  # Record is still on: a new recording starts
    assert session.recording and not session.has_recording
    window.advance(5)
    assert len(session.recorded_log()) == 5


def test_record_off_disables_export_and_drops_the_frames(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    window.advance(10)
    window.record_box.setChecked(False)
    assert not window.export_button.isEnabled()
    with pytest.raises(ValueError, match="nothing recorded"):
        window.session.recorded_log()
    window.record_box.setChecked(True)  # mid-run: only from the next reset
    assert "next reset" in window.message
    qtbot.keyClick(window, Qt.Key.Key_Backspace)
    window.advance(5)
    assert len(window.session.recorded_log()) == 5


def test_number_keys_retarget_an_endpoint_controller_and_the_arm_goes_there(
    qtbot, open_simulator, multi_spring_file
):
    window = open_simulator(multi_spring_file)
    window.advance(100)
    qtbot.keyClick(window, Qt.Key.Key_2)
    session = window.session
    assert session.active_index == 1
    assert [t.active for t in session.overlay.targets] == [False, True, False]
    assert window.target_box.currentIndex() == 1
    np.testing.assert_array_equal(session.simulation.controller.target, [-0.2, 0.6])
    window.advance(2000)
    status = session.status()
    assert status.target_label == "B"
    assert window.status_label.text().count("target") == 1  # named once, not twice
    assert status.reached
    qtbot.keyClick(window, Qt.Key.Key_9)  # there is no ninth target: nothing happens
    assert session.active_index == 1
    retargets = session.recorded_log().extra["run"]["interactive"]["retargets"]
    assert retargets == [{"step": 100, "time": 0.2, "target": 1}]


def test_number_key_rebuilds_a_joint_tracker_from_the_current_pose(
    qtbot, open_simulator, multi_pd_file
):
    window = open_simulator(multi_pd_file)
    window.advance(400)
    before = window.session.skeleton.q.copy()
    qtbot.keyClick(window, Qt.Key.Key_3)
    window.advance(1)
    # The new reference starts where the arm is: no jump in the commanded pose.
    q_ref = window.session.last_frame["q_ref"]
    assert np.max(np.abs(q_ref - before)) < 0.05
    window.advance(1400)  # past the task's 2 s reach
    status = window.session.status()
    assert status.target_label == "3"
    # The rebuilt reference ends on the new target, and the tracker follows it there.
    final_goal = tip_position(window.session.skeleton.model, window.session.last_frame["q_ref"])
    np.testing.assert_allclose(final_goal, [0.3, -0.5], atol=1e-6)
    assert status.error < 0.02


def test_switching_target_before_the_first_step_restarts_a_rerunnable_run(
    qtbot, open_simulator, multi_pd_file, registry, tmp_path
):
    window = open_simulator(multi_pd_file)
    qtbot.keyClick(window, Qt.Key.Key_2)
    window.advance(200)
    loaded = StateLog.load(window.export_to(tmp_path / "second.sklog.npz"))
    assert loaded.extra["source_config"]["task"]["active"] == 1
    assert loaded.extra["run"]["interactive"]["reproducible"] is True
    assert compare_logs(loaded, rerun_log(loaded, registry=registry), skip=("f_ext",)) == []


def test_tip_error_is_its_own_channel_and_the_controllers_error_stays_plottable(
    qtbot, open_simulator, multi_pd_file
):
    window = open_simulator(multi_pd_file)
    window.advance(50)
    channels = window.session.live_channels()
    value, info = channels["tip_error"]
    assert info.unit == "mm"
    assert value[0] == pytest.approx(window.session.status().error * 1000.0)
    # The tracker's own joint error (rad, one column per joint) is not replaced.
    error, error_info = channels["error"]
    assert error_info.unit == "rad"
    np.testing.assert_array_equal(error, window.session.last_frame["error"])
    window.plots.choose(2, "error")
    window.advance(5)
    assert window.plots.plots[2].series()["error"].columns == 2


def test_status_shows_time_target_tip_error_and_reached(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    window.advance(1500)
    text = window.status_label.text()
    status = window.session.status()
    assert f"t = {status.time:.3f} s" in text
    assert "target goal" in text
    assert "error" in text and "mm" in text
    assert status.reached and "✓" in text


def test_live_plots_follow_the_chosen_channels(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    window.advance(20)
    window.advance(20)
    assert window.plots.channels() == ["tau", "tip_error", "tip_speed"]
    tau_series = window.plots.plots[0].series()["tau"]
    assert tau_series.columns == 2
    np.testing.assert_array_equal(tau_series.values[-1], window.session.last_frame["tau"])
    window.plots.choose(0, "f_ext")
    window.advance(5)
    assert "f_ext" in window.plots.plots[0].series()


def test_f5_shows_the_reloaded_files_targets_in_the_target_box(
    qtbot, open_simulator, multi_spring_file
):
    # Seen under Xvfb: after key 2 and F5 the box still said "target 2" while the run,
    # started again from the file, went to target 1 (the HUD said so).
    import tomllib

    import tomli_w

    window = open_simulator(multi_spring_file)
    window.advance(50)
    qtbot.keyClick(window.view, Qt.Key.Key_2)
    assert window.target_box.currentIndex() == 1
    config = tomllib.loads(multi_spring_file.read_text(encoding="utf-8"))
    config["task"]["targets"].append({"pos": [0.1, 0.7], "tolerance": 0.02, "label": "D"})
    multi_spring_file.write_text(tomli_w.dumps(config), encoding="utf-8")  # the user's edit
    qtbot.keyClick(window.view, Qt.Key.Key_F5)
    window.settle()
    assert window.message == "reloaded" and window.session.active_index == 0
    box = window.target_box
    assert [box.itemText(i) for i in range(box.count())] == ["1: A", "2: B", "target 3", "4: D"]
    assert box.currentIndex() == 0
    qtbot.keyClick(window.view, Qt.Key.Key_4)  # the new target is there to choose
    assert window.session.active_index == 3 and box.currentIndex() == 3
