"""Issue 15 item 4: a controller slower than a timer tick (an MPC with horizon 80 takes
~0.46 s a step) must not freeze the window. Measured without the wall clock: a fake
clock makes each control call "take" 0.461 s, and a gate holds the step in the
controller for as long as the test wants; every timer tick in that time must redraw
and the mouse and keys must still work."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt

from skelarm import Controller, ControllerSpec, Skeleton, load_scenario
from skelarm_gui.live import STEP_BUDGET
from skelarm_gui.simulator import SimulatorWindow

STEP_SECONDS = 0.461  # one MPC step (horizon 80) as measured in issue 15


class FakeClock:
    """A wall clock that only moves when told to (s)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class SlowSpring(Controller):
    """An endpoint spring that "takes" ``STEP_SECONDS`` of the fake clock per call and,
    while ``gate`` is closed, really waits inside `control` (a step in progress)."""

    def __init__(self, target: np.ndarray, clock: FakeClock, gate: threading.Event) -> None:
        self.target = np.asarray(target, dtype=float)
        self.clock, self.gate = clock, gate
        self.calls = 0
        self.inside = threading.Event()

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        self.inside.set()
        assert self.gate.wait(60), "the test never opened the gate"
        self.inside.clear()
        self.clock.now += STEP_SECONDS
        self.calls += 1
        force = 150.0 * (self.target - skeleton.tip) - 25.0 * skeleton.tip_velocity
        return skeleton.jacobian().T @ force


def _scenario_of(registry_with, scenario_file, kind: str, make: Callable[[Any], Any]) -> Any:
    """A reach toward (0.3, 0.6) whose controller type ``kind`` is ``make(target)``."""

    def build(params: dict[str, Any], skeleton: Skeleton, task: Any) -> Controller:
        return make(task.require_target())

    reg = registry_with(ControllerSpec(kind, build))
    path = scenario_file(
        f"{kind}.toml",
        {"type": "gui_reach", "target": {"pos": [0.3, 0.6], "tolerance": 0.02}},
        {"type": kind},
    )
    return load_scenario(path, registry=reg)


@pytest.fixture
def slow(registry_with, scenario_file):
    clock, gate = FakeClock(), threading.Event()
    made: list[SlowSpring] = []

    def make(target: Any) -> SlowSpring:
        made.append(SlowSpring(target, clock, gate))
        return made[-1]

    return _scenario_of(registry_with, scenario_file, "gui_slow", make), clock, gate, made


def test_a_step_slower_than_the_budget_runs_in_a_worker_and_every_tick_redraws(qtbot, slow):
    scenario, clock, gate, made = slow
    window = SimulatorWindow(scenario, autostart=False, record=False, clock=clock)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    with qtbot.waitActive(window):
        window.activateWindow()
    redraws: list[object] = []
    real_set_scene = window.view.set_scene
    window.view.set_scene = lambda scene: (redraws.append(scene), real_set_scene(scene))[1]

    gate.set()
    window._tick()  # the first tick: wall clock starts
    clock.now += 0.016
    window._tick()  # the first step, in the worker (it may compile: its cost is not counted)
    window.settle()
    assert made[-1].calls == 1 and window.step_cost == 0.0
    window._tick()  # the run's pacing starts now (nothing owed for the wait)
    clock.now += 0.016
    window._tick()  # one step inline; it took 0.461 s of the (fake) wall clock
    assert made[-1].calls == 2
    assert window.step_cost == pytest.approx(STEP_SECONDS) and window.step_cost > STEP_BUDGET

    # From now on a step runs in the worker thread; hold it inside the controller.
    gate.clear()
    clock.now += 0.016
    window._tick()
    assert window.background is not None
    assert made[-1].inside.wait(60)
    before = len(redraws)
    view = window.view
    tip = view.screen_at(window._snapshot.tip).toPoint()  # the state drawn
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=tip)  # grab the tip mid-step
    ticks = 30  # half a second of 60 Hz timer ticks while the step computes
    for i in range(ticks):
        clock.now += 0.016
        qtbot.mouseMove(view, pos=tip + QPoint(2 * i, -i))
        window._tick()
        assert window.background is not None and not window.background.done()
    qtbot.keyClick(view, Qt.Key.Key_F1)
    # Every tick redrew (60 per second of timer ticks, ≥ 30), the drag follows the mouse…
    assert len(redraws) - before >= ticks
    anchor = window.view.scene().drag_anchor
    np.testing.assert_allclose(anchor, view.world_at(tip.x() + 2 * 29, tip.y() - 29), atol=1e-9)
    assert view.help_shown
    assert any(line.startswith("computing a step") for line in view.scene().hud)
    # …and the plant waited for its step: nothing moved, two control calls so far.
    assert made[-1].calls == 2 and window.session.simulation.step_index == 2

    gate.set()
    window.settle()  # what the next tick does once the batch is done
    assert window.session.simulation.step_index == 3
    assert window.session.grip is not None  # the grab made mid-step holds the arm
    # The real-time factor says honestly how slow it is (one 2 ms step per ~0.5 s).
    assert window.pacer.rtf is not None and window.pacer.rtf < 0.01
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=tip)


