"""The simulator's error readout (HUD and status bar) is the run's own error: the last
recorded frame's, measured as the task's metrics measure it, so a recording paused
at its end shows the ``final_tip_error`` its export reports; and after a tracking
task's end the readout says that it measures to the reference the controller holds
(the tracking metrics measure to the task's path, which goes on)."""

from __future__ import annotations

from pathlib import Path

import pytest

from skelarm import Registry, load_scenario, run_metrics, run_scenario
from skelarm_gui.simulator import SimulatorWindow

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture(scope="module")
def installed() -> Registry:
    return Registry.from_entry_points()


def _open(qtbot, path: Path, registry: Registry) -> SimulatorWindow:
    window = SimulatorWindow(load_scenario(path, registry=registry), autostart=False)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    window.start_first_step()
    window.settle()
    window.set_running(False)
    return window


def _error_line(window: SimulatorWindow) -> str:
    (line,) = [line for line in window.view.scene().hud if line.startswith("error")]
    return line


def test_a_trackers_error_readout_is_the_runs_final_tip_error(qtbot, installed):
    path = EXAMPLES / "ellipse.toml"
    window = _open(qtbot, path, installed)
    window.advance(1499)  # 1500 steps: 3 s round the ellipse, the tip moving ~1 m/s
    log = window.session.recorded_log()
    final = run_metrics(log, registry=installed)["tracking"]["final_tip_error"]
    # The recording is the headless run of its length: the same metric, independently.
    headless = run_scenario(load_scenario(path, registry=installed), duration=log.time[-1])
    assert run_metrics(headless, registry=installed)["tracking"]["final_tip_error"] == final
    assert _error_line(window) == f"error {final * 1000:6.1f} mm to the reference"
    assert f"error {final * 1000:.1f} mm to the reference" in window.status_label.text()
    assert f"t = {log.time[-1]:7.3f} s" in window.view.scene().hud  # that frame's time


def test_after_a_trackers_end_the_readout_says_it_measures_to_the_held_reference(qtbot, installed):
    window = _open(qtbot, EXAMPLES / "ellipse.toml", installed)
    window.advance(2499)  # 5 s: the 4 s task ended a second ago, the arm holds its end
    line = _error_line(window)
    assert line.endswith(" mm to the held reference")
    assert float(line.split()[1]) < 0.1  # holding the reference's last point…
    log = window.session.recorded_log()
    final = run_metrics(log, registry=installed)["tracking"]["final_tip_error"]
    assert final > 0.5  # …while the ellipse the metric measures to went on (m)
    assert "to the held reference" in window.status_label.text()


def test_a_reachs_error_readout_is_the_runs_final_tip_error(qtbot, installed):
    window = _open(qtbot, EXAMPLES / "reach.toml", installed)
    window.advance(299)  # mid-reach: the tip moving
    log = window.session.recorded_log()
    final = run_metrics(log, registry=installed)["reach"]["final_tip_error"]
    assert _error_line(window) == f"error {final * 1000:6.1f} mm"
