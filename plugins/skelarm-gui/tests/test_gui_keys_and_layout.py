"""Issue 15 items 1–2 with real widgets: the viewer's keys work right after a spin-box
arrow click (or while typing in one), and no status text can widen a window; at
640×420 every control stays on screen."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtWidgets import QAbstractSpinBox, QApplication, QWidget

from skelarm import load_scenario
from skelarm_gui.simulator import SimulatorWindow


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