def test_reset_while_a_slow_step_runs_waits_for_it_and_then_resets(qtbot, slow):
    scenario, clock, gate, _made = slow
    window = SimulatorWindow(scenario, autostart=False, record=False, clock=clock)
    qtbot.addWidget(window)
    gate.set()
    window.start_first_step()  # the first step: in the worker (it may compile)
    window.settle()
    window._tick()
    clock.now += 0.016
    window._tick()
    clock.now += 0.016
    window._tick()  # now stepping in the worker
    assert window.background is not None
    window.background.result()
    window.reset()
    assert window.background is None
    assert window.session.simulation.step_index == 0
    assert window.session.time == 0.0


def test_a_fast_controller_stays_on_the_gui_thread(qtbot, reach_file, registry):
    window = SimulatorWindow(load_scenario(reach_file, registry=registry), autostart=False)
    qtbot.addWidget(window)
    window.start_first_step()  # the first step: in the worker (it may compile)
    window.settle()
    window._tick()
    window.clock = lambda: 1e9  # any later time: the tick owes max_lag of steps
    window._tick()
    assert window.background is None and window.session.simulation.step_index > 0
    assert window.step_cost < STEP_BUDGET


def test_the_hud_gives_a_steps_cost_in_milliseconds_below_a_second() -> None:
    from skelarm_gui.live import _duration_text

    assert _duration_text(0.0131) == "13 ms"  # just over the budget: not "0.01 s"
    assert _duration_text(0.461) == "461 ms"
    assert _duration_text(2.5) == "2.50 s"


class CompilingSpring(Controller):
    """An endpoint spring whose first `control` compiles a numba function (cache off, so
    it really compiles in every test run), then, while ``gate`` is closed, waits: a
    first step that takes as long as the test wants, as a cold-cache compile does. On
    the GUI thread it never waits (the window would hang): it notes the thread."""

    def __init__(self, target: np.ndarray, gate: threading.Event) -> None:
        import numba

        self.target = np.asarray(target, dtype=float)
        self.gate = gate
        self.threads: list[threading.Thread] = []
        self.compiled = threading.Event()
        self.gain = numba.njit(cache=False)(lambda k: 150.0 * k)

    def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
        self.threads.append(threading.current_thread())
        k = self.gain(1.0)  # compiles at the first call
        self.compiled.set()
        if threading.current_thread() is not threading.main_thread():
            assert self.gate.wait(60), "the test never opened the gate"
        force = k * (self.target - skeleton.tip) - 25.0 * skeleton.tip_velocity
        return skeleton.jacobian().T @ force


