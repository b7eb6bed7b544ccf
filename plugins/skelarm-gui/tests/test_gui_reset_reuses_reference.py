"""A reset (Backspace) and a loop of a periodic task must not stall the GUI thread by
building the task's joint reference again (0.2–0.8 s on examples/ellipse.toml): the
reference the run was built with is reused when nothing it depends on changed, and a
reference that must be built is built in the worker thread, the keys pressed
meanwhile kept. Checked by who calls the reference builder, and on which thread."""

from __future__ import annotations

import copy
import threading
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from PySide6.QtCore import Qt

import skelarm
from skelarm import Registry, Skeleton, Task, compare_logs, load_scenario, rerun_log
from skelarm_gui.live import JOB_NOTICE_AFTER
from skelarm_gui.references import MemoBuilder
from skelarm_gui.session import ScenarioSession
from skelarm_gui.simulator import SimulatorWindow

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


class Builds:
    """A reference builder that notes the thread of every call; while ``gate`` is
    closed a call on a worker thread waits in it (a long build), and one on the GUI
    thread fails at once (the GUI thread must never build then)."""

    def __init__(self, builder: Any) -> None:
        self.builder = builder
        self.threads: list[threading.Thread] = []
        self.gate = threading.Event()
        self.gate.set()
        self.inside = threading.Event()

    def __call__(self, task: Task, skeleton: Skeleton, dt: float) -> Any:
        here = threading.current_thread()
        self.threads.append(here)
        if not self.gate.is_set():
            assert here is not threading.main_thread(), "a reference built on the GUI thread"
            self.inside.set()
            assert self.gate.wait(60), "the test never opened the gate"
        return self.builder(task, skeleton, dt)

    @property
    def on_gui_thread(self) -> int:
        return sum(t is threading.main_thread() for t in self.threads)


