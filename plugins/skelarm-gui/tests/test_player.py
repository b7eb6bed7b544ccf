"""The log player window: scrubbing, stepping, playing, overlay, force arrow, plots."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtGui import QImage

from skelarm import ArmModel, Registry, Skeleton, StateLog, load_scenario, run_scenario
from skelarm_gui.player import PlayerWindow
from skelarm_gui.player_timeline import LogPlayback


@pytest.fixture
def reach_log(registry, reach_file) -> StateLog:
    """0.4 s of the test reach (201 frames at dt = 2 ms) with its embedded config."""
    return run_scenario(load_scenario(reach_file, registry=registry), duration=0.4)


@pytest.fixture
def open_player(qtbot):
    def _open(source, **kwargs) -> PlayerWindow:
        window = PlayerWindow(source, autoplay=False, **kwargs)
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        return window

    return _open


def pushed_log(frames: int = 11) -> StateLog:
    """A resting two-link arm pushed at the tip by a growing force (no task)."""
    model = ArmModel.from_links([0.5, 0.4], [1.0, 0.8], [0.02, 0.01])
    t = np.arange(frames) * 0.1
    q = np.c_[np.linspace(0.2, 0.8, frames), np.full(frames, 0.5)]
    f_ext = np.c_[np.arange(frames) * 2.0, np.zeros(frames)]
    return StateLog.from_channels(
        {"time": t, "q": q, "dq": np.zeros_like(q), "f_ext": f_ext},
        geometry=Skeleton(model).to_dict(),
    )


def test_scrubbing_the_slider_shows_the_arm_at_that_frames_pose(open_player, reach_log):
    window = open_player(reach_log)
    window.slider.setValue(137)  # what a drag of the slider does
    assert window.frame == 137
    assert window.time == reach_log.time[137]
    np.testing.assert_array_equal(window.view.scene().points, reach_log.skeleton(137).points)
    assert all(plot._cursor == reach_log.time[137] for plot in window.plots.plots)
    assert "frame 138 / 201" in window.time_label.text()


def test_arrow_keys_step_one_frame_and_space_toggles_play(qtbot, open_player, reach_log):
    window = open_player(reach_log)
    window.seek_frame(10)
    qtbot.keyClick(window.view, Qt.Key.Key_Right)
    assert window.frame == 11
    qtbot.keyClick(window.view, Qt.Key.Key_Left)
    qtbot.keyClick(window.view, Qt.Key.Key_Left)
    assert window.frame == 9
    qtbot.keyClick(window.view, Qt.Key.Key_Space)
    assert window.playing
    qtbot.keyClick(window.view, Qt.Key.Key_Space)
    assert not window.playing
    qtbot.keyClick(window.view, Qt.Key.Key_End)
    assert window.frame == len(reach_log) - 1


def test_playing_moves_simulated_time_by_wall_time_times_speed_and_stops_at_the_end(
    open_player, reach_log
):
    window = open_player(reach_log)
    window.speed_box.setCurrentIndex(window.speed_box.findText("2×"))
    assert window.speed == 2.0
    window.play()
    window.advance(0.05)
    assert window.time == pytest.approx(0.1)
    assert window.frame == 50  # t = 0.1 s at dt = 2 ms
    window.advance(1.0)
    assert not window.playing and window.frame == len(reach_log) - 1
    window.play()  # at the end, Play starts over
    assert window.time == 0.0


def test_loop_wraps_around_to_the_start(open_player, reach_log):
    window = open_player(reach_log)
    window.loop_box.setChecked(True)
    window.play()
    window.advance(0.5)  # 0.1 s past the 0.4 s end
    assert window.playing
    assert window.time == pytest.approx(0.1)


def test_between_recorded_frames_the_pose_is_interpolated(reach_log):
    playback = LogPlayback(reach_log)
    t = 0.5 * (reach_log.time[20] + reach_log.time[21])
    np.testing.assert_allclose(
        playback.pose_at(t), 0.5 * (reach_log["q"][20] + reach_log["q"][21]), rtol=1e-12
    )
    assert playback.frame_at(t) == 20
    assert playback.frame_at(-1.0) == 0 and playback.frame_at(99.0) == len(reach_log) - 1


def test_the_task_overlay_comes_from_the_embedded_scenario(registry, open_player, reach_log):
    window = open_player(reach_log)
    targets = window.playback.overlay.targets
    assert [list(t.pos) for t in targets] == [[0.3, 0.6]]
    assert window.view.scene().overlay is window.playback.overlay
    assert "task gui_reach" in window.status_label.text()
    assert "no task overlay" not in window.status_label.text()


def test_a_log_whose_task_plugin_is_missing_plays_without_overlay_and_says_so(
    open_player, reach_log
):
    playback = LogPlayback(reach_log, registry=Registry.from_plugins())
    window = open_player(playback)
    assert len(window.playback.overlay.targets) == 0 and len(window.playback.overlay.paths) == 0
    assert "'gui_reach' is not installed" in window.status_label.text()
    window.seek_frame(100)  # still plays
    np.testing.assert_array_equal(window.view.scene().points, reach_log.skeleton(100).points)


def test_the_f_ext_channel_draws_the_force_arrow_of_the_frame_shown(open_player):
    log = pushed_log()
    window = open_player(log)
    window.seek_frame(4)
    np.testing.assert_array_equal(window.view.scene().tip_force, [8.0, 0.0])
    window.force_box.setChecked(False)
    assert window.view.scene().tip_force is None
    assert "no task in this log" in window.status_label.text()


def test_without_f_ext_the_force_toggle_is_disabled(open_player, reach_log):
    window = open_player(reach_log)
    assert not window.force_box.isEnabled()
    assert window.view.scene().tip_force is None


def test_com_toggle_and_channel_choice(open_player, reach_log):
    window = open_player(reach_log, show_com=True)
    assert window.view.scene().show_com
    window.com_box.setChecked(False)
    assert not window.view.scene().show_com
    assert window.plots.channels() == ["q", "tau", "equilibrium"]
    window.plots.choose(2, "dq")
    series = window.plots.plots[2].series()["dq"]
    np.testing.assert_array_equal(series.values, reach_log["dq"])


def test_player_window_renders_to_a_non_blank_png(open_player, reach_log, tmp_path):
    window = open_player(reach_log, show_com=True)
    window.seek_frame(120)
    path = tmp_path / "player.png"
    assert window.grab().save(str(path))
    image = QImage(str(path))
    assert image.width() > 600 and image.height() > 400
    colors = {
        image.pixel(x, y) for x in range(0, image.width(), 4) for y in range(0, image.height(), 4)
    }
    assert len(colors) > 50


def test_a_speed_off_the_menu_is_added_to_it(open_player, reach_log):
    window = open_player(reach_log, speed=0.75)
    assert window.speed_box.currentText() == "0.75×"
    window.play()
    window.advance(0.1)
    assert window.time == pytest.approx(0.075)


def test_after_a_target_switch_the_player_shows_the_target_then_active(
    registry, multi_spring_file, open_player, tmp_path
):
    # Seen under Xvfb: a simulator recording switched from target 1 to 2 at 0.5 s
    # played with target 1 highlighted (and its plan drawn) to the end.
    from skelarm_gui.simulator import SimulatorWindow

    sim = SimulatorWindow(load_scenario(multi_spring_file, registry=registry), autostart=False)
    sim.advance(100)
    sim.retarget(1)  # key 2 at step 100
    sim.advance(150)
    sim.retarget(2)  # key 3 at step 250
    sim.advance(50)
    log = StateLog.load(sim.export_to(tmp_path / "switched.sklog.npz"))
    sim.close()
    window = open_player(log)

    def active_at(frame: int) -> list[bool]:
        window.seek_frame(frame)
        return [marker.active for marker in window.view.scene().overlay.targets]

    assert active_at(0) == [True, False, False]
    assert active_at(99) == [True, False, False]
    assert active_at(100) == [False, True, False]
    assert active_at(249) == [False, True, False]
    assert active_at(len(log) - 1) == [False, False, True]
    # Scrubbing back shows the first target again.
    assert active_at(10) == [True, False, False]


def test_the_slider_keeps_its_length_from_the_first_frame_to_the_last(qtbot, open_player):
    # Seen under Xvfb on a 10.77 s log of 5386 frames: the readout "t = 10.770 / 10.770 s
    # frame 5386 / 5386" was wider than "t = 0.004 / 10.770 s   frame 3 / 5386", so the
    # slider's end moved by ~25 px as the time went on.
    from PySide6.QtWidgets import QApplication

    window = open_player(pushed_log(frames=12001))  # 0 … 1200 s
    window.resize(1180, 680)
    QApplication.processEvents()
    widths = set()
    for frame in (0, 3, 99, 1234, 12000):
        window.seek_frame(frame)
        QApplication.processEvents()  # the layout takes the readout's new size
        widths.add(window.slider.width())
    assert "frame 12001 / 12001" in window.time_label.text()
    assert len(widths) == 1, widths
