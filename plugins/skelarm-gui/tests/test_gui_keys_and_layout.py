"""Issue 15 items 1–2 with real widgets: the viewer's keys work right after a spin-box
arrow click (or while typing in one), and no status text can widen a window; at
640×420 every control stays on screen."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtWidgets import QAbstractSpinBox, QApplication, QWidget

import skelarm
from skelarm import Registry, load_scenario
from skelarm_gui import cli
from skelarm_gui.simulator import SimulatorWindow

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture
def simulator(qtbot, registry, multi_spring_file):
    window = SimulatorWindow(load_scenario(multi_spring_file, registry=registry), autostart=False)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    with qtbot.waitActive(window):
        window.activateWindow()
    window.set_running(False)
    return window


def _arrow(box: QAbstractSpinBox, up: bool = True) -> QPoint:
    # The step buttons sit at the right edge, up above down.
    return QPoint(box.width() - 6, box.height() // 4 if up else 3 * box.height() // 4)


def _focused() -> QWidget:
    widget = QApplication.focusWidget()
    assert widget is not None
    return widget


@pytest.mark.parametrize("name", ["speed_box", "stiffness_box"])
def test_after_a_spin_box_arrow_click_space_pauses_and_backspace_resets(qtbot, simulator, name):
    box = getattr(simulator, name)
    before = box.value()
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=_arrow(box))
    assert box.value() > before  # the click did step the value
    assert _focused() is simulator.view  # …and the keys went back to the view
    qtbot.keyClick(_focused(), Qt.Key.Key_Space)
    assert simulator.running
    assert box.value() > before  # Space did not erase the value
    qtbot.keyClick(_focused(), Qt.Key.Key_Space)
    simulator.advance(50)
    qtbot.keyClick(_focused(), Qt.Key.Key_Backspace)
    assert simulator.session.time == 0.0
    qtbot.keyClick(_focused(), Qt.Key.Key_2)
    assert simulator.session.active_index == 1


def test_typing_in_a_spin_box_then_space_sets_the_value_and_pauses(qtbot, simulator):
    box = simulator.speed_box
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=QPoint(8, box.height() // 2))
    assert _focused() is not simulator.view  # a click on the text is for typing
    box.lineEdit().selectAll()
    qtbot.keyClicks(_focused(), "2")
    qtbot.keyClick(_focused(), Qt.Key.Key_Space)
    assert box.value() == 2.0 and simulator.pacer.speed == 2.0
    assert simulator.running  # Space was the viewer's pause/resume, not a typed blank
    assert _focused() is simulator.view
    qtbot.mouseClick(box, Qt.MouseButton.LeftButton, pos=QPoint(8, box.height() // 2))
    qtbot.keyClick(_focused(), Qt.Key.Key_Escape)
    assert _focused() is simulator.view


def test_a_long_status_message_never_widens_the_window(qtbot, simulator, tmp_path: Path):
    simulator.resize(900, 600)
    qtbot.wait(10)
    width = simulator.width()
    deep = tmp_path.joinpath(*["a-rather-long-directory-name"] * 12)
    deep.mkdir(parents=True)
    simulator.advance(10)
    written = simulator.export_to(deep / "run.sklog.npz")
    qtbot.wait(10)
    assert simulator.width() == width
    assert simulator.minimumSizeHint().width() < 640
    label = simulator.status_label
    assert str(written) in label.toolTip()  # the whole text stays readable
    # The RTF keeps its own slot right of the status text: they cannot overlap.
    assert label.geometry().right() < simulator.rtf_label.geometry().left()


def test_at_640_by_420_every_control_is_on_screen(qtbot, simulator):
    simulator.resize(640, 420)
    qtbot.wait(20)
    assert simulator.width() <= 640 and simulator.height() <= 420
    controls = [
        simulator.pause_button,
        simulator.step_button,
        simulator.reset_button,
        simulator.speed_box,
        simulator.stiffness_box,
        simulator.com_box,
        simulator.record_box,
        simulator.export_button,
        simulator.target_box,
    ]
    frame = simulator.rect()
    for widget in controls:
        assert widget.isVisible(), widget
        top_left = widget.mapTo(simulator, QPoint(0, 0))
        box = widget.rect().translated(top_left)
        assert frame.contains(box), (widget, box, frame)
    assert simulator.view.isVisible() and simulator.view.width() > 200
    for plot in simulator.plots.plots:
        assert plot.isVisible() and plot.height() >= 40


@pytest.fixture
def opened_by_cli(monkeypatch, qtbot):
    """Run ``skelarm-gui ARGS`` for real up to the window, which is kept instead of entering
    the event loop."""
    from skelarm_gui import app

    opened = []
    real_open = app.open_window

    def keep(*args, **kwargs):
        window = real_open(*args, **kwargs)
        qtbot.addWidget(window)
        opened.append(window)
        return window

    monkeypatch.setattr(app, "open_window", keep)
    monkeypatch.setattr(QApplication, "exec", lambda self: 0)

    def _run(*argv: str):
        with skelarm.use_registry(Registry.from_entry_points()):  # the installed plugins
            assert cli.main([*argv, "--paused"]) == 0
        window = opened[-1]
        with qtbot.waitActive(window):
            window.activateWindow()
        return window

    return _run


def test_active_is_the_files_0_based_key_and_the_window_numbers_targets_from_1(
    qtbot, opened_by_cli
):
    window = opened_by_cli(str(EXAMPLES / "multi_target.toml"), "--active", "2")
    session = window.session
    assert session.active_index == 2  # [task].active = 2: the third target
    assert session.scenario.config["task"]["active"] == 2
    # Everything the window shows says "3" for it, and key 3 is the same target.
    assert window.target_box.currentText() == "target 3"
    assert "target 3" in window.view.scene().hud
    assert "target 3" in window.status_label.text()
    qtbot.keyClick(window.view, Qt.Key.Key_1)
    # Target 1's reference is not built yet: the new start is built in the worker.
    qtbot.waitUntil(lambda: window.background is None, timeout=60_000)
    assert session.active_index == 0 and window.target_box.currentText() == "target 1"
    assert "target 1" in window.view.scene().hud
    qtbot.keyClick(window.view, Qt.Key.Key_7)
    assert session.active_index == 0
    assert "no target 7: this task has targets 1 … 4" in window.status_label.text()


def test_a_number_key_without_a_target_list_says_so(qtbot, opened_by_cli):
    window = opened_by_cli(str(EXAMPLES / "reach.toml"))
    qtbot.keyClick(window.view, Qt.Key.Key_2)
    assert "key 2: this task has no target list" in window.status_label.text()


def test_active_help_says_how_the_index_maps_to_the_windows_numbers(capsys):
    with pytest.raises(SystemExit):
        cli.main([str(EXAMPLES / "multi_target.toml"), "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "as [task].active: 0-based, so 0 is the first target (the window's target 1" in text


def test_at_640x420_the_hud_moves_off_a_target_it_would_cover(qtbot):
    import attrs
    from PySide6.QtCore import QRectF

    from skelarm_gui.scene import hud_box, render_scene, world_to_screen

    installed = Registry.from_entry_points()
    scenario = load_scenario(EXAMPLES / "multi_target.toml", registry=installed)
    window = SimulatorWindow(scenario, autostart=False, record=False)
    qtbot.addWidget(window)
    window.resize(640, 420)
    with qtbot.waitExposed(window):
        window.show()
    window.retarget(2)  # target 3 at (-0.2, 1.4): under the top-left corner at this size
    window.advance(1100)  # past the task's end: the HUD has its widest line
    view = window.view
    scene = view.scene()
    assert any("task ended" in line for line in scene.hud)
    rect = QRectF(view.rect())
    box = hud_box(rect, view.view_box(), scene)
    assert box is not None and rect.contains(box)
    x, y = world_to_screen(view.view_box(), rect, scene.overlay.targets[2].pos)
    ring = QRectF(x - 30, y - 30, 60, 60)  # the ring and its label around it
    assert not box.intersects(ring)
    # Every pixel of target 3 and its label is drawn exactly as without a HUD.
    width, height = view.width(), view.height()
    with_hud = render_scene(scene, view.view_box(), width, height)
    without = render_scene(attrs.evolve(scene, hud=()), view.view_box(), width, height)
    for px in range(int(ring.left()), int(ring.right())):
        for py in range(max(0, int(ring.top())), int(ring.bottom())):
            assert with_hud.pixel(px, py) == without.pixel(px, py)
    # …and the HUD is drawn somewhere (it did not just vanish).
    assert with_hud != without


def test_a_status_line_too_wide_loses_whole_parts_from_its_end(qtbot):
    from PySide6.QtGui import QFont, QFontMetrics

    from skelarm_gui.widgets import SEPARATOR, fit_status

    def line(*parts: str) -> str:
        return SEPARATOR.join(parts)

    metrics = QFontMetrics(QFont())
    text = line(
        "t = 25.752 s", "target goal", "tip (0.550, 1.210) m", "error 0.0 mm ✓ reached", "● REC"
    )
    assert fit_status(text, metrics, metrics.horizontalAdvance(text)) == text
    head = line("t = 25.752 s", "target goal", "tip (0.550, 1.210) m", "…")
    # Room for the first three parts (and the mark), not for the fourth.
    assert fit_status(text, metrics, metrics.horizontalAdvance(head)) == head
    assert fit_status(text, metrics, metrics.horizontalAdvance(head) - 1) == (
        line("t = 25.752 s", "target goal", "…")
    )
    # A first part wider than the room, or a text of one part, is elided in its middle.
    path = "exported to /a/very/long/folder/name/that/goes/on/run.sklog.npz"
    width = metrics.horizontalAdvance(path) // 2
    shown = fit_status(path, metrics, width)
    assert "…" in shown and shown.startswith("exported") and shown.endswith("npz")
    assert metrics.horizontalAdvance(shown) <= width


def test_a_notice_keeps_its_place_when_the_status_line_is_too_wide(qtbot, simulator, tmp_path):
    # Seen under Xvfb at 1180 px: after an export to a long path, a reset (recording
    # kept for recovery) or a stop on an absurd state, the bar read "… · ● REC · …":
    # the notice, the one thing just said, was the part dropped.
    deep = tmp_path.joinpath(*["a-rather-long-directory-name"] * 6)
    deep.mkdir(parents=True)
    simulator.advance(10)
    written = simulator.export_to(deep / "my-long-named-recording-of-the-reach.sklog.npz")
    qtbot.wait(10)
    label = simulator.status_label
    shown = label.shown()
    metrics = label.fontMetrics()
    assert metrics.horizontalAdvance(shown) <= label.contentsRect().width()
    assert "saved " in shown and shown.endswith(written.name)  # the file's name is there
    assert shown.startswith("t = ")  # …and the time still leads the line
    assert str(written) in label.toolTip()


def test_fit_status_gives_the_status_parts_up_before_the_notice(qtbot):
    from PySide6.QtGui import QFont, QFontMetrics

    from skelarm_gui.widgets import SEPARATOR, fit_status

    metrics = QFontMetrics(QFont())
    status = SEPARATOR.join(
        ["t = 0.010 s", "target goal", "tip (-1.512, 0.855) m", "error 2091.9 mm", "● REC"]
    )
    notice = "stopped at t = 0.010 s: joint 2 spins at 5.75e+04 rad/s"
    both = f"{status}{SEPARATOR}{notice}"
    assert fit_status(status, metrics, metrics.horizontalAdvance(both), notice) == both
    short = SEPARATOR.join(["t = 0.010 s", "target goal", "…", notice])
    assert fit_status(status, metrics, metrics.horizontalAdvance(short), notice) == short
    # Too narrow even for the first part and the whole notice: the notice is elided in
    # its middle beside the time, both ends kept.
    width = metrics.horizontalAdvance(f"t = 0.010 s{SEPARATOR}{notice}") - 40
    shown = fit_status(status, metrics, width, notice)
    assert shown.startswith(f"t = 0.010 s{SEPARATOR}stopped") and shown.endswith("rad/s")
    assert "…" in shown and metrics.horizontalAdvance(shown) <= width


def test_the_status_tooltip_is_wrapped_to_a_readable_width(qtbot, simulator, tmp_path):
    # Seen under Xvfb: hovering the status bar after an export showed the whole line
    # (time, target, tip, error, REC and "saved PATH") as one tooltip line across the
    # screen. Now: one part a line, none wider than TOOLTIP_COLUMNS but the path itself.
    from skelarm_gui.widgets import TOOLTIP_COLUMNS

    deep = tmp_path.joinpath(*["a-rather-long-directory-name"] * 3)
    deep.mkdir(parents=True)
    simulator.advance(10)
    written = simulator.export_to(deep / "run.sklog.npz")
    simulator.notify(
        f"saved {written} — the recording goes on; Export… again writes what follows, "
        "and a reset (Backspace) starts a new one"
    )
    label = simulator.status_label
    lines = label.toolTip().split("\n")
    assert len(lines) >= 4
    for line in lines:
        assert len(line) <= TOOLTIP_COLUMNS or " " not in line, line
    assert str(written) in lines  # the path is whole, on a line of its own
    assert lines[0].startswith("t = ") and "● REC" in lines
    # Nothing lost: the same words as the one-line text the bar elides.
    words = label.text().split()
    assert " ".join(lines).split() == [w for w in words if w != "·"]


def _separators(text: str) -> set[str]:
    import re

    return set(re.findall(r"\s+·\s+", text))  # not the "·" of a unit such as N·m


def test_every_status_bar_separator_is_the_same(qtbot, simulator, robot_file):
    # The bar read "…  ·  tip (0.436, 0.646) m  ·  error 253.7 mm · ● REC · a notice":
    # the separators before ● REC and the notice single-spaced, the others not.
    from skelarm_gui.sandbox import DynamicsSandbox
    from skelarm_gui.widgets import SEPARATOR

    simulator.advance(10)
    assert simulator.session.recording
    simulator.notify("a notice")
    text = simulator.status_label.text()
    assert "● REC" in text and text.endswith("a notice")
    assert text.count("·") >= 5
    assert _separators(text) == {SEPARATOR}, text
    assert f"{SEPARATOR}● REC{SEPARATOR}a notice" in text

    sandbox = DynamicsSandbox(load_scenario(robot_file), autostart=False)
    qtbot.addWidget(sandbox)
    sandbox.notify("a notice")
    assert _separators(sandbox.status_label.text()) == {SEPARATOR}

    from skelarm_gui.player import PlayerWindow

    player = PlayerWindow(simulator.session.recorded_log(), autoplay=False)
    qtbot.addWidget(player)
    player.notify("a notice")
    assert player.status_label.text().count("·") >= 4
    assert _separators(player.status_label.text()) == {SEPARATOR}
