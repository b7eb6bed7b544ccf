"""The viewer keys mean the same in every window with an arm view (issue 15 items 9 and
11): ? / F1 help (listing the window's own keys and the shared ones), Esc hides it,
the wheel zooms, F fits to the task again, Ctrl+P saves a screenshot of the window,
Ctrl+W closes it — in the simulator, the sandbox, the inspector, the log player and
the teach recorder, with real widgets."""

from __future__ import annotations

import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QImage

from skelarm import Skeleton, load_scenario, run_scenario
from skelarm_gui.inspector import KinematicsInspector
from skelarm_gui.player import PlayerWindow
from skelarm_gui.recorder import TeachRecorderWindow
from skelarm_gui.recorder_session import TeachRecorder
from skelarm_gui.sandbox import DynamicsSandbox
from skelarm_gui.simulator import SimulatorWindow
from skelarm_gui.viewer import VIEWER_HELP

KINDS = ("simulator", "sandbox", "inspector", "player", "recorder")
OWN_KEY = {  # a key each window documents in its own help rows
    "simulator": "F5",
    "sandbox": "Backspace",
    "inspector": "left click / drag",
    "player": "Home / End",
    "recorder": "Ctrl+S",
}


def status_text(window) -> str:
    """What the window's status bar says (its own status line, or Qt's message)."""
    label = getattr(window, "status_label", None)
    return label.text() if label is not None else window.statusBar().currentMessage()


@pytest.fixture
def open_window(qtbot, registry, reach_file, robot_file, tmp_path):
    def _open(kind: str):
        if kind == "simulator":
            window = SimulatorWindow(
                load_scenario(reach_file, registry=registry), autostart=False, record=False
            )
        elif kind == "sandbox":
            window = DynamicsSandbox(load_scenario(robot_file), autostart=False)
        elif kind == "inspector":
            window = KinematicsInspector(load_scenario(robot_file))
        elif kind == "player":
            log = run_scenario(load_scenario(reach_file, registry=registry), duration=0.2)
            window = PlayerWindow(log, autoplay=False)
        else:
            recorder = TeachRecorder(Skeleton.from_toml(robot_file), mode="ik")
            window = TeachRecorderWindow(
                recorder, output=tmp_path / "rec.sklog.npz", autostart=False
            )
        qtbot.addWidget(window)
        with qtbot.waitExposed(window):
            window.show()
        with qtbot.waitActive(window):
            window.activateWindow()
        window.view.setFocus()
        return window

    return _open


@pytest.mark.parametrize("kind", KINDS)
def test_f1_and_question_mark_show_the_windows_keys_and_esc_hides_them(qtbot, open_window, kind):
    window = open_window(kind)
    view = window.view
    qtbot.keyClick(view, Qt.Key.Key_F1)
    assert view.help_shown
    text = "\n".join(window.help_lines())
    assert OWN_KEY[kind] in text
    for row in VIEWER_HELP:
        assert row in text
    before = view.grab().toImage()
    qtbot.keyClick(view, Qt.Key.Key_Escape)
    assert not view.help_shown
    # The panel really was painted: the centre of the view changes when it goes.
    after = view.grab().toImage()
    assert before != after
    qtbot.keyClick(view, Qt.Key.Key_Question)  # (Shift+/ under X: the Xvfb test)
    assert view.help_shown


@pytest.mark.parametrize("kind", KINDS)
def test_zoom_then_f_fits_the_view_again(qtbot, open_window, kind):
    window = open_window(kind)
    view = window.view
    home = view.view_box()
    view.zoom(1.2**6, QPointF(view.width() * 0.3, view.height() * 0.6))  # six wheel notches
    assert view.view_box().width == pytest.approx(home.width / 1.2**6)
    qtbot.keyClick(view, Qt.Key.Key_F)
    assert view.view_box() == home


@pytest.mark.parametrize("kind", KINDS)
def test_right_drag_pans_without_touching_the_arm(qtbot, open_window, kind):
    window = open_window(kind)
    view = window.view
    scene_before = view.scene().points.copy()
    grabbed = view.world_at(100, 100)
    qtbot.mousePress(view, Qt.MouseButton.RightButton, pos=QPoint(100, 100))
    qtbot.mouseMove(view, pos=QPoint(150, 140))
    qtbot.mouseRelease(view, Qt.MouseButton.RightButton, pos=QPoint(150, 140))
    assert view.world_at(150, 140) == pytest.approx(grabbed, abs=1e-9)
    assert (view.scene().points == scene_before).all()


@pytest.mark.parametrize("kind", KINDS)
def test_ctrl_p_saves_a_screenshot_and_ctrl_w_closes(
    qtbot, open_window, kind, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    window = open_window(kind)
    qtbot.keyClick(window.view, Qt.Key.Key_P, Qt.KeyboardModifier.ControlModifier)
    shots = list(tmp_path.glob("skelarm-*.png"))
    assert len(shots) == 1
    image = QImage(str(shots[0]))
    assert (image.width(), image.height()) == (window.width(), window.height())
    assert f"screenshot saved to {shots[0].name}" in status_text(window)
    qtbot.keyClick(window.view, Qt.Key.Key_W, Qt.KeyboardModifier.ControlModifier)
    assert not window.isVisible()
