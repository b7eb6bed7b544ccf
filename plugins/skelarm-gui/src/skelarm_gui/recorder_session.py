"""Teach-by-demonstration recording without widgets: the logic behind the teach recorder.

`TeachRecorder` holds an arm and a mouse "cursor" (the window feeds it presses, drags
and releases in metres, tests feed it positions directly) and advances in time:

* ``mode="ik"`` — while the button is held, the arm is posed by inverse kinematics
  (`skelarm.inverse_kinematics`, warm-started from the current pose) so that the tip
  follows the cursor, keeping the offset it had to the cursor when pressed (the tip
  never jumps to the press point); joint velocities are the backward differences of
  those poses;
* ``mode="dynamics"`` — a spring F = k (cursor − tip) pulls the tip of the
  zero-torque arm, integrated under forward dynamics with viscous joint friction
  (`skelarm.Simulation` with ``record_external_force=True``); the arm coasts and
  settles when released.

Between two calls of `TeachRecorder.advance` the cursor is taken to move in a
straight line at constant speed: each plant step (and so each sample) places the
cursor by its exact time, so a steady drag fed by an unevenly timed 60 Hz window
records a steady speed at any sample rate.

Recording: `TeachRecorder.record` arms the recorder; the clock starts when the tip is
grabbed (or at once if it is already held), so the recording has no idle lead-in.
Samples are taken every 1 / ``sample_rate`` s — time k / sample_rate exactly — until
`TeachRecorder.stop` or ``duration`` (at most round(duration · sample_rate) + 1
samples). The recorded log (`TeachRecorder.recorded_log`) has the channels
``time``, ``q``, ``dq``, ``tau`` (zero: the arm is posed or passive), ``tip`` and,
in dynamics mode, ``f_ext`` (the spring force), the robot geometry posed at the
first sample, and ``extra["recording"]`` (mode, rates, friction, …). It is a valid
``file`` for the ``trajectory_tracking`` (``tip``) and ``joint_trajectory_tracking``
(``q``) task types.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo, Simulation, Skeleton, StateLog, inverse_kinematics
from skelarm.config import SimulatorConfig, load_toml, skeleton_from_config, structure
from skelarm_gui.session import TipSpring, zero_torque_simulation

__all__ = [
    "DEFAULT_DURATION",
    "DEFAULT_FRICTION",
    "DEFAULT_SAMPLE_RATE",
    "DEFAULT_STIFFNESS",
    "MODES",
    "RECORDER_PRODUCER",
    "RobotSetup",
    "TeachRecorder",
    "load_robot",
]

FloatArray = NDArray[np.float64]

MODES = ("ik", "dynamics")
DEFAULT_SAMPLE_RATE = 100.0  # Hz
DEFAULT_DURATION = 30.0  # s, the longest recording
DEFAULT_FRICTION = 0.5  # N·m·s/rad, when the robot file's [simulator] gives none
DEFAULT_STIFFNESS = 300.0  # N/m, the dynamics-mode drag spring
RECORDER_PRODUCER = "skelarm-gui teach recorder"
# The plant's step log is restarted after this many frames: an idle window must not
# grow memory without bound (the recording keeps its own samples).
_MAX_PLANT_FRAMES = 20000


def _channel_infos(n: int, mode: str) -> dict[str, ChannelInfo]:
    joints = tuple(f"q{i + 1}" for i in range(n))
    infos = {
        "time": ChannelInfo("s", "time"),
        "q": ChannelInfo("rad", "joint angle", joints),
        "dq": ChannelInfo("rad/s", "joint velocity", joints),
        "tau": ChannelInfo("N·m", "joint torque (none: taught by hand)", joints),
        "tip": ChannelInfo("m", "tip position", ("x", "y")),
    }
    if mode == "dynamics":
        infos["f_ext"] = ChannelInfo("N", "external tip force", ("fx", "fy"))
    return infos


@attrs.frozen(eq=False)
class RobotSetup:
    """An arm and its plant settings read from a robot TOML file."""

    skeleton: Skeleton
    dt: float
    gravity: tuple[float, float]
    friction: float | tuple[float, ...]
    enforce_limits: bool
    source: str


def load_robot(path: str | Path, *, friction: float | None = None) -> RobotSetup:
    """``[skeleton]``, ``[initial]`` and ``[simulator]`` of a robot (or scenario) file.

    Other tables (``[task]``, ``[controller]``) are ignored, so any scenario file works
    without its plugins. Friction: ``friction`` if given, else ``[simulator].friction``,
    else `DEFAULT_FRICTION`. Raises `skelarm.ConfigError` naming the file and key.
    """
    source = str(path)
    config = load_toml(path)
    skeleton = skeleton_from_config(config, source=source)
    table = config.get("simulator", {})
    sim = structure(table, SimulatorConfig, path=("simulator",), source=source)
    if friction is None:
        has_friction = isinstance(table, Mapping) and "friction" in table
        gain = np.asarray(sim.friction if has_friction else DEFAULT_FRICTION, dtype=np.float64)
        # A scalar, or one value per joint (the `Gain` the config validated).
        friction_value: float | tuple[float, ...] = (
            float(gain) if gain.ndim == 0 else tuple(float(v) for v in gain)
        )
    else:
        friction_value = float(friction)
    return RobotSetup(
        skeleton=skeleton,
        dt=float(sim.dt),
        gravity=(float(sim.gravity[0]), float(sim.gravity[1])),
        friction=friction_value,
        enforce_limits=bool(sim.enforce_limits),
        source=source,
    )


class TeachRecorder:
    """Record a trajectory taught by dragging the tip (see the module docstring).

    Args:
        skeleton: the arm at its starting pose (copied).
        mode: ``"ik"`` or ``"dynamics"``.
        sample_rate: samples per second of the recording (Hz).
        duration: longest recording (s); recording stops by itself there.
        dt: largest plant step of dynamics mode (s); the step used divides the sample
            period exactly, so samples fall on plant steps.
        gravity: gravity (m/s²) of dynamics mode.
        friction: viscous joint friction (N·m·s/rad, scalar or per joint) of dynamics mode.
        stiffness: drag spring stiffness of dynamics mode (N/m).
        enforce_limits: hard joint stops in dynamics mode.
        ik_method: the IK method of ik mode.
        source: the robot file, kept in the log's ``extra``.

    Attributes:
        state: ``"idle"``, ``"armed"`` (waiting for a grab), ``"recording"`` or
            ``"done"`` (a recording is ready to save).
    """

    def __init__(
        self,
        skeleton: Skeleton,
        *,
        mode: str = "ik",
        sample_rate: float = DEFAULT_SAMPLE_RATE,
        duration: float = DEFAULT_DURATION,
        dt: float = 0.002,
        gravity: ArrayLike = (0.0, 0.0),
        friction: ArrayLike = DEFAULT_FRICTION,
        stiffness: float = DEFAULT_STIFFNESS,
        enforce_limits: bool = True,
        ik_method: str = "lm_sugihara",
        source: str | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        for name, value in (("sample_rate", sample_rate), ("duration", duration), ("dt", dt)):
            if not (math.isfinite(float(value)) and float(value) > 0):
                raise ValueError(f"{name} must be > 0, got {value}")
        self.mode = mode
        self.sample_rate = float(sample_rate)
        self.duration = float(duration)
        self.period = 1.0 / self.sample_rate
        # IK poses once per sample; the dynamics integrates finer, in whole steps per sample.
        self.substeps = 1 if mode == "ik" else max(1, math.ceil(self.period / float(dt) - 1e-9))
        self.step_dt = self.period / self.substeps
        self.max_samples = round(self.duration * self.sample_rate) + 1
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(2)
        self.friction = friction
        self.enforce_limits = bool(enforce_limits)
        self.ik_method = ik_method
        self.source = source
        self.spring = TipSpring(float(stiffness))
        self.initial = skeleton.clone()
        self.reset()

    # -- state ---------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the starting pose at rest; any recording is discarded."""
        self._skeleton = self.initial.clone()
        self._simulation: Simulation | None = None
        if self.mode == "dynamics":
            self._simulation = self._new_simulation(self._skeleton)
        self.state = "idle"
        self._cursor: FloatArray | None = None  # where the mouse is (m)
        self._from: FloatArray | None = None  # where it was at the end of the last advance
        self._offset = np.zeros(2)  # tip − cursor at the press (ik mode)
        self._owed = 0.0
        self._steps_since_sample = 0
        self._samples: list[dict[str, FloatArray]] = []
        self._start: Skeleton | None = None
        self._saved = False
        self.spring.release()

    def _new_simulation(self, skeleton: Skeleton) -> Simulation:
        return zero_torque_simulation(
            skeleton,
            dt=self.step_dt,
            gravity=self.gravity,
            friction=self.friction,
            enforce_limits=self.enforce_limits,
            producer=RECORDER_PRODUCER,
        )

    @property
    def skeleton(self) -> Skeleton:
        """The live arm (do not modify)."""
        return self._simulation.skeleton if self._simulation is not None else self._skeleton

    @property
    def held(self) -> bool:
        """Whether the tip is grabbed."""
        return self._cursor is not None

    @property
    def cursor(self) -> FloatArray | None:
        """Where the mouse holds the arm (m), None when released."""
        return None if self._cursor is None else self._cursor.copy()

    @property
    def goal(self) -> FloatArray | None:
        """Where the tip is being pulled (m): the cursor plus the grab offset (ik) or the
        spring anchor (dynamics); None when released."""
        if self._cursor is None:
            return None
        return self._cursor + self._offset if self.mode == "ik" else self._cursor.copy()

    @property
    def tip_force(self) -> FloatArray | None:
        """The spring force on the tip now (N), dynamics mode while held; else None."""
        if self.mode != "dynamics":
            return None
        return self.spring.force(self.skeleton.tip)

    @property
    def unsaved(self) -> bool:
        """Whether a finished recording has not been saved: `record` (or `reset`) would
        throw it away, so a window asks first."""
        return self.state == "done" and bool(self._samples) and not self._saved

    @property
    def samples(self) -> int:
        """Samples recorded so far."""
        return len(self._samples)

    @property
    def recorded_time(self) -> float:
        """Length of the recording so far (s): (samples − 1) / sample_rate."""
        return max(len(self._samples) - 1, 0) * self.period

    def recorded(self, channel: str) -> FloatArray:
        """The samples of ``channel`` (``time``, ``q``, ``tip``…) recorded so far, (K, …)."""
        if not self._samples:
            width = {"time": (), "tip": (2,), "f_ext": (2,)}.get(
                channel, (self.initial.num_joints,)
            )
            return np.zeros((0, *width))
        return np.array([sample[channel] for sample in self._samples])

    # -- the mouse -----------------------------------------------------------------
    def grab(self, point: ArrayLike) -> None:
        """The button goes down at ``point`` (m); an armed recorder starts recording."""
        p = np.asarray(point, dtype=np.float64).reshape(2).copy()
        self._cursor, self._from = p, p.copy()
        self._offset = np.asarray(self.skeleton.tip, dtype=np.float64) - p
        self.spring.hold(p)
        if self.state == "armed":
            self._begin()

    def drag(self, point: ArrayLike) -> None:
        """The mouse moves to ``point`` (m) with the button down (ignored when released)."""
        if self._cursor is not None:
            self._cursor = np.asarray(point, dtype=np.float64).reshape(2).copy()

    def release(self) -> None:
        """The button goes up: the arm is let go (it stays put in ik mode, coasts in dynamics)."""
        self._cursor = self._from = None
        self.spring.release()

    # -- recording -----------------------------------------------------------------
    def record(self) -> None:
        """Start a new recording (discarding a finished one): at once if the tip is held,
        else at the next grab."""
        if self.state == "recording":
            return
        self._samples = []
        self.state = "armed"
        if self.held:
            self._begin()

    def stop(self) -> None:
        """End the recording (an armed recorder goes back to idle)."""
        if self.state == "recording":
            self.state = "done"
        elif self.state == "armed":
            self.state = "idle"

    def _begin(self) -> None:
        self.state = "recording"
        self._samples = []
        self._saved = False
        self._start = self.skeleton.clone()
        self._steps_since_sample = 0
        # The recording's clock starts now: sample k falls exactly k / sample_rate later.
        self._owed = 0.0
        self._sample()

    def _sample(self) -> None:
        sk = self.skeleton
        n = sk.num_joints
        frame = {
            "time": np.array(len(self._samples) / self.sample_rate),
            "q": np.array(sk.q),
            "dq": np.array(sk.dq),
            "tau": np.zeros(n),
            "tip": np.array(sk.tip),
        }
        if self.mode == "dynamics":
            force = self.spring.force(sk.tip)
            frame["f_ext"] = np.zeros(2) if force is None else force
        self._samples.append(frame)
        if len(self._samples) >= self.max_samples:
            self.state = "done"

    # -- time ----------------------------------------------------------------------
    def advance(self, seconds: float) -> int:
        """Move on by ``seconds`` (the cursor sliding from where it was at the last call to
        where it is now), taking the samples that fall due; returns the steps taken."""
        seconds = max(float(seconds), 0.0)
        before = self._owed  # time from the last step to the previous call
        self._owed += seconds
        steps = int(self._owed / self.step_dt + 1e-9)
        self._owed -= steps * self.step_dt
        start = self._from
        end = self._cursor
        for j in range(1, steps + 1):
            if start is not None and end is not None:
                # Place the cursor by time, not by step count: step j falls
                # j·step_dt − before after the previous call, and the cursor moved
                # linearly from ``start`` (then) to ``end`` (now, ``seconds`` later).
                # Spreading the motion evenly over the steps of a tick would make the
                # speed depend on how many steps a tick happens to hold.
                frac = 1.0 if seconds <= 0 else (j * self.step_dt - before) / seconds
                self._step(start + min(max(frac, 0.0), 1.0) * (end - start))
            else:
                self._step(None)
            if self.state == "recording":
                self._steps_since_sample += 1
                if self._steps_since_sample >= self.substeps:
                    self._steps_since_sample = 0
                    self._sample()
        if end is not None:
            self._from = end.copy()
        return steps

    def _step(self, cursor: FloatArray | None) -> None:
        if self._simulation is not None:
            if cursor is not None:
                self.spring.hold(cursor)
            self._simulation.step(self.spring.force(self._simulation.skeleton.tip))
            if len(self._simulation.log) > _MAX_PLANT_FRAMES:
                self._simulation = self._new_simulation(self._simulation.skeleton)
            return
        sk = self._skeleton
        if cursor is None:
            sk.set_state(sk.q, np.zeros(sk.num_joints))  # released: the posed arm stays put
            return
        result = inverse_kinematics(
            sk, cursor + self._offset, method=self.ik_method, q0=sk.q, max_iterations=50
        )
        q = np.asarray(result.q, dtype=np.float64)
        sk.set_state(q, (q - sk.q) / self.step_dt)

    # -- the result ----------------------------------------------------------------
    def recorded_log(self) -> StateLog:
        """The recording as a `StateLog` (see the module docstring).

        Raises:
            ValueError: nothing has been recorded yet.
        """
        if not self._samples or self._start is None:
            raise ValueError("nothing recorded yet: press Record and drag the tip")
        channels = {
            name: np.array([sample[name] for sample in self._samples]) for name in self._samples[0]
        }
        log = StateLog.from_channels(
            channels,
            geometry=self._start.to_dict(),
            producer=RECORDER_PRODUCER,
            extra={"recording": self._description()},
        )
        for name, info in _channel_infos(self._start.num_joints, self.mode).items():
            log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
        return log

    def _description(self) -> dict[str, Any]:
        description: dict[str, Any] = {
            "mode": self.mode,
            "sample_rate": self.sample_rate,
            "samples": len(self._samples),
            "duration": self.recorded_time,
        }
        if self.mode == "ik":
            description["ik_method"] = self.ik_method
        else:
            description.update(
                {
                    "dt": self.step_dt,
                    "gravity": self.gravity.tolist(),
                    "friction": np.asarray(self.friction, dtype=float).tolist(),
                    "stiffness": self.spring.stiffness,
                    "enforce_limits": self.enforce_limits,
                }
            )
        if self.source:
            description["robot_file"] = self.source
        return description

    def save(self, path: str | Path) -> Path:
        """Write the recording to ``path`` (a ``.sklog.npz``, atomically); returns it."""
        written = self.recorded_log().save(path)
        self._saved = True
        return written
