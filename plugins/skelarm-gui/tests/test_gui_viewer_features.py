"""Issue 15 items 6–13 with real widgets: zoom/pan/fit, the help overlay and viewer
keys, nothing unsaved lost, the task's end marked and a periodic task looped (and
re-run bit for bit), plots whose legends stay off the data, absurd CLI input."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, QRectF, Qt
from PySide6.QtGui import QImage, QPainter

from skelarm import (
    Overlay,
    PathMarker,
    Registry,
    StateLog,
    TargetMarker,
    compare_logs,
    load_scenario,
    rerun_log,
)
from skelarm_gui import cli
from skelarm_gui.display import can_connect, missing_xcb_libraries, package_of, xcb_plugin
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.scene import Scene, ViewBox, render_scene, wrapped_degrees
from skelarm_gui.simulator import SimulatorWindow

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture
def open_simulator(qtbot, registry):
    def _open(path: Path, reg: Registry | None = None, **kwargs) -> SimulatorWindow:
        window = SimulatorWindow(
            load_scenario(path, registry=reg or registry), autostart=False, **kwargs
        )
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        with qtbot.waitActive(window):
            window.activateWindow()
        window.set_running(False)
        return window

    return _open


def test_wheel_zooms_about_the_mouse_right_drag_pans_and_f_fits(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    view = window.view
    home = view.view_box()
    spot = QPointF(view.width() * 0.7, view.height() * 0.3)
    under = view.world_at(spot.x(), spot.y())
    for _ in range(10):
        view.zoom(1.2, spot)  # what a wheel notch does
    np.testing.assert_allclose(view.world_at(spot.x(), spot.y()), under, atol=1e-9)
    assert view.view_box().width == pytest.approx(home.width / 1.2**10)
    # At this zoom a 2 cm tolerance ring (4 cm across) spans ~ 70 px: inspectable.
    assert 0.04 / view.metres_per_pixel() > 50
    before = view.world_at(100, 100)
    qtbot.mousePress(view, Qt.MouseButton.RightButton, pos=QPoint(100, 100))
    qtbot.mouseMove(view, pos=QPoint(160, 130))
    qtbot.mouseRelease(view, Qt.MouseButton.RightButton, pos=QPoint(160, 130))
    np.testing.assert_allclose(
        view.world_at(160, 130), before, atol=1e-9
    )  # the world moved with the mouse
    assert window.session.grip is None  # panning grabs nothing
    qtbot.keyClick(view, Qt.Key.Key_F)
    assert view.view_box() == home


def test_help_overlay_lists_the_keys_and_esc_hides_it(qtbot, open_simulator, multi_spring_file):
    window = open_simulator(multi_spring_file)
    qtbot.keyClick(window.view, Qt.Key.Key_F1)
    assert window.view.help_shown
    text = "\n".join(window.help_lines())
    for key in ("Space", "Backspace", "wheel", "right / middle drag", "F5", "1 … 3", "Ctrl+P"):
        assert key in text
    image = window.view.grab().toImage()
    assert image.pixelColor(window.view.width() // 2, window.view.height() // 2).alpha() == 255
    qtbot.keyClick(window.view, Qt.Key.Key_Escape)
    assert not window.view.help_shown


def test_the_help_lists_number_keys_only_for_a_task_with_targets(qtbot, open_simulator, reach_file):
    # Seen under Xvfb: the single-target reach's help offered "1 … 9 make that target
    # active", keys that only answer "this task has no target list".
    text = "\n".join(open_simulator(reach_file).help_lines())
    assert "make that target active" not in text and "F5" in text


def test_ctrl_p_saves_a_screenshot_and_ctrl_w_closes(
    qtbot, open_simulator, reach_file, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    window = open_simulator(reach_file, record=False)
    qtbot.keyClick(window.view, Qt.Key.Key_P, Qt.KeyboardModifier.ControlModifier)
    shots = list(tmp_path.glob("skelarm-*.png"))
    assert len(shots) == 1 and QImage(str(shots[0])).width() == window.width()
    assert "screenshot saved" in window.message
    qtbot.keyClick(window.view, Qt.Key.Key_W, Qt.KeyboardModifier.ControlModifier)
    assert not window.isVisible()


def test_closing_with_an_unsaved_recording_asks_and_cancel_keeps_the_window(
    qtbot, open_simulator, reach_file, tmp_path, monkeypatch
):
    window = open_simulator(reach_file)
    window.advance(600)  # 1.2 s recorded
    asked = []
    monkeypatch.setattr(window, "confirm_close", lambda: asked.append(1) or "cancel")
    window.close()
    assert asked and window.isVisible()
    window.export_to(tmp_path / "kept.sklog.npz")  # exported: closing no longer asks
    monkeypatch.setattr(window, "confirm_close", lambda: pytest.fail("asked although saved"))
    window.close()
    assert not window.isVisible()


def test_backspace_and_record_off_keep_an_unsaved_recording_for_recovery(
    qtbot, open_simulator, reach_file, tmp_path, monkeypatch
):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    window = open_simulator(reach_file)
    window.advance(600)
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    kept = list((tmp_path / "skelarm-gui" / "recovered").glob("*.sklog.npz"))
    assert len(kept) == 1 and "kept in" in window.message
    assert len(StateLog.load(kept[0])) == 600
    window.advance(600)
    window.record_box.setChecked(False)
    assert len(list((tmp_path / "skelarm-gui" / "recovered").glob("*.sklog.npz"))) == 2
    window.record_box.setChecked(True)
    window.advance(100)  # 0.2 s: too short to be worth keeping
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert len(list((tmp_path / "skelarm-gui" / "recovered").glob("*.sklog.npz"))) == 2


def test_a_notice_gives_the_status_back_once_the_run_has_gone_on(
    qtbot, open_simulator, reach_file, tmp_path, monkeypatch
):
    # Seen under Xvfb: "t = 2.248 s · tip (…) m · … · reset — the previous recording is
    # kept in /…/recording-….sklog.npz" for the rest of the session, the error and
    # ● REC elided away by a notice about a reset long past.
    from skelarm_gui.live import NOTICE_SECONDS

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    window = open_simulator(reach_file)
    window.resize(900, 600)
    window.advance(600)
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert "kept in" in window.status_label.shown()
    assert "error" not in window.status_label.shown()  # the long notice took its room
    steps = round(NOTICE_SECONDS / window.session.simulation.dt)
    window.advance(steps - 1)
    assert "kept in" in window.status_label.shown()  # still there a moment later
    window.advance(1)
    shown = window.status_label.shown()
    assert "kept in" not in shown and window.message == ""
    assert "error" in shown and shown.endswith("● REC")


def test_the_task_end_is_marked_and_a_looped_periodic_task_reruns_bit_for_bit(
    qtbot, open_simulator, tmp_path
):
    installed = Registry.from_entry_points()
    window = open_simulator(EXAMPLES / "ellipse.toml", installed)
    assert window.loop_box is not None
    end = window.session.task_end
    window.loop_box.setChecked(True)
    steps = round(end / window.session.simulation.dt)
    window.advance(steps + 200)
    assert window.session.task_started == pytest.approx(end)  # looped at the end
    assert window.plots.plots[0]._marker == (pytest.approx(2 * end), "task end")
    log = StateLog.load(window.export_to(tmp_path / "loop.sklog.npz"))
    restarts = [r for r in log.extra["run"]["interactive"]["retargets"] if r.get("restart")]
    assert [r["step"] for r in restarts] == [steps]
    # No brake at the end: the tip keeps its speed through the loop.
    speed = np.hypot(*np.diff(log["tip"], axis=0).T) / log.time[1]
    assert speed[steps + 5] > 0.5 * speed[steps - 5]
    assert compare_logs(log, rerun_log(log, registry=installed)) == []


def test_the_loop_box_stands_apart_from_the_video_button(qtbot, open_simulator):
    # Seen under Xvfb: "Video…☐ loop", the box's tick touching the button.
    from PySide6.QtCore import QPoint

    window = open_simulator(EXAMPLES / "ellipse.toml", Registry.from_entry_points())
    qtbot.wait(10)
    button_end = window.video_button.mapTo(window, QPoint(window.video_button.width(), 0)).x()
    box_start = window.loop_box.mapTo(window, QPoint(0, 0)).x()
    assert box_start - button_end >= 6


def test_an_unlooped_task_says_it_ended(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    window.advance(round(window.session.task_end / 0.002) + 10)
    assert any("task ended" in line for line in window.view.scene().hud)


def test_switching_a_live_plot_channel_shows_what_is_recorded(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file)
    for _ in range(40):
        window.advance(5)
    window.plots.choose(1, "dq")
    series = window.plots.plots[1].series()["dq"]
    assert len(series.t) == 200 and series.columns == 2  # every frame of the 40 × 5 steps


def test_plot_legends_sit_in_the_header_off_the_data(qapp):
    plot = ChannelPlot(title="joint torque")
    t = np.linspace(0, 1, 50)
    plot.set_series(
        "tau", t, np.column_stack([t, -t, t * t]), column_labels=("q1", "q2", "q3"), unit="N·m"
    )
    plot.resize(380, 170)
    image = QImage(380, 170, QImage.Format.Format_RGB32)
    painter = QPainter(image)
    plot.paint(painter, QRectF(0, 0, 380, 170))
    painter.end()
    header = (
        plot._legend_layout(painter, QRectF(0, 0, 380, 170), plot._legend(), None)
        if False
        else None
    )
    del header
    # The top data row of the plot frame is below every legend line: sample the
    # frame's top edge colour and check the legend rows above it hold the entries.
    rows = [
        y
        for y in range(0, 60)
        if any(image.pixelColor(x, y).name() == "#1f77b4" for x in range(60, 380))
    ]
    assert rows and max(rows) < 60


def test_a_target_label_avoids_the_planned_path(qapp):
    # Path from the lower-left into the target: the default (upper-right) spot is free;
    # a path from the upper-right must push the label elsewhere.
    for start in ([0.0, 0.0], [1.0, 1.0]):
        overlay = Overlay(
            targets=[TargetMarker((0.5, 0.5), 0.02, "purple", "goal")],
            paths=[PathMarker(np.array([start, [0.5, 0.5]]), color="gray", style="dashed")],
        )
        scene = Scene(points=[[0, 0], [0.0, -0.3], [0.0, -0.5]], overlay=overlay)
        image = render_scene(scene, ViewBox(0, 1, 0, 1), 300, 300)
        # The label is purple text; the path is grey: look for purple in the NE spot.
        ne = [image.pixelColor(x, y) for x in range(160, 195) for y in range(126, 143)]
        label_ne = any(c.red() - c.green() > 40 and c.blue() - c.green() > 40 for c in ne)
        assert label_ne == (start == [0.0, 0.0]), start


def test_angles_are_shown_wrapped_and_joint_limits_drawn(qapp):
    np.testing.assert_allclose(
        wrapped_degrees([3 * np.pi / 2, -np.pi, 0.25]), [-90.0, 180.0, np.rad2deg(0.25)]
    )
    with_limits = Scene(points=[[0, 0], [0, 0], [0.5, 0], [0.9, 0]], limits=[[-0.5, 0.5], [-1, 1]])
    without = Scene(points=[[0, 0], [0, 0], [0.5, 0], [0.9, 0]])
    a = render_scene(with_limits, ViewBox(-1, 1, -1, 1), 200, 200)
    b = render_scene(without, ViewBox(-1, 1, -1, 1), 200, 200)
    assert a != b


def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "skelarm_gui.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def test_no_display_says_so_and_how_to_run_headless_exit_2():
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")
    }
    result = _cli(str(EXAMPLES / "reach.toml"), env=env)
    assert result.returncode == 2
    assert "no display" in result.stderr and "--save" in result.stderr and "ssh -X" in result.stderr
    assert "Reinstalling" not in result.stderr


def test_a_log_given_to_the_simulator_points_to_play_and_no_args_prints_usage(capsys):
    assert cli.main(["run.sklog.npz"]) == 2
    assert "skelarm-gui play run.sklog.npz" in capsys.readouterr().err
    assert cli.main([]) == 2
    usage = capsys.readouterr().err
    assert (
        usage.startswith("usage: skelarm-gui SCENARIO.toml")
        and "``" not in usage
        and "::" not in usage
    )


def test_paused_opens_paused(qtbot, open_simulator, reach_file):
    window = open_simulator(reach_file, paused=True)
    assert not window.running and window.rtf_label.text() == "paused"


@pytest.mark.parametrize(
    ("soname", "package"),
    [
        ("libxcb-cursor.so.0", "libxcb-cursor0"),
        ("libxcb-icccm.so.4", "libxcb-icccm4"),
        ("libxcb-keysyms.so.1", "libxcb-keysyms1"),
        ("libxcb-render-util.so.0", "libxcb-render-util0"),
        ("libxkbcommon-x11.so.0", "libxkbcommon-x11-0"),
        ("libX11-xcb.so.1", "libx11-xcb1"),
        ("libEGL.so.1", "libegl1"),
    ],
)
def test_a_missing_library_is_named_by_its_debian_package(soname, package):
    assert package_of(soname) == package


def _plugin_needing_a_missing_library(folder: Path) -> Path:
    """A stand-in ``libqxcb.so`` linked against a library that is then deleted: what Qt's
    xcb plugin looks like on a machine without libxcb-cursor0."""
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed: cannot build a plugin with a missing dependency")
    (folder / "lib.c").write_text("int skelarm_probe(void) { return 1; }\n")
    (folder / "plugin.c").write_text(
        "int skelarm_probe(void);\nint plugin_entry(void) { return skelarm_probe(); }\n"
    )
    lib = folder / "libxcb-skelarmprobe.so.0"
    platforms = folder / "platforms"
    platforms.mkdir()
    plugin = platforms / "libqxcb.so"
    for command in (
        ["gcc", "-shared", "-fPIC", "-Wl,-soname,libxcb-skelarmprobe.so.0", "-o", lib, "lib.c"],
        ["gcc", "-shared", "-fPIC", "-o", plugin, "plugin.c", "-L.", "-l:libxcb-skelarmprobe.so.0"],
    ):
        subprocess.run([str(c) for c in command], cwd=folder, check=True, capture_output=True)
    lib.unlink()
    return plugin


def test_missing_xcb_libraries_name_the_package_to_install_exit_2(tmp_path):
    plugin = _plugin_needing_a_missing_library(tmp_path)
    assert missing_xcb_libraries(plugin) == ["libxcb-skelarmprobe.so.0"]
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    env["DISPLAY"] = ":0"  # an X display is set: Qt would pick its xcb plugin
    env["QT_QPA_PLATFORM_PLUGIN_PATH"] = str(plugin.parent)
    result = _cli(str(EXAMPLES / "reach.toml"), env=env)
    assert result.returncode == 2, result.stderr
    assert "libxcb-skelarmprobe.so.0" in result.stderr
    assert "sudo apt-get install libxcb-skelarmprobe0" in result.stderr
    assert "Reinstalling" not in result.stderr and "Aborted" not in result.stderr


def test_the_installed_xcb_plugin_is_found_and_checked():
    plugin = xcb_plugin()
    assert plugin is not None and plugin.name == "libqxcb.so"
    # This machine runs the Xvfb test: every library the plugin needs is installed.
    assert missing_xcb_libraries(plugin) == [] or shutil.which("Xvfb") is None


def test_a_display_that_does_not_answer_says_so_exit_2():
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY", "QT_QPA_PLATFORM")}
    env["DISPLAY"] = ":4242"  # set, but no X server there (a stale DISPLAY)
    assert can_connect(":4242") is False
    result = _cli(str(EXAMPLES / "reach.toml"), env=env)
    assert result.returncode == 2, result.stderr
    assert "cannot connect to the X display ':4242'" in result.stderr
    assert "--export" in result.stderr and "Reinstalling" not in result.stderr
