"""The teach recorder: drags fed programmatically (IK and dynamics modes), the saved log
as a tracking reference, the window driven by mouse events, the command line."""

from __future__ import annotations

import numpy as np
import pytest
import tomli_w
from PySide6.QtCore import QEvent, QPointF, QRectF, Qt
from PySide6.QtGui import QImage, QMouseEvent
from PySide6.QtWidgets import QApplication

from skelarm import Registry, Skeleton, StateLog, load_scenario, tip_position
from skelarm.config import load_toml
from skelarm_gui import recorder as recorder_cli
from skelarm_gui.recorder import TeachRecorderWindow
from skelarm_gui.recorder_session import DEFAULT_FRICTION, TeachRecorder, load_robot
from skelarm_gui.widgets import SEPARATOR


@pytest.fixture
def arm(robot_file) -> Skeleton:
    """The test arm at its [initial] pose (q = 30°, 60°)."""
    return Skeleton.from_toml(robot_file)


def drag(recorder: TeachRecorder, path: np.ndarray, tick: float = 1 / 60) -> None:
    """Grab at path[0], move through the points one window tick apart, release."""
    recorder.grab(path[0])
    for point in path[1:]:
        recorder.drag(point)
        recorder.advance(tick)
    recorder.release()


def test_ik_recording_follows_the_dragged_tip_at_uniform_sample_times(arm):
    rec = TeachRecorder(arm, mode="ik", sample_rate=50.0)
    rec.record()
    assert rec.state == "armed"
    rec.advance(0.3)  # no samples before the grab: no idle lead-in
    assert rec.samples == 0
    start = arm.tip.copy()
    path = start + np.linspace([0.0, 0.0], [-0.25, -0.15], 31)
    drag(rec, path)  # 30 ticks of 1/60 s = 0.5 s
    rec.stop()
    log = rec.recorded_log()
    assert set(log.channels) == {"time", "q", "dq", "tau", "tip"}
    assert len(log) == 26  # 0.5 s at 50 Hz, both ends
    np.testing.assert_array_equal(log.time, np.arange(26) / 50.0)
    np.testing.assert_allclose(log["tip"][0], start, atol=1e-12)  # the tip did not jump
    np.testing.assert_allclose(log["tip"][-1], path[-1], atol=1e-4)
    np.testing.assert_allclose(log["tip"], tip_position(arm.model, log["q"]), atol=1e-12)
    assert np.all(log["tau"] == 0.0)
    np.testing.assert_allclose(log.skeleton().q, arm.q)  # geometry posed at the first sample
    assert log.extra["recording"]["mode"] == "ik"


def test_a_steady_drag_at_uneven_ticks_records_a_steady_tip_speed(arm):
    # 0.3 m/s in a fixed direction, fed at jittery ~60 Hz ticks (1 or 2 samples a tick
    # at 100 Hz): every sample must be placed by its time, so the speed stays constant.
    speed = 0.3
    direction = np.array([-0.8, -0.6])
    ticks = np.random.default_rng(7).uniform(0.008, 0.026, size=40)
    rec = TeachRecorder(arm, mode="ik", sample_rate=100.0)
    rec.record()
    start = arm.tip.copy()
    rec.grab(start)
    elapsed = 0.0
    for tick in ticks:
        elapsed += tick
        rec.drag(start + speed * elapsed * direction)
        rec.advance(tick)
    rec.stop()
    tip = rec.recorded("tip")
    assert len(tip) == int(elapsed * 100.0 + 1e-9) + 1
    # Where the cursor was at each sample's time k / 100 s (the tip follows it by IK).
    expected = start + speed * (np.arange(len(tip)) / 100.0)[:, None] * direction
    np.testing.assert_allclose(tip, expected, atol=1e-6)
    speeds = np.linalg.norm(np.diff(tip, axis=0), axis=1) * 100.0
    np.testing.assert_allclose(speeds, speed, rtol=1e-3)


