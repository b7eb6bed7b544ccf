"""What an environment is, resolved from a scenario: the arm, the plant, the target,
the reward weights, and how a reset draws a start.

`EnvProblem.from_scenario` turns a scenario file (or a loaded `skelarm.Scenario`) and
the env's options into the flat arrays the compiled step reads (`skelarm_gym.kernels`);
`EnvProblem.sample_start` draws an episode's start; `EnvProblem.episode_config` writes
the scenario config that re-runs an episode (`skelarm_gym.episode`).

Starts (documented in ``docs/gym.md``): joint angles = the scenario's start pose + a
uniform offset of ±``pose_noise`` degrees per joint (clipped into the limits); the
start velocity is the scenario's; a fixed target = the scenario's target + a point
drawn uniformly from a disk of radius ``target_radius`` (m), drawn again while it lies
farther than 95 % of the arm's reach from the first joint. Offsets are drawn in
degrees, the unit of ``[initial]``, so the log's config holds the start exactly. The
draws are compiled (`skelarm_gym.starts`), shared by the single and the vector env.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import Scenario, scenario_from_config
from skelarm.config import load_toml
from skelarm.dynamics import _friction
from skelarm.integrators import NO_LIMITS, integrator_code, limits_code
from skelarm.kinematics import jacobian, tip_position
from skelarm.scenario import resolve_run
from skelarm_gym import kernels, starts

__all__ = ["EnvProblem", "Start", "default_tau_max", "load_env_scenario"]

FloatArray = NDArray[np.float64]

STANDARD_GRAVITY = 9.81
REACH_MARGIN = 0.95
MAX_TARGET_DRAWS = 100


def load_env_scenario(scenario: str | Path | Scenario) -> Scenario:
    """The scenario an env runs: a loaded `Scenario` as it is, or a scenario file loaded
    (a `FileNotFoundError` naming a missing file; a `ConfigError` naming file and key).

    A file's ``[controller]`` table is not built (the agent is the controller, so a table
    the env never uses cannot refuse the env); it is kept in ``source_config`` as it is,
    for `skelarm_gym.baseline`'s default gains, which builds it when asked to."""
    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, str | Path):
        raise TypeError(
            f"scenario must be a scenario file path or a skelarm.Scenario, got {type(scenario).__name__}"
        )
    path = Path(scenario)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such scenario file")
    config = load_toml(path)
    table = config.pop("controller", None)
    loaded = scenario_from_config(config, source=str(path), base_dir=path.parent, controlled=False)
    if table is not None and loaded.source_config is not None:
        loaded.source_config["controller"] = table
    return loaded


def default_tau_max(model: Any) -> FloatArray:
    """Per joint, the torque that holds the arm stretched out level against 1 g:
    τ_i = g Σ_{j ≥ i} m_j r_ij, r_ij = the distance from joint i to link j's COM with
    every joint at zero (N·m; a joint with nothing beyond it gets 1 N·m)."""
    n = model.num_joints
    out = np.empty(n)
    for i in range(n):
        total = 0.0
        along = 0.0
        for j in range(i, n):
            cx, cy = model.com[j]
            total += model.masses[j] * math.hypot(along + cx, cy)
            along += model.lengths[j]
        out[i] = STANDARD_GRAVITY * total if total > 0 else 1.0
    return out


def _positive_vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    array = np.array(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f"{name} needs one value or {n} (one per joint), got shape {array.shape}")
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {array.tolist()}")
    return array


