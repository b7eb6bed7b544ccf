"""A small, self-contained skelarm plugin used by the kernel's own tests.

It provides what the kernel needs to run end to end without any real plugin:

* task type ``goal_pose``: ``goal`` (degrees, one per joint; default: stay put) and a
  quintic joint-space reference from the initial pose to it over ``duration``;
* controllers ``pd_test`` (joint PD on that reference, logs ``q_ref`` and ``error``),
  ``spring_test`` (endpoint spring-damper to ``[task].target``), ``volatile_test``
  (logs a wall-clock channel, so re-runs differ) and ``diverge_test`` (returns a NaN
  torque from ``at`` seconds on);
* metric set ``goal_metrics`` for ``goal_pose`` runs;
* command ``hello-test``.

Tests load it by path (test directories are not packages) and, for entry-point
discovery, copy it into a temporary directory next to a hand-made ``*.dist-info``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

import skelarm
from skelarm import (
    ChannelInfo,
    CommandSpec,
    Controller,
    ControllerSpec,
    MetricSpec,
    SampledJointReference,
    Skeleton,
    Task,
    TaskTypeSpec,
)
from skelarm.config import (
    ConfigError,
    Finite,
    FiniteList,
    Gain,
    NonNegative,
    Positive,
    Problem,
    Vec2,
    expand_gain,
    structure,
)

FloatArray = NDArray[np.float64]


# -- task type ---------------------------------------------------------------------------
@attrs.frozen
class _GoalParams:
    goal: FiniteList | None = None


def validate_goal(task: Task) -> Task:
    """Check ``[task].goal`` (a list of numbers, degrees)."""
    structure(dict(task.params), _GoalParams, path=("task",))
    return task


def goal_reference(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
    """Quintic joint-space move from the initial pose to ``goal`` over ``task.duration``."""
    q0 = skeleton.q.copy()
    goal = task.params.get("goal")
    q1 = q0 if goal is None else np.deg2rad(np.asarray(goal, dtype=float))
    if q1.shape != q0.shape:
        raise ConfigError(
            [Problem(("task", "goal"), f"needs {q0.size} values (one per joint), got {q1.size}")]
        )
    steps = max(1, round(task.duration / dt))
    times = np.arange(steps + 1) * dt  # the loop's own times k·dt, so samples are hit exactly
    u = np.clip(times / task.duration, 0.0, 1.0)[:, None]
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / task.duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / task.duration**2
    delta = q1 - q0
    return SampledJointReference(times, q0 + s * delta, ds * delta, dds * delta)


# -- controllers ---------------------------------------------------------------------------
@attrs.frozen
class _SimulatorParams:
    """The keys the kernel adds to every controller's params from ``[simulator]``."""

    dt: Positive = Positive(0.002)
    gravity: Vec2 = Vec2((0.0, 0.0))
    friction: Gain = Gain(0.0)


@attrs.frozen
class _PDParams(_SimulatorParams):
    kp: Gain = Gain(50.0)
    kd: Gain = Gain(5.0)


class PDTest(Controller):
    """τ = Kp (q_r − q) + Kd (q̇_r − q̇) on the task's joint reference."""

    channels: Mapping[str, ChannelInfo] = {
        "q_ref": ChannelInfo("rad", "joint reference"),
        "error": ChannelInfo("rad", "joint error"),
    }

    def __init__(self, kp: FloatArray, kd: FloatArray, reference: Any) -> None:
        self.kp, self.kd, self.reference = kp, kd, reference
        self._q_ref = np.zeros_like(kp)
        self._error = np.zeros_like(kp)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        q_ref, dq_ref, _ = self.reference.sample(t)
        self._q_ref = q_ref
        self._error = q_ref - skeleton.q
        return self.kp * self._error + self.kd * (dq_ref - skeleton.dq)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        return {"q_ref": self._q_ref, "error": self._error}


def build_pd(params: dict[str, Any], skeleton: Skeleton, task: Task) -> PDTest:
    """Builder of ``pd_test``."""
    p = structure(params, _PDParams, path=("controller",))
    n = skeleton.num_joints
    return PDTest(
        expand_gain(p.kp, n, ("controller", "kp")),
        expand_gain(p.kd, n, ("controller", "kd")),
        task.joint_reference(skeleton, p.dt),
    )