def test_ik_tip_keeps_its_grab_offset_to_the_cursor(arm):
    rec = TeachRecorder(arm, mode="ik")
    offset = np.array([0.05, -0.02])
    grip = arm.tip - offset
    rec.grab(grip)
    down = np.array([0.0, -0.1])
    rec.drag(grip + down)
    rec.advance(0.2)
    np.testing.assert_allclose(rec.skeleton.tip, grip + down + offset, atol=1e-5)


def test_dynamics_recording_logs_the_spring_force_and_the_arm_coasts_to_rest(arm):
    rec = TeachRecorder(arm, mode="dynamics", sample_rate=100.0, friction=0.5, stiffness=200.0)
    rec.record()
    start = arm.tip.copy()
    grip = start + np.array([-0.2, -0.1])
    rec.grab(grip)
    rec.advance(0.6)
    held_tip = rec.skeleton.tip.copy()
    rec.release()
    rec.advance(1.0)
    rec.stop()
    log = rec.recorded_log()
    assert set(log.channels) == {"time", "q", "dq", "tau", "tip", "f_ext"}
    assert len(log) == 161
    np.testing.assert_array_equal(log.time, np.arange(161) / 100.0)
    held = log.time <= 0.6 + 1e-12
    np.testing.assert_allclose(
        log["f_ext"][held], 200.0 * (grip - log["tip"][held]), rtol=1e-12, atol=1e-12
    )
    assert np.all(log["f_ext"][~held] == 0.0)
    assert np.linalg.norm(held_tip - grip) < np.linalg.norm(start - grip) - 0.1  # pulled over
    assert np.linalg.norm(log["dq"][-1]) < 0.2 * np.max(np.linalg.norm(log["dq"], axis=1))
    assert log.extra["recording"]["friction"] == 0.5


def test_recording_stops_by_itself_after_the_duration(arm):
    rec = TeachRecorder(arm, mode="ik", sample_rate=50.0, duration=0.2)
    rec.record()
    rec.grab(arm.tip)
    rec.advance(1.0)
    assert rec.state == "done"
    assert rec.samples == 11  # round(0.2 · 50) + 1
    assert rec.recorded_time == pytest.approx(0.2)


def test_nothing_recorded_is_a_clear_error(arm):
    with pytest.raises(ValueError, match="nothing recorded"):
        TeachRecorder(arm).recorded_log()


def test_a_recording_is_a_valid_tracking_reference(arm, robot_file, tmp_path):
    tracking = pytest.importorskip("skelarm_tasks_tracking.plugin")
    rec = TeachRecorder(arm, mode="ik", sample_rate=100.0)
    rec.record()
    drag(rec, arm.tip + np.linspace([0.0, 0.0], [-0.2, 0.1], 46))
    rec.stop()
    rec.save(tmp_path / "taught.sklog.npz")
    registry = Registry.from_plugins(tracking, strict=True)
    for task_type, channel in (("trajectory_tracking", "tip"), ("joint_trajectory_tracking", "q")):
        scenario_file = tmp_path / f"{task_type}.toml"
        config = {**load_toml(robot_file), "task": {"type": task_type, "file": "taught.sklog.npz"}}
        scenario_file.write_text(tomli_w.dumps(config), encoding="utf-8")
        scenario = load_scenario(scenario_file, registry=registry)
        reference = scenario.config["task"]["reference"]
        assert scenario.task.duration == pytest.approx(0.75)  # the recording's length
        np.testing.assert_allclose(reference["time"], np.arange(76) / 100.0)
        np.testing.assert_allclose(
            reference[channel], StateLog.load(tmp_path / "taught.sklog.npz")[channel]
        )


def test_load_robot_reads_the_simulator_table_and_defaults_friction(robot_file, tmp_path):
    setup = load_robot(robot_file)  # [simulator] gravity = [0, -9.81], friction = 0.05
    assert (setup.friction, setup.gravity, setup.dt) == (0.05, (0.0, -9.81), 0.002)
    np.testing.assert_allclose(setup.skeleton.q, np.deg2rad([30.0, 60.0]))
    assert load_robot(robot_file, friction=0.2).friction == 0.2
    config = load_toml(robot_file)
    del config["simulator"]
    plain = tmp_path / "plain.toml"
    plain.write_text(tomli_w.dumps(config), encoding="utf-8")
    assert load_robot(plain).friction == DEFAULT_FRICTION


