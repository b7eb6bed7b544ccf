"""Interactive runs without widgets: the logic behind the simulator windows.

A window owns a session and calls `LiveSession.step` from a timer; everything that
is not drawing lives here, so it is tested without a screen:

* `TipSpring` — the left-drag spring: F = k (anchor − tip) at the tip while held;
* `Pacer` — how many plant steps of ``dt`` a timer tick owes to keep up with real
  time × speed, and the measured real-time factor;
* `ScenarioSession` — a scenario's controller driving the plant
  (`skelarm.Simulation` with ``record_external_force``), retargeting (keys 1..9),
  status (target, tip, error, reached), recording and export of a `.sklog.npz` whose
  ``extra`` matches `skelarm.run_scenario` (``source_config`` / ``run`` /
  ``provenance``) so it replays, re-runs and exports like a headless log;
* `FreeMotionSession` — the dynamics sandbox: the arm under zero torque.

Retargeting (least surprise: the arm goes to the new target *from where it is now*):
an endpoint controller (`skelarm.Retargetable`) just gets ``set_target``; any other
controller is rebuilt from ``with_active_target(config, i)`` with ``[initial]`` set
to the current state, so a joint tracker plans a fresh reach from the current pose
over the task's duration, its clock starting now. Before the first step the whole
run simply restarts with the new target (and stays exactly re-runnable). A reset
(Backspace) restarts from the scenario's initial state, keeping the chosen target.
"""

from __future__ import annotations

import copy
import importlib.metadata
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import (
    ConfigError,
    Controller,
    Overlay,
    Retargetable,
    Scenario,
    Simulation,
    Skeleton,
    StateLog,
    Target,
    TargetMarker,
    Task,
    active_target_index,
    kinetic_energy,
    multi_target_specs,
    potential_energy,
    scenario_from_config,
    tip_position,
)
from skelarm.recording import ChannelInfo
from skelarm.scenario import resolve_run, run_metadata
from skelarm.task import with_active_target

__all__ = [
    "MAX_RECORDING_TIME",
    "PRODUCER",
    "FreeMotionSession",
    "LiveSession",
    "Pacer",
    "ScenarioSession",
    "Status",
    "TipSpring",
    "ZeroTorque",
    "interactive_run_extra",
    "task_overlay",
    "zero_torque_simulation",
]

FloatArray = NDArray[np.float64]
PRODUCER = "skelarm-gui"
MAX_RECORDING_TIME = 600.0
"""Longest simulator recording (s of simulated time): Record is on by default, and a
window left open must not grow its log without bound."""


class ZeroTorque(Controller):
    """τ = 0: the arm moves only under gravity, friction and the user's tip force."""

    def __init__(self, num_joints: int) -> None:
        self._zeros = np.zeros(num_joints)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """Zero torque on every joint."""
        return self._zeros.copy()


def zero_torque_simulation(
    skeleton: Skeleton,
    *,
    dt: float,
    gravity: ArrayLike,
    friction: ArrayLike,
    enforce_limits: bool,
    producer: str = PRODUCER,
    integrator: str = "semi_implicit_euler",
    limits: str = "clamp",
) -> Simulation:
    """A plant of ``skeleton`` (copied) under `ZeroTorque`, logging the tip force
    ``f_ext``: the dynamics sandbox and the teach recorder's dynamics mode."""
    return Simulation(
        skeleton,
        ZeroTorque(skeleton.num_joints),
        dt=dt,
        gravity=gravity,
        enforce_limits=enforce_limits,
        friction=friction,
        record_external_force=True,
        producer=producer,
        integrator=integrator,
        limits=limits,
    )


class _ShiftedClock(Controller):
    """A controller that was built mid-run: it sees time since ``t0`` (its own t = 0)."""

    def __init__(self, inner: Controller, t0: float) -> None:
        self.inner = inner
        self.t0 = float(t0)

    def reset(self, skeleton: Skeleton) -> None:
        self.inner.reset(skeleton)

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        self.inner.update(t - self.t0, skeleton, dt)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        return self.inner.control(t - self.t0, skeleton)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        return self.inner.log_channels()

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        return self.inner.channel_info()


@attrs.define
class TipSpring:
    """The drag spring: F = ``stiffness`` · (anchor − tip) in N while ``anchor`` is set."""

    stiffness: float = 300.0
    anchor: FloatArray | None = None

    def force(self, tip: ArrayLike) -> FloatArray | None:
        """The tip force (2,) in N, or None when nothing is held."""
        if self.anchor is None:
            return None
        return self.stiffness * (self.anchor - np.asarray(tip, dtype=np.float64))

    def hold(self, point: ArrayLike) -> None:
        """Grab (or move the grip) at ``point`` (m)."""
        self.anchor = np.asarray(point, dtype=np.float64).reshape(2).copy()

    def release(self) -> None:
        """Let go."""
        self.anchor = None