@attrs.frozen
class _SpringParams(_SimulatorParams):
    k: NonNegative = NonNegative(100.0)
    d: NonNegative = NonNegative(10.0)


class SpringTest(Controller):
    """τ = Jᵀ (k (target − p) − d ṗ): an endpoint spring-damper."""

    channels: Mapping[str, ChannelInfo] = {"equilibrium": ChannelInfo("m", "equilibrium")}

    def __init__(self, k: float, d: float, target: FloatArray) -> None:
        self.k, self.d, self.target = k, d, target

    def set_target(self, target: ArrayLike) -> None:
        self.target = np.asarray(target, dtype=float).reshape(2)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        force = self.k * (self.target - skeleton.tip) - self.d * skeleton.tip_velocity
        return skeleton.jacobian().T @ force

    def log_channels(self) -> Mapping[str, ArrayLike]:
        return {"equilibrium": self.target}


def build_spring(params: dict[str, Any], skeleton: Skeleton, task: Task) -> SpringTest:
    """Builder of ``spring_test``."""
    p = structure(params, _SpringParams, path=("controller",))
    return SpringTest(p.k, p.d, task.require_target())


class VolatileTest(Controller):
    """Zero torque; logs the wall clock, so two runs never match on that channel."""

    channels: Mapping[str, ChannelInfo] = {"wall_time": ChannelInfo("s", "wall clock")}

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        return np.zeros(skeleton.num_joints)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        return {"wall_time": time.perf_counter()}


def build_volatile(params: dict[str, Any], skeleton: Skeleton, task: Task) -> VolatileTest:
    """Builder of ``volatile_test``."""
    structure(params, _SpringParams, path=("controller",))
    return VolatileTest()


@attrs.frozen
class _DivergeParams(_SimulatorParams):
    at: Finite = Finite(0.01)


class DivergeTest(Controller):
    """Zero torque until ``at`` seconds, then NaN (to exercise the divergence path)."""

    def __init__(self, at: float) -> None:
        self.at = at

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        value = np.nan if t >= self.at else 0.0
        return np.full(skeleton.num_joints, value)


def build_diverge(params: dict[str, Any], skeleton: Skeleton, task: Task) -> DivergeTest:
    """Builder of ``diverge_test``."""
    return DivergeTest(structure(params, _DivergeParams, path=("controller",)).at)


# -- metrics and a command ---------------------------------------------------------------
def goal_metrics(log: skelarm.StateLog, task: Task) -> dict[str, float]:
    """Largest final joint error (deg) with respect to ``goal``."""
    goal = task.params.get("goal")
    q_final = log["q"][-1]
    target = log["q"][0] if goal is None else np.deg2rad(np.asarray(goal, dtype=float))
    return {"final_error_deg": float(np.rad2deg(np.max(np.abs(target - q_final))))}


def _configure_hello(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--name", default="world")


def _run_hello(args: argparse.Namespace) -> int:
    print(f"hello {args.name}")
    return 0


# -- hooks ---------------------------------------------------------------------------------
@skelarm.hookimpl
def skelarm_task_types() -> list[TaskTypeSpec]:
    return [
        TaskTypeSpec(
            "goal_pose",
            summary="quintic joint move to [task].goal (test plugin)",
            validate=validate_goal,
            reference_builder=goal_reference,
        )
    ]


@skelarm.hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    return [
        ControllerSpec("pd_test", build_pd, "joint PD (test plugin)", {"kp": 50.0, "kd": 5.0}),
        ControllerSpec("spring_test", build_spring, "endpoint spring (test plugin)", {"k": 100.0}),
        ControllerSpec(
            "volatile_test", build_volatile, "logs wall time", volatile_channels=("wall_time",)
        ),
        ControllerSpec("diverge_test", build_diverge, "NaN torque after `at` s"),
    ]


@skelarm.hookimpl
def skelarm_metrics() -> list[MetricSpec]:
    return [MetricSpec("goal_metrics", goal_metrics, task_types=("goal_pose",))]


@skelarm.hookimpl
def skelarm_commands() -> list[CommandSpec]:
    return [CommandSpec("hello-test", "say hello (test plugin)", _configure_hello, _run_hello)]