class FakeClock:
    """A wall clock that moves only when told to (s)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _counted(base: Registry, *names: str) -> tuple[Registry, Builds]:
    """``base`` with the reference builder of the task types ``names`` one `Builds`."""
    builds = Builds(base.reference_builder(names[0]))
    reg = copy.copy(base)
    reg.reference_builders = {**base.reference_builders, **dict.fromkeys(names, builds)}
    return reg, builds


@pytest.fixture
def counted(registry):
    """The test plugin's registry, its multi-target task's reference builder a `Builds`."""
    reg, builds = _counted(registry, "gui_multi")
    with skelarm.use_registry(reg):
        yield reg, builds


def _open(qtbot: Any, scenario: Any, **kwargs: Any) -> SimulatorWindow:
    window = SimulatorWindow(scenario, autostart=False, **kwargs)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    window.start_first_step()  # in the worker, as the timer's first tick does
    window.settle()
    return window


def test_backspace_reuses_the_reference_and_runs_the_same_run_again(qtbot, counted, multi_pd_file):
    reg, builds = counted
    window = _open(qtbot, load_scenario(multi_pd_file, registry=reg), record=False)
    window.set_running(False)
    built = len(builds.threads)
    window.advance(149)  # 150 steps with the first
    q_first = window.session.skeleton.q.copy()
    for _ in range(3):
        qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
        # Done at once, on the GUI thread, without building the reference again.
        assert window.background is None and window.session.simulation.step_index == 0
        assert len(builds.threads) == built
        window.advance(150)
        assert np.array_equal(window.session.skeleton.q, q_first)
    # The reused reference is the one a rebuild gives: a session built anew runs the same.
    fresh = ScenarioSession(load_scenario(multi_pd_file, registry=reg), record=False)
    fresh.step(150)
    assert np.array_equal(fresh.skeleton.q, q_first)


def test_a_reset_that_must_build_builds_in_the_worker_and_keeps_the_keys(
    qtbot, counted, multi_pd_file
):
    reg, builds = counted
    clock = FakeClock()
    window = _open(qtbot, load_scenario(multi_pd_file, registry=reg), clock=clock, record=False)
    window.set_running(False)
    window.advance(50)
    window.retarget(1)  # mid-run: planned from the motion in progress (in the worker)
    window.advance(50)
    on_gui = builds.on_gui_thread
    builds.gate.clear()  # from here a build takes as long as the test wants
    # Target 2's reference from the initial state was never built: built in the worker.
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert window.rebuilding
    assert builds.inside.wait(60)
    assert builds.threads[-1] is not threading.main_thread()
    clock.now += JOB_NOTICE_AFTER
    window._tick()  # the window goes on drawing and says what it waits for
    notice = "resetting: building the task's reference…"
    assert window.view.scene().hud[-1] == notice
    assert notice in window.status_label.text()
    assert window.session.simulation.step_index == 101  # the arm is held meanwhile
    qtbot.keyClick(window.view, Qt.Key.Key_3)  # kept for when it is done
    assert "key 3 switches as soon as it is done" in window.status_label.text()
    qtbot.keyClick(window.view, Qt.Key.Key_Space)  # not the run's state: at once
    assert window.running

    builds.gate.set()
    qtbot.waitUntil(window.background.done, timeout=60_000)
    window._tick()  # the reset is taken, then key 3: a new start toward target 3…
    qtbot.waitUntil(lambda: window.background is None or window.background.done(), timeout=60_000)
    window._tick()  # …built in the worker too (its reference is new)
    assert window.background is None
    session = window.session
    assert session.active_index == 2 and session.simulation.step_index == 0
    assert window.target_box.currentText() == "target 3"
    assert builds.on_gui_thread == on_gui  # nothing built on the GUI thread since
    # Back to target 2 and reset: both built before, so both at once now.
    qtbot.keyClick(window.view, Qt.Key.Key_2)
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert window.background is None and session.active_index == 1


def _counted_installed() -> tuple[Registry, Builds]:
    return _counted(Registry.from_entry_points(), "periodic_curve")


def test_a_loop_of_the_ellipse_reuses_its_reference(qtbot):
    reg, builds = _counted_installed()
    with skelarm.use_registry(reg):
        window = _open(qtbot, load_scenario(EXAMPLES / "ellipse.toml", registry=reg))
        window.loop_box.setChecked(True)
        built = len(builds.threads)
        end = window.session.task_end
        steps = round(end / window.session.simulation.dt)
        window.advance(steps + 50, hold_builds=True)  # as the timer's ticks step
        assert window.session.task_started == pytest.approx(end)  # it looped…
        assert len(builds.threads) == built  # …on the reference it had
        assert window.background is None


def test_a_loop_whose_reference_is_gone_builds_it_in_the_worker_and_reruns_bit_for_bit(
    qtbot, tmp_path
):
    reg, builds = _counted_installed()
    with skelarm.use_registry(reg):
        window = _open(qtbot, load_scenario(EXAMPLES / "ellipse.toml", registry=reg))
        window.loop_box.setChecked(True)
        for memo in window.session.registry.reference_builders.values():
            if isinstance(memo, MemoBuilder):
                memo.kept.clear()  # as if it had been dropped
        builds.gate.clear()
        end = window.session.task_end
        steps = round(end / window.session.simulation.dt)
        window.advance(steps + 50, hold_builds=True)
        # The steps stopped at the loop's end; its restart is built in the worker.
        assert window.session.simulation.step_index == steps
        assert window.rebuilding and builds.inside.wait(60)
        assert builds.threads[-1] is not threading.main_thread()
        builds.gate.set()
        window.settle()
        assert window.session.task_started == pytest.approx(end)
        window.advance(50, hold_builds=True)
        log = window.session.recorded_log()
    restarts = [r for r in log.extra["run"]["interactive"]["retargets"] if r.get("restart")]
    assert [r["step"] for r in restarts] == [steps]
    assert compare_logs(log, rerun_log(log, registry=Registry.from_entry_points())) == []


def test_a_switch_mid_run_builds_the_new_plan_in_the_worker_and_reruns_bit_for_bit(
    qtbot, counted, multi_pd_file
):
    reg, builds = counted
    clock = FakeClock()
    window = _open(qtbot, load_scenario(multi_pd_file, registry=reg), clock=clock)
    window.set_running(False)
    window.advance(99)  # 100 steps with the first: the arm is moving
    on_gui = builds.on_gui_thread
    builds.gate.clear()
    # The joint tracker is rebuilt from the motion in progress: a new reference, so it is
    # planned in the worker and the window goes on drawing and taking keys meanwhile.
    qtbot.keyClick(window.view, Qt.Key.Key_2)
    assert window.rebuilding
    assert builds.inside.wait(60)
    assert builds.threads[-1] is not threading.main_thread()
    clock.now += JOB_NOTICE_AFTER
    window._tick()
    notice = "switching to target 2: building its reference…"
    assert window.view.scene().hud[-1] == notice
    assert notice in window.status_label.text()
    assert window.session.simulation.step_index == 100  # held at the key press
    qtbot.keyClick(window.view, Qt.Key.Key_Space)  # not the run's state: at once
    assert window.running
    window.set_running(False)
    builds.gate.set()
    window.settle()
    session = window.session
    assert session.active_index == 1 and window.target_box.currentIndex() == 1
    assert session.retargets == [{"step": 100, "time": pytest.approx(0.2), "target": 1}]
    assert builds.on_gui_thread == on_gui  # nothing built on the GUI thread
    window.advance(200)
    log = session.recorded_log()
    assert compare_logs(log, rerun_log(log, registry=reg)) == []


@pytest.mark.parametrize("how", ["the window's own", "skelarm-gui's"])
def test_f5_after_an_edit_builds_in_the_worker_and_an_unchanged_file_reuses_it(
    qtbot, counted, multi_pd_file, how
):
    from skelarm_gui.app import scenario_reloader

    reg, builds = counted
    clock = FakeClock()
    reloader = scenario_reloader(multi_pd_file, reg) if how == "skelarm-gui's" else None
    window = _open(
        qtbot,
        load_scenario(multi_pd_file, registry=reg),
        clock=clock,
        record=False,
        reloader=reloader,
    )
    window.set_running(False)
    window.advance(50)
    before = window.session
    # F5 without an edit: the same task, its reference kept, so done at once.
    built = len(builds.threads)
    qtbot.keyClick(window.view, Qt.Key.Key_F5)
    assert window.background is None and window.session is not before
    assert window.message == "reloaded" and len(builds.threads) == built
    window.start_first_step()
    window.settle()
    window.advance(50)
    # The user edits the file (target A moves): its reference is new, built in the worker.
    config = tomllib.loads(multi_pd_file.read_text(encoding="utf-8"))
    config["task"]["targets"][0]["pos"] = [0.45, 0.35]
    multi_pd_file.write_text(tomli_w.dumps(config), encoding="utf-8")
    running = window.session
    on_gui = builds.on_gui_thread
    builds.gate.clear()
    qtbot.keyClick(window.view, Qt.Key.Key_F5)
    assert window.rebuilding
    assert builds.inside.wait(60)
    assert builds.threads[-1] is not threading.main_thread()
    clock.now += JOB_NOTICE_AFTER
    window._tick()
    notice = "reloading: building the task's reference…"
    assert window.view.scene().hud[-1] == notice
    assert notice in window.status_label.text()
    assert window.session is running and running.simulation.step_index == 51  # held
    builds.gate.set()
    window.settle()
    assert window.session is not running and window.message == "reloaded"
    assert window.session.targets[0].pos.tolist() == [0.45, 0.35]
    assert builds.on_gui_thread == on_gui
    # Its first step needs no other build: the reference is kept for its resets.
    built = len(builds.threads)
    window.start_first_step()
    window.settle()
    qtbot.keyClick(window.view, Qt.Key.Key_Backspace)
    assert window.background is None and len(builds.threads) == built