def _non_negative(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(number) and number >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return number


@attrs.frozen
class Start:
    """An episode's start: the state (rad, rad/s), the target (m; None for a moving
    target), and the start in the units of ``[initial]`` when it was drawn (degrees)."""

    q: FloatArray
    dq: FloatArray
    target: FloatArray | None
    q_deg: FloatArray | None = None
    dq_deg: FloatArray | None = None


@attrs.define(eq=False)
class EnvProblem:
    """An environment's constants (see the module docstring)."""

    scenario: Scenario
    source: str
    P: FloatArray
    cfg: FloatArray
    path: FloatArray  # (rows, 4): the target (x, y, vx, vy) per step; one row when fixed
    moving: bool
    steps: int
    dt: float
    tau_max: FloatArray
    tolerance: float | None
    pose_noise: float
    target_radius: float
    q0: FloatArray
    dq0: FloatArray
    target0: FloatArray | None
    # What every start needs, computed once (`skelarm_gym.starts`' spec and joints).
    start_spec: FloatArray = attrs.field(init=False)
    start_joints: FloatArray = attrs.field(init=False)
    _dq0_deg: FloatArray = attrs.field(init=False)

    def __attrs_post_init__(self) -> None:
        model = self.scenario.skeleton.model
        n = model.num_joints
        limits = np.asarray(model.limits, dtype=np.float64)
        spec = np.zeros(starts.SPEC_SIZE)
        spec[starts.S_POSE_NOISE] = self.pose_noise
        spec[starts.S_TARGET_RADIUS] = self.target_radius
        if self.target0 is not None:
            spec[starts.S_TARGET_X : starts.S_TARGET_Y + 1] = self.target0
            spec[starts.S_HAS_TARGET] = 1.0
        spec[starts.S_SHOULDER_X] = model.base_length
        spec[starts.S_REACH] = REACH_MARGIN * model.reach
        spec[starts.S_TRIES] = MAX_TARGET_DRAWS
        joints = np.empty((starts.J_ROWS, n))
        joints[starts.J_Q0_DEG] = np.rad2deg(self.q0)
        joints[starts.J_LO_DEG] = np.rad2deg(limits[:, 0])
        joints[starts.J_HI_DEG] = np.rad2deg(limits[:, 1])
        joints[starts.J_LO] = limits[:, 0]
        joints[starts.J_HI] = limits[:, 1]
        joints[starts.J_Q0] = self.q0
        # With pose noise the start is what loading [initial] in degrees gives (so the
        # log's config re-creates it): the velocity too goes through degrees.
        dq_deg = np.rad2deg(self.dq0)
        joints[starts.J_DQ] = np.deg2rad(dq_deg) if self.pose_noise > 0 else self.dq0
        self._dq0_deg = dq_deg
        self.start_spec = spec
        self.start_joints = joints

    @property
    def num_joints(self) -> int:
        return int(self.P.shape[0])

    @property
    def observation_size(self) -> int:
        return kernels.observation_size(self.num_joints, self.moving)

    @classmethod
    def from_scenario(
        cls,
        scenario: str | Path | Scenario,
        *,
        tau_max: ArrayLike | None = None,
        pose_noise: float = 5.0,
        target_radius: float = 0.1,
        distance_weight: float = 1.0,
        effort_weight: float = 0.1,
        success_bonus: float = 10.0,
    ) -> EnvProblem:
        """Resolve ``scenario`` and the env options (each documented in ``docs/gym.md``);
        a `ValueError` names the bad option or the file and key."""
        loaded = load_env_scenario(scenario)
        source = loaded.source or "scenario"
        task = loaded.task
        if task is None:
            raise ValueError(
                f"{source}: [task] is required for an environment (its target and duration)"
            )
        settings = resolve_run(loaded)
        model = loaded.skeleton.model
        n = model.num_joints
        dt = settings.dt
        steps = settings.steps
        if steps < 1:
            raise ValueError(
                f"{source}: [task].duration gives no step (duration {settings.duration} s)"
            )
        bound = (
            default_tau_max(model) if tau_max is None else _positive_vector("tau_max", tau_max, n)
        )
        pose = _non_negative("pose_noise", pose_noise)
        radius = _non_negative("target_radius", target_radius)
        weights = [
            _non_negative(name, value)
            for name, value in (
                ("distance_weight", distance_weight),
                ("effort_weight", effort_weight),
                ("success_bonus", success_bonus),
            )
        ]
        target0 = None if task.target is None else np.array(task.target, dtype=np.float64)
        if target0 is not None:
            path = np.array([[target0[0], target0[1], 0.0, 0.0]])
            moving = False
        else:
            path = _reference_path(loaded, dt, steps, source)
            moving = True
        integrator = integrator_code(settings.integrator)
        limits = limits_code(settings.limits) if settings.enforce_limits else NO_LIMITS
        tolerance = task.tolerance
        cfg = np.zeros(kernels.C_HEAD + 2 * n)
        cfg[kernels.C_DT] = dt
        cfg[kernels.C_GX : kernels.C_GY + 1] = settings.gravity
        cfg[kernels.C_BASE] = model.base_length
        cfg[kernels.C_W_DIST], cfg[kernels.C_W_EFFORT], cfg[kernels.C_BONUS] = weights
        cfg[kernels.C_TOL] = -1.0 if tolerance is None else tolerance
        cfg[kernels.C_INTEGRATOR] = integrator
        cfg[kernels.C_LIMITS] = limits
        cfg[kernels.C_STEPS] = steps
        cfg[kernels.C_MOVING] = 1.0 if moving else 0.0
        cfg[kernels.C_HEAD : kernels.C_HEAD + n] = bound
        cfg[kernels.C_HEAD + n :] = _friction(model, settings.friction)
        return cls(
            scenario=loaded,
            source=source,
            P=np.ascontiguousarray(model.packed),
            cfg=cfg,
            path=np.ascontiguousarray(path),
            moving=moving,
            steps=steps,
            dt=dt,
            tau_max=bound,
            tolerance=tolerance,
            pose_noise=pose,
            target_radius=radius if not moving else 0.0,
            q0=np.array(loaded.skeleton.q, dtype=np.float64),
            dq0=np.array(loaded.skeleton.dq, dtype=np.float64),
            target0=target0,
        )

    # ----------------------------------------------------------------------------------
    def sample_start(self, rng: np.random.Generator) -> Start:
        """An episode's start drawn with ``rng`` (`skelarm_gym.starts.draw_start`; the
        module docstring gives the ranges); with ``pose_noise`` and ``target_radius``
        zero, the scenario's own start."""
        n = self.num_joints
        q_deg = np.empty(n)
        q = np.empty(n)
        target = np.empty(2)
        starts.draw_start(
            *starts.bit_generator_addresses(rng), self.start_spec, self.start_joints, q_deg, q,
            target,
        )  # fmt: skip
        noisy = self.pose_noise > 0
        return Start(
            q,
            self.start_joints[starts.J_DQ].copy(),
            target if self.target0 is not None else None,
            q_deg if noisy else None,
            self._dq0_deg.copy() if noisy else None,
        )

    def episode_config(self, start: Start, torques: FloatArray) -> dict[str, Any]:
        """The scenario config of an episode: the scenario's, started at ``start``, aimed
        at its target, driven by ``torques`` (one row per step) through the
        ``torque_sequence`` controller — what `skelarm.rerun_log` re-runs."""
        config = copy.deepcopy(self.scenario.config)
        if not config:
            raise ValueError(
                f"{self.source}: the scenario was built in code, without a config to record"
            )
        if start.q_deg is not None:
            initial = dict(config.get("initial") or {})
            initial["q"] = [float(v) for v in start.q_deg]
            if start.dq_deg is not None:
                initial["dq"] = [float(v) for v in start.dq_deg]
            config["initial"] = initial
            task = dict(config["task"])
            if task.get("start") == "on_path":
                task["start"] = "initial"  # the episode starts where it was drawn
            config["task"] = task
        if start.target is not None and self.target0 is not None:
            config["task"] = _with_target(dict(config["task"]), start.target)
        config["controller"] = {
            "type": "torque_sequence",
            "tau": [[float(v) for v in row] for row in torques],
        }
        return config


def _with_target(task: dict[str, Any], target: FloatArray) -> dict[str, Any]:
    """A ``[task]`` table aimed at ``target`` (keeping the target's label, colour, tolerance)."""
    pos = [float(target[0]), float(target[1])]
    if "targets" in task:  # multi-target reaching: the active one moves
        targets = list(task["targets"])
        index = int(task.get("active", 0))
        entry = targets[index]
        targets[index] = {**entry, "pos": pos} if isinstance(entry, Mapping) else pos
        task["targets"] = targets
    elif isinstance(task.get("target"), Mapping):
        task["target"] = {**task["target"], "pos": pos}
    else:
        task["target"] = pos
    return task


def _reference_path(scenario: Scenario, dt: float, steps: int, source: str) -> FloatArray:
    """The moving target of a task without a fixed one: the tip of the task's joint
    reference (what the tracking controllers follow) and its velocity, at t = k·dt."""
    task = scenario.task
    assert task is not None
    try:
        reference = task.joint_reference(scenario.skeleton.clone(), dt)
    except ValueError as exc:
        raise ValueError(
            f"{source}: task type {task.type!r} has no target and no reference path "
            f"for an environment to follow ({exc})"
        ) from None
    model = scenario.skeleton.model
    path = np.empty((steps + 1, 4))
    for k in range(steps + 1):
        q, dq, _ = reference.sample(k * dt)
        q = np.asarray(q, dtype=np.float64)
        path[k, :2] = tip_position(model, q)
        path[k, 2:] = jacobian(model, q) @ np.asarray(dq, dtype=np.float64)
    return path