class Pacer:
    """Real-time pacing: `due` turns elapsed wall time into a number of plant steps.

    Owed simulation time accumulates (× ``speed``) and is paid in whole steps of ``dt``;
    at most ``max_lag`` seconds of wall time are owed at once, so a slow controller
    (or a stall) makes the run slower than real time instead of freezing the window.
    `rtf` is the simulated time per wall time over the last ~0.5 s.
    """

    def __init__(self, dt: float, *, speed: float = 1.0, max_lag: float = 0.1) -> None:
        self.dt = float(dt)
        self.speed = float(speed)
        self.max_lag = float(max_lag)
        self._owed = 0.0
        self._window: list[tuple[float, float]] = []  # (wall elapsed, sim advanced)

    def due(self, wall_elapsed: float) -> int:
        """Steps owed after ``wall_elapsed`` more seconds of wall time."""
        self._owed += min(max(wall_elapsed, 0.0), self.max_lag) * self.speed
        steps = int(self._owed / self.dt + 1e-9)
        self._owed -= steps * self.dt
        return steps

    def note(self, wall_elapsed: float, steps: int) -> None:
        """Record that ``steps`` steps ran in ``wall_elapsed`` s of wall time (for `rtf`)."""
        self._window.append((max(wall_elapsed, 0.0), steps * self.dt))
        while len(self._window) > 2 and sum(w for w, _ in self._window[1:]) > 0.5:
            self._window.pop(0)

    def restart(self) -> None:
        """Forget owed time and the RTF history (after a pause or a reset)."""
        self._owed = 0.0
        self._window.clear()

    @property
    def rtf(self) -> float | None:
        """Real-time factor: simulated seconds per wall second (None before any data)."""
        wall = sum(w for w, _ in self._window)
        if wall <= 0:
            return None
        return sum(s for _, s in self._window) / wall


@attrs.frozen(eq=False)
class Status:
    """What the status bar shows.

    Attributes:
        time: simulation time (s).
        tip: tip position (m).
        target_label: the active target's name ("2" for the second of a list) or None.
        goal: the point the error is measured to — the target, or the tip of the
            tracked reference q_ref — or None.
        error: distance tip → goal (m), or None.
        reached: within the target's tolerance (None when the target has none).
    """

    time: float
    tip: FloatArray
    target_label: str | None = None
    goal: FloatArray | None = None
    error: float | None = None
    reached: bool | None = None

    def text(self) -> str:
        """One line: ``t = 1.234 s · target 2 · tip (0.512, 0.301) m · error 3.1 mm ✓``."""
        parts = [f"t = {self.time:.3f} s"]
        if self.target_label is not None:
            parts.append(f"target {self.target_label}")
        parts.append(f"tip ({self.tip[0]:.3f}, {self.tip[1]:.3f}) m")
        if self.error is not None:
            mark = {True: " ✓ reached", False: "", None: ""}[self.reached]
            parts.append(f"error {self.error * 1000:.1f} mm{mark}")
        return "  ·  ".join(parts)


def task_overlay(scenario: Scenario, task: Task | None = None) -> Overlay:
    """The task type's overlay for ``task`` (default the scenario's) on the scenario's arm;
    a plain target ring when the task type draws nothing itself."""
    task = task if task is not None else scenario.task
    if task is None:
        return Overlay()
    spec = scenario.registry.task_type(task.type)
    if spec.overlay is not None:
        return spec.overlay(task, scenario.skeleton.clone())
    t = task.target_spec
    if t is not None:
        return Overlay(targets=[TargetMarker(tuple(t.pos), t.tolerance, t.color, t.label)])
    return Overlay()