def test_the_first_step_compiles_in_a_worker_and_the_window_says_so(
    qtbot, registry_with, scenario_file
):
    # Seen with a cold numba cache: skelarm-gui examples/reach.toml with the MPC froze
    # the window for its first step (7 s here, ~50 s on a loaded machine): no redraw,
    # no keys, no word of why.
    clock, gate = FakeClock(), threading.Event()
    made: list[CompilingSpring] = []

    def make(target: Any) -> CompilingSpring:
        made.append(CompilingSpring(target, gate))
        return made[-1]

    scenario = _scenario_of(registry_with, scenario_file, "gui_compiling", make)
    window = SimulatorWindow(scenario, autostart=False, clock=clock)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    redraws: list[object] = []
    real_set_scene = window.view.set_scene
    window.view.set_scene = lambda scene: (redraws.append(scene), real_set_scene(scene))[1]

    window._tick()
    clock.now += 0.016
    window._tick()  # steps are due: the first runs in the worker
    assert made[-1].compiled.wait(60)
    assert made[-1].threads[0] is not threading.main_thread()
    before = len(redraws)
    for _ in range(30):  # half a second of timer ticks while it compiles
        clock.now += 0.016
        window._tick()
    assert len(redraws) - before >= 30  # every tick redrew
    notice = "compiling the gui_compiling controller (first use only)…"
    assert notice in window.status_label.text()
    assert window.view.scene().hud[-1] == notice
    assert window.session.simulation.step_index == 0  # the arm waits for its first step
    qtbot.keyClick(window.view, Qt.Key.Key_F1)  # the keys work
    assert window.view.help_shown
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)  # kept for when it is done
    assert "Backspace resets as soon as it is done" in window.status_label.text()
    assert window.background is not None and not window.background.done()

    gate.set()
    qtbot.waitUntil(window.background.done, timeout=60_000)
    clock.now += 0.016
    window._tick()  # takes the first step, then does the reset it kept
    assert window.background is None and window.session.simulation.step_index == 0
    assert window.status_label.text().endswith("reset — recording")
    for _ in range(3):
        clock.now += 0.016
        window._tick()
    # From then on it runs as any run does: on the GUI thread, a step costing ~0 here.
    assert window.session.simulation.step_index > 0 and window.background is None
    assert made[-1].threads[-1] is threading.main_thread()


RESET_PROBE = """
import os, sys
os.environ["QT_QPA_PLATFORM"] = "offscreen"
from skelarm import ik
from skelarm_gui.app import open_window, prepare_scenario

window = open_window(prepare_scenario(sys.argv[1]), record=False)
before = len(ik._solve_kernel.signatures)
window.reset()
print(before, len(ik._solve_kernel.signatures), window.session.time)
"""


def test_a_reset_of_the_ellipse_compiles_no_ik(tmp_path):
    # Seen with examples/ellipse.toml: the first Backspace froze the window for ~4 s.
    # Its start = "on_path" pose is one IK solve, run interpreted when the scenario
    # was first read (numba not loaded yet) but compiled at the reset, numba being
    # loaded by then. In a process of its own: what this one compiled must not count.
    import subprocess
    import sys
    from pathlib import Path

    ellipse = Path(__file__).resolve().parents[3] / "examples" / "ellipse.toml"
    done = subprocess.run(
        [sys.executable, "-c", RESET_PROBE, str(ellipse)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    before, after, time = done.stdout.split()
    assert (before, after, float(time)) == ("0", "0", 0.0)  # reset, nothing compiled


def test_what_is_done_while_the_first_step_runs_is_said_too(qtbot, slow, tmp_path):
    # Seen under Xvfb (examples/ellipse.toml, a loaded machine): Ctrl+P during the
    # "computing the first step…" wait saved the screenshot, but the status bar went
    # on saying only "computing the first step…": nothing said it was saved, or where.
    scenario, clock, gate, made = slow
    window = SimulatorWindow(scenario, autostart=False, record=False, clock=clock)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    window._tick()
    clock.now += 0.016
    window._tick()  # the first step, in the worker: held inside the controller
    assert made[-1].inside.wait(60)
    written = window.save_screenshot(tmp_path / "shot.png")
    for _ in range(3):  # the ticks of the wait keep saying both
        clock.now += 0.016
        window._tick()
        text = window.status_label.text()
        assert "computing the first step…" in text
        assert f"screenshot saved to {written}" in text
    gate.set()
    qtbot.waitUntil(window.background.done, timeout=60_000)
    window.settle()