def _mouse(view, kind: QEvent.Type, point, buttons) -> None:
    pixel = view.screen_at(point)
    button = Qt.MouseButton.LeftButton
    event = QMouseEvent(
        kind,
        QPointF(pixel),
        view.mapToGlobal(QPointF(pixel)),
        button,
        buttons,
        Qt.KeyboardModifier.NoModifier,
    )
    QApplication.sendEvent(view, event)


@pytest.fixture
def open_recorder(qtbot, arm, tmp_path):
    def _open(mode: str) -> TeachRecorderWindow:
        window = TeachRecorderWindow(
            TeachRecorder(arm, mode=mode, sample_rate=50.0),
            output=tmp_path / f"{mode}.sklog.npz",
            autostart=False,
        )
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        return window

    return _open


@pytest.mark.parametrize("mode", ["ik", "dynamics"])
def test_window_records_a_mouse_drag_and_saves_it(qtbot, open_recorder, mode, tmp_path):
    window = open_recorder(mode)
    qtbot.keyClick(window.view, Qt.Key.Key_R)
    assert window.recorder.state == "armed"
    tip = window.recorder.skeleton.tip.copy()
    held = Qt.MouseButton.LeftButton
    step = np.array([-0.01, -0.005])
    _mouse(window.view, QEvent.Type.MouseButtonPress, tip, held)
    for k in range(1, 21):
        _mouse(window.view, QEvent.Type.MouseMove, tip + k * step, held)
        window.advance(1 / 50)
    _mouse(window.view, QEvent.Type.MouseButtonRelease, tip + 20 * step, Qt.MouseButton.NoButton)
    window.stop_button.click()
    assert window.recorder.state == "done"
    path = window.save()
    assert path == tmp_path / f"{mode}.sklog.npz"
    log = StateLog.load(path)
    assert len(log) == 21
    assert np.linalg.norm(log["tip"][-1] - log["tip"][0]) > 0.05  # the drag moved the tip
    assert "saved" in window.status_label.text()


def test_unsaved_is_set_by_a_finished_recording_and_cleared_by_saving(arm, tmp_path):
    rec = TeachRecorder(arm, mode="ik")
    rec.record()
    drag(rec, arm.tip + np.linspace([0.0, 0.0], [-0.1, 0.0], 10))
    assert not rec.unsaved  # still recording
    rec.stop()
    assert rec.unsaved
    rec.save(tmp_path / "taught.sklog.npz")
    assert not rec.unsaved
    rec.record()
    assert not rec.unsaved  # nothing finished yet


@pytest.mark.parametrize("answer", [False, True])
def test_r_after_stop_asks_before_discarding_an_unsaved_recording(
    qtbot, open_recorder, arm, answer, monkeypatch
):
    window = open_recorder("ik")
    asked = []

    def confirm() -> bool:
        asked.append(True)
        return answer

    monkeypatch.setattr(window, "confirm_discard", confirm)
    window.record()
    drag(window.recorder, arm.tip + np.linspace([0.0, 0.0], [-0.1, 0.0], 10))
    window.stop()
    samples = window.recorder.samples
    qtbot.keyClick(window.view, Qt.Key.Key_R)
    assert asked == [True]
    if answer:
        assert window.recorder.state == "armed" and window.recorder.samples == 0
    else:
        assert window.recorder.state == "done" and window.recorder.samples == samples


def test_r_after_saving_starts_a_new_recording_without_asking(
    qtbot, open_recorder, arm, monkeypatch
):
    window = open_recorder("ik")
    monkeypatch.setattr(window, "confirm_discard", lambda: pytest.fail("asked"))
    window.record()
    drag(window.recorder, arm.tip + np.linspace([0.0, 0.0], [-0.1, 0.0], 10))
    window.stop()
    assert window.save() is not None
    qtbot.keyClick(window.view, Qt.Key.Key_R)
    assert window.recorder.state == "armed"


