"""Interactive runs without widgets: the logic behind the simulator windows.

A window owns a session and calls `LiveSession.step` from a timer; everything that
is not drawing lives here, so it is tested without a screen:

* `pick` / `Grip` — a left press grabs the arm only within a few pixels of a link (the
  point nearest the mouse, the tip first); `TipSpring` — the drag spring F = k
  (anchor − point) on the grabbed point while held (`LiveSession`);
* `Pacer` — how many plant steps of ``dt`` a timer tick owes to keep up with real
  time × speed, and the measured real-time factor;
* `ScenarioSession` — a scenario's controller driving the plant
  (`skelarm.Simulation` with ``record_external_force``), retargeting (keys 1..9),
  status (target, tip, error, reached), recording and export of a `.sklog.npz` whose
  ``extra`` matches `skelarm.run_scenario` (``source_config`` / ``run`` /
  ``provenance``) so it replays, re-runs and exports like a headless log;
* `FreeMotionSession` — the dynamics sandbox: the arm under zero torque.

Retargeting (least surprise: the arm goes to the new target *from the motion it is in*)
is `skelarm.interactive.retarget`: an endpoint controller just gets ``set_target``;
any other controller is rebuilt from the current state, its plan starting with the
tip's current velocity and acceleration, its clock starting now. The switch is
logged (step, target) and `skelarm.rerun_log` replays it, so a recording with
retargets re-runs bit for bit. Before the first step the whole run simply restarts
with the new target. A reset (Backspace) restarts from the scenario's initial state,
keeping the chosen target.

A reset, a loop of a periodic task and a new start toward another target reuse what
they built before when nothing it depends on changed (`skelarm_gui.references`): the
scenario parsed from the same config, and the same joint reference (a reset of the
ellipse example rebuilt its reference every time, ~0.2 s). Only what is new is built,
and the window builds that in its worker thread.
"""

from __future__ import annotations

import copy
import importlib.metadata
import os
import time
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
    Scenario,
    Simulation,
    SimulationError,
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
from skelarm.interactive import ShiftedClock, point_force_torque, restart, retarget
from skelarm.kinematics import jacobian
from skelarm.recording import ChannelInfo
from skelarm.referencekey import fingerprint
from skelarm.scenario import resolve_run, run_metadata
from skelarm.simulate import ControllerError
from skelarm.task import with_active_target
from skelarm_gui.references import KEPT, MemoBuilder, NeedsBuild, memo_registry

__all__ = [
    "ABSURD_JOINT_SPEED",
    "MAX_RECORDING_TIME",
    "PRODUCER",
    "RECOVERY_KEEP",
    "SEPARATOR",
    "FreeMotionSession",
    "Grip",
    "LiveSession",
    "Pacer",
    "RunStopped",
    "ScenarioSession",
    "Status",
    "TipSpring",
    "ZeroTorque",
    "fixed",
    "interactive_run_extra",
    "recovery_dir",
    "save_for_recovery",
    "task_overlay",
    "zero_torque_simulation",
]

FloatArray = NDArray[np.float64]
SEPARATOR = "  ·  "
"""Between the parts of every status line (time, target, tip, error, ● REC, the
notice): one separator, so the bar reads evenly (``● REC`` had a narrower one)."""
PRODUCER = "skelarm-gui"
MAX_RECORDING_TIME = 600.0
"""Longest simulator recording (s of simulated time): Record is on by default, and a
window left open must not grow its log without bound."""


_TIP_SPEED = ChannelInfo(unit="m/s", label="tip speed")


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
        record_external_torque=True,
        producer=producer,
        integrator=integrator,
        limits=limits,
    )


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