def interactive_run_extra(
    scenario: Scenario,
    *,
    frames: int,
    started_at: str,
    interactive: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``extra`` of a GUI recording of ``frames`` frames: what `skelarm.run_scenario`
    records (the kernel's `run_metadata`), plus ``run.interactive`` describing what the
    user did (tip force, retargets).

    The recorded frames 0..N−1 are exactly those of a headless run of duration
    (N−1)·dt (its last frame is the loop's final frame), so ``rerun_log`` reproduces
    the recording: the logged tip force ``f_ext`` is replayed; target switches are not.
    """
    settings = resolve_run(scenario, duration=max(frames - 1, 0) * scenario.simulator.dt)
    extra = run_metadata(scenario, settings)
    extra["run"]["started_at"] = started_at
    extra["run"]["interactive"] = dict(interactive)
    extra["provenance"]["gui"] = {"skelarm-gui": _gui_version()}
    return extra


def _gui_version() -> str:
    try:
        return importlib.metadata.version("skelarm-gui")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


class LiveSession:
    """A plant advanced step by step with the drag spring at the tip.

    ``simulation`` is the live `skelarm.Simulation`; ``last_frame`` the most recent
    recorded frame (for live plots); ``trail`` the recent tip positions.
    """

    trail_length = 90

    def __init__(self, stiffness: float = 300.0) -> None:
        self.spring = TipSpring(stiffness)
        self.simulation: Simulation
        self.last_frame: dict[str, FloatArray] = {}
        self.trail: list[FloatArray] = []
        self.recording = False
        self.force_applied = False

    @property
    def skeleton(self) -> Skeleton:
        """The live plant state."""
        return self.simulation.skeleton

    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return self.simulation.time

    @property
    def tip_force(self) -> FloatArray | None:
        """The spring force the next step applies (N), or None."""
        return self.spring.force(self.skeleton.tip)

    def reset(self) -> None:
        """Back to the initial state at t = 0 (each kind of session defines it)."""
        raise NotImplementedError

    def step(self, count: int = 1) -> None:
        """Advance ``count`` plant steps, the spring force recomputed every step."""
        sim = self.simulation
        for _ in range(count):
            force = self.spring.force(sim.skeleton.tip)
            if force is not None:
                self.force_applied = True
            sim.step(force)
        if count > 0 and len(sim.log):
            self.last_frame = sim.log.frame(-1)
            self.trail.append(sim.skeleton.tip.copy())
            del self.trail[: -self.trail_length]
        if not self.recording and len(sim.log) > 1000:
            # Not recording: keep the log small (the loop always appends frames).
            sim.log = sim.log.truncated(0)

    def channel_info(self, name: str) -> ChannelInfo:
        """Unit, label and columns of a channel of the live log."""
        return self.simulation.log.info(name)

    def live_channels(self) -> dict[str, tuple[FloatArray, ChannelInfo]]:
        """The latest value of every plottable quantity: the logged channels (except
        time) plus ``tip_speed`` (m/s) and, in subclasses, ``tip_error`` (mm)."""
        out: dict[str, tuple[FloatArray, ChannelInfo]] = {}
        for name, value in self.last_frame.items():
            if name != "time":
                out[name] = (np.atleast_1d(value), self.channel_info(name))
        speed = float(np.hypot(*self.skeleton.tip_velocity))
        out["tip_speed"] = (np.array([speed]), ChannelInfo(unit="m/s", label="tip speed"))
        return out


class ScenarioSession(LiveSession):
    """A scenario's controller driving the plant interactively (see the module docstring).

    Args:
        scenario: the loaded scenario (needs ``[task]`` and ``[controller]``).
        record: keep every frame since the last reset for `recorded_log` / `export`.
        stiffness: drag spring stiffness (N/m).
        max_recording_time: the recording stops by itself after this much simulated
            time (s); the frames up to there stay exportable, and `take_notice` says so.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        record: bool = True,
        stiffness: float = 300.0,
        max_recording_time: float = MAX_RECORDING_TIME,
    ) -> None:
        super().__init__(stiffness)
        self.max_recording_time = float(max_recording_time)
        self._notice: str | None = None
        if scenario.task is None or scenario.controller_config is None:
            raise ConfigError("the simulator needs a scenario with [task] and [controller] tables")
        self.base_config = copy.deepcopy(scenario.config)
        self.registry = scenario.registry
        self.source = scenario.source
        self.record_requested = bool(record)
        self._targets = _targets_of(scenario.task)
        self.active_index: int | None = (
            active_target_index(scenario.task) if self._targets is not None else None
        )
        self._start(scenario)

    # -- lifecycle -----------------------------------------------------------------
    def _start(self, scenario: Scenario) -> None:
        self.scenario = scenario  # the scenario the current run started from
        self.task: Task = scenario.task  # checked in __init__
        self.overlay = task_overlay(scenario)
        sim = scenario.simulator
        self.simulation = Simulation(
            scenario.skeleton,
            scenario.take_controller(sim.dt),
            dt=sim.dt,
            gravity=sim.gravity,
            enforce_limits=sim.enforce_limits,
            friction=sim.friction,
            record_external_force=True,
            producer=PRODUCER,
            integrator=sim.integrator,
            limits=sim.limits,
        )
        self.recording = self.record_requested
        self._capped: StateLog | None = None  # a recording stopped at the length limit
        self.started_at = _now()
        self.force_applied = False
        self.retargets: list[list[float]] = []
        self.last_frame = {}
        self.trail = []

    def _scenario_for(self, config: Mapping[str, Any]) -> Scenario:
        return scenario_from_config(config, source=self.source, registry=self.registry)

    def reset(self) -> None:
        """Back to the scenario's initial state at t = 0 (keeping the chosen target);
        a new recording starts when Record is on."""
        config = self.base_config
        if self.active_index is not None:
            config = with_active_target(config, self.active_index)
        self.spring.release()
        self._start(self._scenario_for(config))

    def set_recording(self, on: bool) -> str:
        """Turn recording on or off; returns a message for the status bar.

        Off drops what was recorded. On takes effect now at t = 0, otherwise at the
        next reset: a recording always starts at the initial state, or it could not
        be re-run.
        """
        self.record_requested = bool(on)
        if not on:
            self.recording = False
            self._capped = None
            self.simulation.log = self.simulation.log.truncated(0)
            return "recording off"
        if self.simulation.step_index == 0:
            self.recording = True
            return "recording"
        return "recording starts at the next reset (Backspace)"

    @property
    def has_recording(self) -> bool:
        """Whether there is something to export (a recording running, or one stopped at
        the length limit)."""
        return self._capped is not None or (self.recording and len(self.simulation.log) > 0)

    def step(self, count: int = 1) -> None:
        """As `LiveSession.step`; a recording reaching ``max_recording_time`` stops there
        (its frames are kept for export) and leaves a notice for `take_notice`."""
        super().step(count)
        sim = self.simulation
        limit = round(self.max_recording_time / sim.dt) + 1  # frames of t = 0 … limit
        if self.recording and len(sim.log) > limit:
            self._capped = sim.log.truncated(limit)
            self.recording = False
            sim.log = sim.log.truncated(0)
            minutes = self.max_recording_time / 60.0
            self._notice = (
                f"recording stopped at its {minutes:g} min limit — Export… saves it, "
                "Backspace starts a new one"
            )

    def take_notice(self) -> str | None:
        """A message for the status bar since the last call (e.g. the recording stopped
        at its length limit), or None."""
        notice, self._notice = self._notice, None
        return notice

    # -- targets -------------------------------------------------------------------
    @property
    def targets(self) -> list[Target] | None:
        """The targets of a multi-target task (None for other tasks)."""
        return self._targets

    def retarget(self, index: int) -> bool:
        """Make target ``index`` (0-based) active; False when there is no such target."""
        if self._targets is None or not 0 <= index < len(self._targets):
            return False
        config = with_active_target(self.base_config, index)
        self.active_index = index
        sim = self.simulation
        if sim.step_index == 0:
            self._start(self._scenario_for(config))  # nothing ran yet: a clean new run
            return True
        controller = sim.controller
        inner = controller.inner if isinstance(controller, _ShiftedClock) else controller
        if isinstance(inner, Retargetable):
            inner.set_target(self._targets[index].pos.copy())
            scenario = self._scenario_for(config)
        else:
            here = sim.skeleton
            config = copy.deepcopy(config)
            config["initial"] = {
                "q": np.rad2deg(here.q).tolist(),
                "dq": np.rad2deg(here.dq).tolist(),
            }
            scenario = self._scenario_for(config)
            fresh = scenario.take_controller(sim.dt)
            fresh.reset(here)
            sim.controller = _ShiftedClock(fresh, sim.time)
        assert scenario.task is not None
        self.task = scenario.task
        self.overlay = task_overlay(scenario)
        self.retargets.append([sim.time, float(index)])
        return True

    # -- readouts ------------------------------------------------------------------
    def status(self) -> Status:
        """Time, tip, active target, error to the goal and whether it is reached."""
        tip = self.skeleton.tip.copy()
        target = self._active_target()
        label = None
        goal: FloatArray | None = None
        tolerance = None
        if target is not None:
            goal, tolerance = target.pos, target.tolerance
            label = target.label or (
                str(self.active_index + 1) if self.active_index is not None else None
            )
        elif "q_ref" in self.last_frame:
            # A tracker: measure to the tip of the reference it is following now.
            goal = tip_position(self.skeleton.model, self.last_frame["q_ref"])
        error = None if goal is None else float(np.hypot(*(tip - goal)))
        reached = None if tolerance is None or error is None else error <= tolerance
        return Status(self.time, tip, label, goal, error, reached)

    def _active_target(self) -> Target | None:
        if self._targets is not None and self.active_index is not None:
            return self._targets[self.active_index]
        return self.task.target_spec

    def live_channels(self) -> dict[str, tuple[FloatArray, ChannelInfo]]:
        """As `LiveSession.live_channels`, plus ``tip_error`` (mm) to the current goal.

        Its own name, so a controller's ``error`` channel (e.g. a joint tracker's, in
        rad) stays plottable next to it."""
        out = super().live_channels()
        error = self.status().error
        if error is not None:
            out["tip_error"] = (
                np.array([error * 1000.0]),
                ChannelInfo(unit="mm", label="tip error"),
            )
        return out

    # -- recording -----------------------------------------------------------------
    def recorded_log(self) -> StateLog:
        """A copy of the recording since the last reset, with the run-scenario ``extra``.

        Raises ValueError when nothing is recorded.
        """
        log = self._capped if self._capped is not None else self.simulation.log
        if not self.has_recording:
            raise ValueError("nothing recorded yet (Record is off, or the run has not started)")
        copy_ = log.truncated(len(log))
        end = float(copy_.time[-1])
        # Only what happened within the recording (it may have stopped at its limit).
        retargets = [list(r) for r in self.retargets if r[0] <= end]
        forced = bool(np.any(copy_["f_ext"] != 0.0)) if "f_ext" in copy_.channels else False
        interactive = {
            "tip_force_applied": forced or (self._capped is None and self.force_applied),
            "retargets": retargets,
            # rerun_log replays the logged f_ext channel, so a drag re-runs exactly;
            # only target switches are not part of the config.
            "reproducible": not retargets,
            "note": (
                "recorded in the skelarm-gui simulator; the user's tip force is the f_ext "
                "channel, which a re-run replays, so the run re-runs bit for bit unless "
                "the target was switched mid-run (retargets are not part of the config)"
            ),
        }
        copy_.extra = interactive_run_extra(
            self.scenario, frames=len(log), started_at=self.started_at, interactive=interactive
        )
        return copy_

    def export(self, path: str | Path) -> Path:
        """Save the recording as a ``.sklog.npz`` (atomic); returns the path written."""
        return self.recorded_log().save(path)


def _targets_of(task: Task | None) -> list[Target] | None:
    """The target list of a multi-target task (``targets`` key), else None."""
    if task is None or "targets" not in task.params:
        return None
    try:
        return multi_target_specs(task)
    except ConfigError:
        return None


class FreeMotionSession(LiveSession):
    """The dynamics sandbox: zero torque, gravity and friction from the robot file
    (friction settable live), the drag spring, energy readouts. Nothing is recorded."""

    def __init__(
        self,
        skeleton: Skeleton,
        *,
        gravity: ArrayLike = (0.0, 0.0),
        friction: ArrayLike = 0.0,
        enforce_limits: bool = True,
        dt: float = 0.002,
        stiffness: float = 300.0,
        integrator: str = "semi_implicit_euler",
        limits: str = "clamp",
    ) -> None:
        super().__init__(stiffness)
        self.initial = skeleton.clone()
        self.gravity = np.array(gravity, dtype=np.float64).reshape(2)
        self.enforce_limits = enforce_limits
        self.integrator = integrator
        self.limits = limits
        self.dt = float(dt)
        self._friction: ArrayLike = friction
        self.reset()

    def reset(self) -> None:
        """Back to the initial pose, at rest, t = 0."""
        self.spring.release()
        self.simulation = zero_torque_simulation(
            self.initial,
            dt=self.dt,
            gravity=self.gravity,
            friction=self._friction,
            enforce_limits=self.enforce_limits,
            integrator=self.integrator,
            limits=self.limits,
        )
        self.last_frame = {}
        self.trail = []

    @property
    def friction(self) -> FloatArray:
        """Viscous joint friction (N·m·s/rad), per joint."""
        return self.simulation.friction

    def set_friction(self, value: ArrayLike) -> None:
        """Change the viscous joint friction now (scalar or per joint), keeping the state."""
        n = self.initial.num_joints
        array = np.asarray(value, dtype=np.float64)
        self._friction = value
        self.simulation.friction = (
            np.full(n, float(array)) if array.ndim == 0 else array.reshape(n).copy()
        )

    def energies(self) -> tuple[float, float]:
        """(kinetic, potential) energy in J of the current state (potential relative to
        the COMs at the origin; zero without gravity)."""
        sk = self.skeleton
        ke = float(kinetic_energy(sk.model, sk.q, sk.dq))
        pe = float(potential_energy(sk.model, sk.q, self.gravity))
        return ke, pe