def test_reset_puts_the_arm_back_and_discards_the_recording(open_recorder, arm):
    window = open_recorder("ik")
    window.record()
    window.recorder.grab(arm.tip)
    window.recorder.drag(arm.tip + np.array([0.0, -0.2]))
    window.advance(0.3)
    window.reset()
    assert window.recorder.samples == 0 and window.recorder.state == "idle"
    np.testing.assert_array_equal(window.recorder.skeleton.q, arm.q)
    assert not window.save_button.isEnabled()


@pytest.mark.parametrize("mode", ["ik", "dynamics"])
def test_recorder_window_renders_to_a_non_blank_png(open_recorder, arm, mode, tmp_path):
    window = open_recorder(mode)
    window.record()
    drag(window.recorder, arm.tip + np.linspace([0.0, 0.0], [-0.3, -0.2], 20))
    window.refresh()
    path = tmp_path / f"recorder_{mode}.png"
    assert window.grab().save(str(path))
    image = QImage(str(path))
    assert image.width() > 600 and image.height() > 400
    colors = {
        image.pixel(x, y) for x in range(0, image.width(), 4) for y in range(0, image.height(), 4)
    }
    assert len(colors) > 50


def test_cli_names_a_bad_robot_file_in_one_message(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert recorder_cli.main([str(missing)]) == 2
    err = capsys.readouterr().err
    assert "nope.toml" in err and "Traceback" not in err


def test_cli_flags_build_the_recorder_they_describe(robot_file):
    robot = robot_file
    args = recorder_cli.build_parser().parse_args(
        [
            str(robot),
            "--mode",
            "dynamics",
            "--sample-rate",
            "40",
            "--duration",
            "5",
            "--output",
            "x.sklog.npz",
        ]
    )
    rec = recorder_cli.build_recorder(args)
    assert (rec.mode, rec.sample_rate, rec.duration) == ("dynamics", 40.0, 5.0)
    assert rec.substeps * rec.step_dt == pytest.approx(1 / 40)  # plant steps divide the period
    assert rec.step_dt <= 0.002
    assert args.output == "x.sklog.npz"


def test_bad_mode_is_rejected_by_the_parser(tmp_path):
    with pytest.raises(SystemExit):
        recorder_cli.build_parser().parse_args([str(tmp_path / "r.toml"), "--mode", "fly"])


@pytest.mark.parametrize("mode", ["ik", "dynamics"])
def test_at_640_wide_the_recording_settings_stay_in_the_toolbar(qtbot, open_recorder, mode):
    window = open_recorder(mode)
    window.resize(640, 420)
    window.show()
    qtbot.waitExposed(window)
    qtbot.wait(20)
    label = window.info_label
    # Shortened in place, not pushed into the toolbar's overflow menu (hidden there).
    assert label.isVisible()
    assert label.geometry().right() <= window.toolbar.width()
    assert label.toolTip().split("\n") == label.text().split(SEPARATOR)  # the whole, a part a line
    assert label.text().startswith(f"{mode} mode") and label.text().endswith(".sklog.npz")


@pytest.mark.parametrize("answer", [False, True])
def test_backspace_or_closing_while_recording_asks_before_discarding(
    qtbot, open_recorder, arm, answer, monkeypatch
):
    # Seen under Xvfb: mid-drag, Backspace or Ctrl+Q threw the recording away unasked
    # (only a stopped one was "unsaved").
    window = open_recorder("ik")
    asked = []
    monkeypatch.setattr(window, "confirm_discard", lambda: asked.append(True) or answer)
    window.record()
    window.recorder.grab(arm.tip)
    window.recorder.drag(arm.tip + np.array([0.0, -0.2]))
    window.advance(0.3)
    samples = window.recorder.samples
    assert window.recorder.state == "recording" and samples > 5
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert asked == [True]
    if not answer:  # kept, stopped: it can still be saved
        assert window.recorder.state == "done" and window.recorder.samples == samples
        assert window.save_button.isEnabled()
        assert not window.close() and window.isVisible() and asked == [True, True]
    else:
        assert window.recorder.samples == 0 and window.recorder.state == "idle"


def test_the_force_label_keeps_off_the_recorded_path(qtbot, open_recorder):
    # Seen under Xvfb in `skelarm-gui record`: "31.1 N" printed over the path just
    # recorded, the label going straight beyond the arrow head where the path ran.
    import attrs

    from skelarm import Overlay, PathMarker
    from skelarm_gui.recorder import RECORDING_COLOR
    from skelarm_gui.scene import screen_to_world, world_to_screen

    window = open_recorder("dynamics")
    view = window.view
    rect = QRectF(view.rect())
    tip = window.recorder.skeleton.tip.copy()
    force = np.array([20.0, 12.0])  # N: the pull the spring gives (0.01 m/N)
    at, end = world_to_screen(view._view, rect, np.array([tip, tip + 0.01 * force]))
    ahead = (end - at) / np.hypot(*(end - at))
    across = np.array([-ahead[1], ahead[0]])
    # A recorded stroke crossing the arrow's line 20 px beyond its head.
    stroke = end + 20.0 * ahead + np.linspace(-80.0, 80.0, 41)[:, None] * across
    path = screen_to_world(view._view, rect, stroke)
    scene = attrs.evolve(
        window.make_scene(),
        overlay=Overlay(paths=[PathMarker(path, color=RECORDING_COLOR, style="solid")]),
        tip_force=force,
        drag_anchor=tip + 0.01 * force,
    )
    view.set_scene(scene)
    view.repaint()
    box = view.painted_labels["force"]
    dense = end + 20.0 * ahead + np.linspace(-80.0, 80.0, 321)[:, None] * across  # 0.5 px
    inside = (
        (dense[:, 0] >= box.left())
        & (dense[:, 0] <= box.right())
        & (dense[:, 1] >= box.top())
        & (dense[:, 1] <= box.bottom())
    )
    assert not inside.any()  # clear of the recorded path…
    assert not box.adjusted(-4, -4, 4, 4).contains(QPointF(*at))  # …and of the tip
    arrow = at + (end - at) * np.linspace(0, 1, 30)[:, None]
    assert not any(box.contains(QPointF(*p)) for p in arrow)  # …and of its arrow


@pytest.mark.parametrize("action", ["reset", "record", "close"])
def test_the_unsaved_question_saves_the_recording_when_asked(
    qtbot, open_recorder, arm, monkeypatch, action
):
    # Seen under Xvfb: Ctrl+Q after a recording asked "Discard it?" with Discard and
    # Cancel only (the simulator's question offers Export…): keeping the work took
    # Cancel, Ctrl+S and Ctrl+Q again.
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QMessageBox

    window = open_recorder("ik")
    window.record()
    drag(window.recorder, arm.tip + np.linspace([0.0, 0.0], [-0.1, 0.0], 10))
    window.stop()
    samples = window.recorder.samples
    assert window.recorder.unsaved and not window.output.exists()
    monkeypatch.undo()  # the real question (conftest answers it otherwise)
    seen: list[list[str]] = []

    def answer_save() -> None:
        box = QApplication.activeModalWidget()
        assert isinstance(box, QMessageBox)
        texts = [button.text().replace("&", "") for button in box.buttons()]
        seen.append(texts)
        # Without a Save button: Cancel, so the test fails instead of waiting for ever.
        box.buttons()[texts.index("Save" if "Save" in texts else "Cancel")].click()

    QTimer.singleShot(0, answer_save)
    try:
        if action == "close":
            window.close()
        else:
            getattr(window, action)()
    finally:  # no real question at teardown
        monkeypatch.setattr(TeachRecorderWindow, "confirm_discard", lambda self: True)
    assert seen and "Save" in seen[0], seen
    if action == "close":
        assert not window.isVisible()
    else:
        assert window.recorder.state == ("armed" if action == "record" else "idle")
    saved = StateLog.load(window.output)
    assert len(saved) == samples  # the recording, written before it went
    assert not window.recorder.unsaved