@attrs.frozen
class Grip:
    """Where the user holds the arm: ``distance`` (m) along link ``link`` (0-based)
    from its joint. The last link's far end is the tip."""

    link: int
    distance: float

    def point(self, skeleton: Skeleton) -> FloatArray:
        """The grabbed point's world position (m) at the skeleton's pose."""
        joints = skeleton.joint_positions
        angle = float(np.sum(skeleton.q[: self.link + 1]))
        return joints[self.link] + self.distance * np.array([np.cos(angle), np.sin(angle)])

    def is_tip(self, skeleton: Skeleton) -> bool:
        """Whether this is the tip (pushed through the kernel's tip force ``f_ext``)."""
        n = skeleton.num_joints
        return self.link == n - 1 and self.distance >= float(skeleton.model.lengths[-1])


def pick(skeleton: Skeleton, point: ArrayLike, radius: float) -> Grip | None:
    """The point of the arm within ``radius`` (m) of ``point``: the tip when it is within
    reach, else the nearest point of a moving link; None when nothing is that close
    (a click for focus, or on the fixed base, grabs nothing)."""
    p = np.asarray(point, dtype=np.float64).reshape(2)
    n = skeleton.num_joints
    tip = skeleton.tip
    lengths = skeleton.model.lengths
    if np.hypot(*(p - tip)) <= radius:
        return Grip(n - 1, float(lengths[-1]))
    joints = skeleton.joint_positions
    ends = np.vstack([joints[1:], tip[None, :]])
    best: tuple[float, Grip] | None = None
    for i in range(n):
        a, b = joints[i], ends[i]
        seg = b - a
        length = float(lengths[i])
        s = 0.0 if length <= 0 else float(np.clip(np.dot(p - a, seg) / length**2, 0.0, 1.0))
        gap = float(np.hypot(*(p - (a + s * seg))))
        if gap <= radius and (best is None or gap < best[0]):
            best = (gap, Grip(i, s * length))
    return None if best is None else best[1]


class RunStopped(Exception):
    """The live run cannot go on (a plugin raised, or the state left any physical range);
    the message says why, for the status bar."""


ABSURD_JOINT_SPEED = 500.0
"""rad/s (≈ 80 revolutions per second): a joint faster than this means the run has
left any physically sensible range (a diverging law or plant), so the window pauses."""


