"""Issue 15 item 4: a controller slower than a timer tick (an MPC with horizon 80 takes
~0.46 s a step) must not freeze the window. Measured without the wall clock: a fake
clock makes each control call "take" 0.461 s, and a gate holds the step in the
controller for as long as the test wants; every timer tick in that time must redraw
and the mouse and keys must still work."""

from __future__ import annotations

import threading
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


@pytest.fixture
def slow(registry_with, scenario_file):
    clock, gate = FakeClock(), threading.Event()
    made: list[SlowSpring] = []

    def build(params: dict[str, Any], skeleton: Skeleton, task: Any) -> Controller:
        made.append(SlowSpring(task.require_target(), clock, gate))
        return made[-1]

    reg = registry_with(ControllerSpec("gui_slow", build))
    path = scenario_file(
        "slow.toml",
        {"type": "gui_reach", "target": {"pos": [0.3, 0.6], "tolerance": 0.02}},
        {"type": "gui_slow"},
    )
    return load_scenario(path, registry=reg), clock, gate, made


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
    window._tick()  # one step inline; it took 0.461 s of the (fake) wall clock
    assert made[-1].calls == 1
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
    # …and the plant waited for its step: nothing moved, one control call so far.
    assert made[-1].calls == 1 and window.session.simulation.step_index == 1

    gate.set()
    window.settle()  # what the next tick does once the batch is done
    assert window.session.simulation.step_index == 2
    assert window.session.grip is not None  # the grab made mid-step holds the arm
    # The real-time factor says honestly how slow it is (one 2 ms step per ~0.5 s).
    assert window.pacer.rtf is not None and window.pacer.rtf < 0.01
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=tip)


def test_reset_while_a_slow_step_runs_waits_for_it_and_then_resets(qtbot, slow):
    scenario, clock, gate, _made = slow
    window = SimulatorWindow(scenario, autostart=False, record=False, clock=clock)
    qtbot.addWidget(window)
    gate.set()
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