class Pacer:
    """Real-time pacing: `due` turns elapsed wall time into a number of plant steps.

    Owed simulation time accumulates (× ``speed``) and is paid in whole steps of ``dt``;
    at most ``max_lag`` seconds of wall time are owed at once. A tick runs the steps
    owed only while its wall-time budget lasts (`LiveWindow`); steps it could not run
    are dropped, so a slow controller makes the run slower than real time (and
    `rtf` says so) instead of freezing the window.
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
    """What the status bar shows: the last frame the run computed (the one a recording
    ends with, and that a run's ``final_tip_error`` metric is measured at).

    Attributes:
        time: the frame's simulation time (s).
        tip: the frame's tip position (m).
        target_label: the active target's name ("2" for the second of a list) or None.
        goal: the point the error is measured to — the target, or the tip of the
            tracked reference q_ref at the frame — or None.
        error: distance tip → goal (m), or None.
        reached: within the target's tolerance (None when the target has none).
        to: what ``goal`` is: "" for a target, "the reference" for a tracker's q_ref,
            "the held reference" for it after the task's end (a tracker holds its
            last sample, while the task's own path, which the tracking metrics measure
            to, goes on).
    """

    time: float
    tip: FloatArray
    target_label: str | None = None
    goal: FloatArray | None = None
    error: float | None = None
    reached: bool | None = None
    to: str = ""

    def error_text(self, width: int = 0) -> str | None:
        """``error 3.1 mm`` (`width`: the number's), plus what it is measured to and ✓
        when reached; None without a goal."""
        if self.error is None:
            return None
        text = f"error {self.error * 1000:{width}.1f} mm"
        if self.to:
            text += f" to {self.to}"
        return text + (" ✓ reached" if self.reached else "")

    def text(self) -> str:
        """One line: ``t = 1.234 s · target 2 · tip (0.512, 0.301) m · error 3.1 mm ✓``."""
        parts = [f"t = {self.time:.3f} s"]
        if self.target_label is not None:
            parts.append(f"target {self.target_label}")
        parts.append(f"tip ({fixed(self.tip[0])}, {fixed(self.tip[1])}) m")
        error = self.error_text()
        if error is not None:
            parts.append(error)
        return SEPARATOR.join(parts)


def fixed(value: float, decimals: int = 3, *, sign: bool = False) -> str:
    """``value`` with ``decimals`` decimals (a ``+`` before the positive ones with
    ``sign``), and never "-0.000": a value that rounds to zero reads as zero (a tip at
    y = −1e-17 read "(−0.200, −0.000) m"; zero gravity gives a potential energy of −0)."""
    rounded = round(float(value), decimals) + 0.0  # -0.0 + 0.0 is 0.0
    return f"{rounded:{'+' if sign else ''}.{decimals}f}"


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
    the recording: the logged pushes (``f_ext``, ``tau_ext``) and target switches
    (``run.interactive.retargets``) are replayed (`skelarm.interactive.replay_log`).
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
    """A plant advanced step by step, with the drag spring on the point the user grabbed.

    ``simulation`` is the live `skelarm.Simulation`; ``last_frame`` the most recent
    recorded frame (for live plots); ``trail`` the recent tip positions; ``grip`` the
    held point of the arm (`Grip`) or None. The spring force F = k (anchor − point)
    acts at the tip through the kernel's tip force (``f_ext``), on any other point of a
    link as its joint torque Jₚᵀ F (``tau_ext``, `skelarm.interactive.point_force_torque`);
    both are logged, so a re-run replays the pushes exactly.
    """

    trail_length = 90

    def __init__(self, stiffness: float = 300.0) -> None:
        self.spring = TipSpring(stiffness)
        self.grip: Grip | None = None
        self.simulation: Simulation
        self.last_frame: dict[str, FloatArray] = {}
        self.batch: dict[str, FloatArray] = {}  # every frame the last `step` recorded
        self.trail: list[FloatArray] = []
        self.recording = False
        self.force_applied = False
        self.last_steps = 0  # the steps the last `step` did (also when it raised)

    @property
    def skeleton(self) -> Skeleton:
        """The live plant state."""
        return self.simulation.skeleton

    @property
    def time(self) -> float:
        """Simulation time (s)."""
        return self.simulation.time

    # -- the drag spring -------------------------------------------------------------
    def grab(self, point: ArrayLike, radius: float, *, on: Skeleton | None = None) -> bool:
        """Hold the arm at the point within ``radius`` (m) of ``point`` (`pick`); False
        (and nothing held) when the arm is not that close. The spring starts slack.
        ``on``: pick on this copy of the state instead of the live plant (while a worker
        thread is stepping it)."""
        at = self.skeleton if on is None else on
        grip = pick(at, point, radius)
        if grip is None:
            self.release()
            return False
        self.spring.hold(grip.point(at))
        self.grip = grip  # after the anchor: a step in progress sees both or neither
        return True

    def drag(self, point: ArrayLike) -> None:
        """Move the spring's anchor to ``point`` (m) while something is held."""
        if self.grip is not None:
            self.spring.hold(point)

    def release(self) -> None:
        """Let go."""
        self.grip = None
        self.spring.release()

    @property
    def grip_point(self) -> FloatArray | None:
        """Where the held point is now (m), or None."""
        return None if self.grip is None else self.grip.point(self.skeleton)

    @property
    def tip_force(self) -> FloatArray | None:
        """The spring force (N) the next step applies at `grip_point`, or None."""
        point = self.grip_point
        return None if point is None else self.spring.force(point)

    def _push(self) -> tuple[FloatArray | None, FloatArray | None]:
        """(tip force, joint torque) of the spring now; at most one is not None."""
        force = self.tip_force
        if force is None or self.grip is None:
            return None, None
        sk = self.skeleton
        if self.grip.is_tip(sk):
            return force, None
        return None, point_force_torque(sk.model, sk.q, self.grip.link, self.grip.distance, force)

    # -- running -----------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state at t = 0 (each kind of session defines it)."""
        raise NotImplementedError

    def describe_fault(self, exc: Exception) -> str:
        """The status-bar message for an exception a step raised (a plugin's bug)."""
        return f"stopped at t = {self.time:.3f} s: {type(exc).__name__}: {exc}"

    def step(self, count: int = 1, *, until: float | None = None, clock: Any = None) -> int:
        """Advance up to ``count`` plant steps (the spring force recomputed every step);
        with ``until``, stop once ``clock()`` (default `time.perf_counter`) reaches it,
        after at least one step. Returns the steps done.

        Raises `skelarm.SimulationError` when the run diverges and `RunStopped` when a
        plugin raises or a joint spins faster than `ABSURD_JOINT_SPEED`.
        """
        sim = self.simulation
        now = clock or time.perf_counter
        done = 0
        try:
            while done < count:
                f_tip, tau_ext = self._push()
                if f_tip is not None or tau_ext is not None:
                    self.force_applied = True
                sim.step(f_tip, tau_ext)
                done += 1
                self._each_step()
                fastest = float(np.max(np.abs(sim.skeleton.dq)))
                if not fastest <= ABSURD_JOINT_SPEED:
                    joint = int(np.argmax(np.abs(sim.skeleton.dq))) + 1
                    speed = float(np.hypot(*sim.skeleton.tip_velocity))
                    raise RunStopped(
                        f"stopped at t = {self.time:.3f} s: joint {joint} spins at "
                        f"{fastest:.3g} rad/s and the tip moves at {speed:.3g} m/s, beyond "
                        f"any physical range (limit {ABSURD_JOINT_SPEED:g} rad/s) — "
                        "Backspace resets"
                    )
                if until is not None and now() >= until:
                    break
        except ControllerError as exc:  # the kernel caught a plugin's bug: name it
            cause = exc.__cause__ if isinstance(exc.__cause__, Exception) else exc
            raise RunStopped(self.describe_fault(cause)) from exc
        except (SimulationError, RunStopped):
            raise
        except Exception as exc:  # a plugin's bug: stop the run, name the plugin
            raise RunStopped(self.describe_fault(exc)) from exc
        finally:
            self.last_steps = done
            self._after_steps(done)
        return done

    def _each_step(self) -> None:
        """Hook after every plant step (a looping task starts over exactly at its end)."""

    def compiled_subject(self) -> str:
        """What the first step compiles, for the window's "compiling …" notice."""
        return "the plant's dynamics"

    def prime(self) -> None:
        """Before the first step, in the window's worker thread: what the session builds
        ahead so that later resets and loops need not (nothing here)."""

    def warm_up(self) -> None:
        """Call, once, what the window computes from the state besides the steps (the
        readouts, a push on a link), so that the kernels they need are compiled here:
        the window runs this in its worker thread right after the first step."""
        sk = self.skeleton
        n = sk.num_joints
        point_force_torque(sk.model, sk.q, n - 1, 0.5 * float(sk.model.lengths[-1]), np.zeros(2))
        self.live_channels()

    def _after_steps(self, done: int) -> None:
        sim = self.simulation
        self.batch = {}
        if done > 0 and len(sim.log):
            self.last_frame = sim.log.frame(-1)
            # Every frame of the batch (a tick runs ~8 steps), for the live plots: one
            # sample a tick showed a 23 N·m torque peak of 4 ms as 17 N·m, 16 ms late.
            k = min(done, len(sim.log))
            self.batch = {name: np.array(sim.log[name][-k:]) for name in sim.log.channels}
            self.trail.append(sim.skeleton.tip.copy())
            del self.trail[: -self.trail_length]
        if not self.recording and len(sim.log) > 1000:
            # Not recording: keep the log small (the loop always appends frames).
            sim.log = sim.log.truncated(0)

    def channel_info(self, name: str) -> ChannelInfo:
        """Unit, label and columns of a channel of the live log."""
        return self.simulation.log.info(name)

    def live_channels(self) -> dict[str, tuple[FloatArray, ChannelInfo]]:
        """The latest value of every plottable quantity: the last frame of
        `batch_channels` (before the first step: ``tip_speed`` of the initial state)."""
        times, rows = self.batch_channels()
        if len(times):
            return {name: (values[-1], info) for name, (values, info) in rows.items()}
        speed = float(np.hypot(*self.skeleton.tip_velocity))
        return {"tip_speed": (np.array([speed]), _TIP_SPEED)}

    def batch_channels(self) -> tuple[FloatArray, dict[str, tuple[FloatArray, ChannelInfo]]]:
        """Every frame the last `step` recorded: their times (K,) and, by name, the rows
        (K, m) of every plottable quantity — the logged channels (except time) plus
        ``tip_speed`` (m/s) and, in subclasses, ``tip_error`` (mm), each of its frame."""
        frames = self.batch
        if "time" not in frames or "q" not in frames or "dq" not in frames:
            return np.empty(0), {}
        times = frames["time"].reshape(-1)
        out: dict[str, tuple[FloatArray, ChannelInfo]] = {}
        for name, rows in frames.items():
            if name != "time":
                out[name] = (rows.reshape(len(times), -1), self.channel_info(name))
        velocity = np.einsum("kij,kj->ki", jacobian(self.skeleton.model, frames["q"]), frames["dq"])
        out["tip_speed"] = (np.hypot(velocity[:, 0], velocity[:, 1])[:, None], _TIP_SPEED)
        return times, out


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
        # Every reference builder of the session's registry keeps what it built, so a
        # reset or a loop asks for the same reference again and gets it at once.
        self.registry = memo_registry(scenario.registry)
        self._primed = scenario.registry is self.registry  # its first reference is kept
        self._scenarios: dict[Any, Scenario] = {}  # by the config's fingerprint
        self.restart_owed = False  # a loop restart that waits for its reference
        task = scenario.task
        if task is not None and not isinstance(task.reference_builder, MemoBuilder):
            memo = self.registry.reference_builders.get(task.type)
            if isinstance(memo, MemoBuilder) and memo.builder is task.reference_builder:
                task.reference_builder = memo  # its loops then reuse its reference
        self.source = scenario.source
        self.record_requested = bool(record)
        self._targets = _targets_of(scenario.task)
        self.active_index: int | None = (
            active_target_index(scenario.task) if self._targets is not None else None
        )
        self._start(scenario)

    # -- lifecycle -----------------------------------------------------------------
    def _start(self, scenario: Scenario) -> None:
        sim = scenario.simulator
        # First (it may raise NeedsBuild): nothing of the session has changed then.
        controller = scenario.take_controller(sim.dt)
        self.scenario = scenario  # the scenario the current run started from
        assert scenario.task is not None  # checked in __init__
        self.task: Task = scenario.task
        self.overlay = task_overlay(scenario)
        self.restart_owed = False
        if scenario.registry is self.registry:
            self._primed = True  # its controller was built through the kept references
        self.simulation = Simulation(
            scenario.skeleton,
            controller,
            dt=sim.dt,
            gravity=sim.gravity,
            enforce_limits=sim.enforce_limits,
            friction=sim.friction,
            record_external_force=True,
            record_external_torque=True,
            producer=PRODUCER,
            integrator=sim.integrator,
            limits=sim.limits,
        )
        self.recording = self.record_requested
        self._capped: StateLog | None = None  # a recording stopped at the length limit
        self.started_at = _now()
        self.force_applied = False
        self.retargets: list[dict[str, Any]] = []
        self.task_started = 0.0  # when the current plan's clock started (a rebuild resets it)
        self.loop = getattr(self, "loop", False)  # start a periodic task over at its end
        self._saved_frames = 0  # frames of the recording at its last export
        self.last_frame = {}
        self.batch = {}
        self.trail = []

    def _scenario_for(self, config: Mapping[str, Any]) -> Scenario:
        """The scenario of ``config``: parsed once per distinct config (a parse is a
        pure function of it), each run then taking a fresh controller from it."""
        key = fingerprint(config)
        known = self._scenarios.get(key)
        if known is None:
            known = scenario_from_config(config, source=self.source, registry=self.registry)
            self._scenarios[key] = known
            while len(self._scenarios) > KEPT:
                del self._scenarios[next(iter(self._scenarios))]
        return known

    def reset(self) -> None:
        """Back to the scenario's initial state at t = 0 (keeping the chosen target);
        a new recording starts when Record is on.

        Under `skelarm_gui.references.building_held_off` it raises `NeedsBuild`, having
        changed nothing, when the run's reference is not built yet."""
        config = self.base_config
        if self.active_index is not None:
            config = with_active_target(config, self.active_index)
        self._start(self._scenario_for(config))
        self.release()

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

    def _cap_recording(self) -> None:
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

    def compiled_subject(self) -> str:
        """The controller, for the window's "compiling …" notice."""
        return f"the {self.scenario.controller_type} controller"

    def warm_up(self) -> None:
        """As `LiveSession.warm_up`, and the status (its error to the goal)."""
        super().warm_up()
        self.status()

    def prime(self) -> None:
        """Before the first step, when the scenario was built without the session's
        registry (`skelarm_gui.references`): start the run again with a controller built
        through it, so that its reference is kept for the resets and the loops. Nothing
        has run yet, so it is the same run (a reset at t = 0). The window calls this in
        its worker thread, with the first step."""
        if self._primed or self.simulation.step_index != 0:
            return
        self._primed = True
        if self.scenario.controller_from_config:
            self._start(self.scenario)

    def describe_fault(self, exc: Exception) -> str:
        """Names the controller and the plugin distribution that provides it."""
        kind = self.scenario.controller_type
        provider = self.registry.provider_of("controller", str(kind)) or "unknown plugin"
        return (
            f"stopped at t = {self.time:.3f} s: controller {kind!r} (plugin {provider}) raised "
            f"{type(exc).__name__}: {exc} — Backspace resets"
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
        sim = self.simulation
        if sim.step_index == 0:
            config = with_active_target(self.base_config, index)
            self._start(self._scenario_for(config))  # nothing ran yet: a clean new run
            self.active_index = index  # after: a NeedsBuild leaves the session as it was
            return True
        previous = self.last_frame.get("dq", sim.skeleton.dq)
        scenario = retarget(
            sim,
            self.base_config,
            index,
            previous_dq=previous,
            registry=self.registry,
            source=self.source,
        )
        self.active_index = index
        assert scenario.task is not None
        self.task = scenario.task
        self.overlay = task_overlay(scenario)
        if isinstance(sim.controller, ShiftedClock):
            self.task_started = sim.controller.t0
        self.retargets.append({"step": sim.step_index, "time": sim.time, "target": index})
        return True

    # -- the task's end --------------------------------------------------------------
    @property
    def task_end(self) -> float:
        """When the current plan ends (s of session time): the task's duration after
        the plan's clock started (a retarget of a tracker restarts it)."""
        return self.task_started + float(self.task.duration)

    @property
    def periodic(self) -> bool:
        """Whether the task repeats (a periodic curve): it can be looped."""
        return "period" in self.task.params

    def step(self, count: int = 1, *, until: float | None = None, clock: Any = None) -> int:
        """As `LiveSession.step`; a recording reaching ``max_recording_time`` stops there
        (its frames are kept for export) and leaves a notice for `take_notice`. A loop
        restart that raised `NeedsBuild` at the last step (`restart_owed`) is done
        first, before any step."""
        if self.restart_owed:
            self.loop_task()
        try:
            return super().step(count, until=until, clock=clock)
        finally:
            self._cap_recording()

    def _each_step(self) -> None:
        if self.loop and self.periodic and self.time >= self.task_end - 1e-9:
            try:
                self.loop_task()
            except NeedsBuild:
                self.restart_owed = True  # the next `step` (in a worker) does it first
                raise

    def loop_task(self) -> None:
        """Start the task over now, from the motion in progress (a periodic task's
        reference repeats): the controller is rebuilt from the run's config, its clock
        starting now; logged like a retarget, so a re-run replays it."""
        sim = self.simulation
        restart(sim, self.scenario)  # a NeedsBuild from here changed nothing
        self.restart_owed = False
        self.task_started = sim.time
        self.retargets.append({"step": sim.step_index, "time": sim.time, "restart": True})

    # -- readouts ------------------------------------------------------------------
    def status(self) -> Status:
        """Time, tip, active target, error to the goal and whether it is reached, all of
        the last frame computed (before the first step: the initial state).

        The frame, not the state after the step that followed it: a tracker's q_ref is
        known only for the frame's time, and the tip one step later is ahead of it by
        the reference's motion in that step (on examples/ellipse.toml the error read
        1.36 mm against the 0.40 mm the run's ``tracking.final_tip_error`` reports)."""
        frame = self.last_frame
        if "tip" in frame and "time" in frame:
            time_ = float(np.asarray(frame["time"]).reshape(-1)[0])
            tip = np.array(frame["tip"], dtype=np.float64).reshape(2)
        else:
            time_, tip = self.time, self.skeleton.tip.copy()
        target = self._active_target()
        label = None
        goal: FloatArray | None = None
        tolerance = None
        to = ""
        if target is not None:
            goal, tolerance = target.pos, target.tolerance
            label = target.label or (
                str(self.active_index + 1) if self.active_index is not None else None
            )
        elif "q_ref" in frame:
            # A tracker: measure to the tip of the reference it followed at the frame.
            goal = tip_position(self.skeleton.model, frame["q_ref"])
            to = "the held reference" if time_ > self.task_end + 1e-9 else "the reference"
        error = None if goal is None else float(np.hypot(*(tip - goal)))
        reached = None if tolerance is None or error is None else error <= tolerance
        return Status(time_, tip, label, goal, error, reached, to)

    def _active_target(self) -> Target | None:
        if self._targets is not None and self.active_index is not None:
            return self._targets[self.active_index]
        return self.task.target_spec

    def batch_channels(self) -> tuple[FloatArray, dict[str, tuple[FloatArray, ChannelInfo]]]:
        """As `LiveSession.batch_channels`, plus ``tip_error`` (mm): each frame's
        distance to the goal, as `status` measures it for the last frame.

        Its own name, so a controller's ``error`` channel (e.g. a joint tracker's, in
        rad) stays plottable next to it."""
        times, out = super().batch_channels()
        if not len(times) or "tip" not in self.batch:
            return times, out
        tips = self.batch["tip"].reshape(len(times), 2)
        target = self._active_target()
        if target is not None:
            goals = np.asarray(target.pos, dtype=np.float64)[None, :]
        elif "q_ref" in self.batch:
            goals = tip_position(self.skeleton.model, self.batch["q_ref"])
        else:
            return times, out
        error = np.hypot(*(tips - goals).T)
        out["tip_error"] = (error[:, None] * 1000.0, ChannelInfo(unit="mm", label="tip error"))
        return times, out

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
        retargets = [dict(r) for r in self.retargets if r["time"] <= end]
        pushed = [
            bool(np.any(copy_[name] != 0.0)) for name in ("f_ext", "tau_ext") if name in copy_
        ]
        interactive = {
            "tip_force_applied": any(pushed) or (self._capped is None and self.force_applied),
            "retargets": retargets,
            # rerun_log replays f_ext, tau_ext and the retargets (skelarm.interactive).
            "reproducible": True,
            "note": (
                "recorded in the skelarm-gui simulator; the user's pushes are the f_ext "
                "(tip) and tau_ext (a point of a link) channels and the target switches "
                "are listed in retargets: a re-run replays all of them, bit for bit"
            ),
        }
        copy_.extra = interactive_run_extra(
            self.scenario, frames=len(log), started_at=self.started_at, interactive=interactive
        )
        return copy_

    def export(self, path: str | Path) -> Path:
        """Save the recording as a ``.sklog.npz`` (atomic); returns the path written."""
        log = self.recorded_log()
        written = log.save(path)
        self._saved_frames = len(log)
        return written

    @property
    def unsaved_time(self) -> float:
        """Simulated seconds of recording not exported yet (0 when none)."""
        if not self.has_recording:
            return 0.0
        log = self._capped if self._capped is not None else self.simulation.log
        if len(log) == self._saved_frames or len(log) == 0:
            return 0.0
        return float(log.time[-1])

    def keep_for_recovery(self, minimum: float = 1.0) -> Path | None:
        """Before the recording is dropped (reset, Record off): save an unsaved one of at
        least ``minimum`` simulated seconds to `recovery_dir` (the newest
        `RECOVERY_KEEP` are kept); returns its path, or None."""
        if self.unsaved_time < minimum:
            return None
        return save_for_recovery(self.recorded_log())


RECOVERY_KEEP = 5
"""How many dropped recordings `ScenarioSession.keep_for_recovery` keeps."""


def save_for_recovery(log: StateLog) -> Path:
    """Save ``log`` in `recovery_dir` under a new time-stamped name, keeping the newest
    `RECOVERY_KEEP` there; returns the path written."""
    folder = recovery_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"recording-{datetime.now(UTC).strftime('%Y%m%d-%H%M%S-%f')}.sklog.npz"
    written = log.save(path)
    for old in sorted(folder.glob("recording-*.sklog.npz"))[:-RECOVERY_KEEP]:
        old.unlink(missing_ok=True)
    return written


def recovery_dir() -> Path:
    """Where dropped recordings are kept: ``$XDG_CACHE_HOME/skelarm-gui/recovered``
    (default ``~/.cache/skelarm-gui/recovered``)."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "skelarm-gui" / "recovered"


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
        self.release()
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
        self.batch = {}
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

    def warm_up(self) -> None:
        """As `LiveSession.warm_up`, and the energies of a batch of frames (the energy
        plot's, batched: its own kernel signature)."""
        super().warm_up()
        self.batch_energies()

    def batch_energies(self) -> tuple[FloatArray, FloatArray]:
        """Every frame the last `step` recorded: their times (K,) and their kinetic,
        potential and total energy (K, 3) in J, each of its own frame (as `energies`
        is of the current state)."""
        frames = self.batch
        if "time" not in frames or "q" not in frames or "dq" not in frames:
            return np.empty(0), np.empty((0, 3))
        times = frames["time"].reshape(-1)
        n = self.initial.num_joints
        q = frames["q"].reshape(len(times), n)
        dq = frames["dq"].reshape(len(times), n)
        model = self.skeleton.model
        ke = np.asarray(kinetic_energy(model, q, dq), dtype=np.float64).reshape(-1)
        pe = np.asarray(potential_energy(model, q, self.gravity), dtype=np.float64).reshape(-1)
        return times, np.stack([ke, pe, ke + pe], axis=1)

    def energies(self) -> tuple[float, float]:
        """(kinetic, potential) energy in J of the current state (potential relative to
        the COMs at the origin; zero without gravity)."""
        sk = self.skeleton
        ke = float(kinetic_energy(sk.model, sk.q, sk.dq))
        pe = float(potential_energy(sk.model, sk.q, self.gravity))
        return ke, pe
