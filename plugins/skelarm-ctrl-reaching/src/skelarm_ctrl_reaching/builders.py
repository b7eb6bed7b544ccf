"""``[controller]`` tables of the reaching laws: params classes, checks and builders.

Each builder is ``builder(params, skeleton, task) -> Controller`` (see
`skelarm.specs.ControllerSpec`); ``params`` is the ``[controller]`` table without
``type`` plus ``dt`` (the simulator step). Unknown keys are rejected, every problem
is reported with its key path (``[controller].t1 must be > 0, got 0.0``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import attrs

from skelarm import Skeleton, Task
from skelarm.config import (
    ConfigError,
    Finite,
    Gain,
    NonNegative,
    Positive,
    Problem,
    Vec2,
    expand_gain,
    structure,
)
from skelarm_ctrl_reaching.controllers import (
    AdaptiveReferenceShaping,
    OnlineReferenceShaping,
    PositionDependentShaping,
    TimeVaryingStiffness,
    VirtualSpringDamper,
)
from skelarm_ctrl_reaching.endpoint import EndpointController

__all__ = [
    "AdaptiveShapingParams",
    "OnlineShapingParams",
    "PositionDependentShapingParams",
    "ShapingKeys",
    "SimulatorKeys",
    "TimeVaryingStiffnessParams",
    "VirtualSpringDamperParams",
    "build_adaptive_shaping",
    "build_online_shaping",
    "build_position_dependent_shaping",
    "build_time_varying_stiffness",
    "build_virtual_spring_damper",
    "defaults_of",
    "endpoint_builder",
]

PATH = ("controller",)


def _unit_interval(value: float, key: str) -> list[Problem]:
    if not 0.0 <= value <= 1.0:
        return [Problem((*PATH, key), f"must be in [0, 1], got {value!r}")]
    return []


def _not_faster_than_step(value: float, dt: float, key: str) -> list[Problem]:
    # A forward-Euler lag with dt > τ overshoots its input every step (and diverges
    # for dt > 2τ), which is never what a time constant means.
    if value < dt:
        return [
            Problem((*PATH, key), f"must be >= the simulator step dt = {dt!r} s, got {value!r}")
        ]
    return []


@attrs.frozen
class SimulatorKeys:
    """The keys the kernel adds to every ``[controller]`` table from ``[simulator]``.

    Only ``dt`` matters here (the lag time constants are checked against it); the
    endpoint laws do not compensate gravity or friction.
    """

    dt: Positive = attrs.field(default=Positive(0.002))
    gravity: Vec2 = attrs.field(default=Vec2((0.0, 0.0)))
    friction: Gain = attrs.field(default=Gain(0.0))


@attrs.frozen
class JointDampingKeys(SimulatorKeys):
    """``c_joint``: joint damping (N·m·s/rad), one number or one per joint."""

    c_joint: Gain = attrs.field(default=Gain(0.0))

    def problems(self) -> list[Problem]:
        """Checks that involve more than one key (none here)."""
        return []


@attrs.frozen
class VirtualSpringDamperParams(JointDampingKeys):
    """``virtual_spring_damper``: k_task (N/m), d_task (N·s/m), c_joint (N·m·s/rad)."""

    k_task: NonNegative = attrs.field(default=NonNegative(150.0))
    d_task: NonNegative = attrs.field(default=NonNegative(25.0))


@attrs.frozen
class TimeVaryingStiffnessParams(JointDampingKeys):
    """``time_varying_stiffness``: k0 (N/m), alpha (1/s), zeta1 (s; D = zeta1·k0), c_joint."""

    k0: NonNegative = attrs.field(default=NonNegative(150.0))
    alpha: Positive = attrs.field(default=Positive(6.0))
    zeta1: NonNegative = attrs.field(default=NonNegative(0.15))


@attrs.frozen
class ShapingKeys(VirtualSpringDamperParams):
    """The keys every shaping law shares: the spring (k_task, d_task, c_joint) and the lags t1, t2 (s)."""

    t1: Positive = attrs.field(default=Positive(0.2))
    t2: Positive = attrs.field(default=Positive(0.2))

    def problems(self) -> list[Problem]:
        """The lag time constants must not be shorter than the step."""
        return _not_faster_than_step(self.t1, self.dt, "t1") + _not_faster_than_step(
            self.t2, self.dt, "t2"
        )


@attrs.frozen
class OnlineShapingParams(ShapingKeys):
    """``online_shaping``: ratio r in [0, 1], plus the `ShapingKeys`."""

    r: Finite = attrs.field(default=Finite(0.5))

    def problems(self) -> list[Problem]:
        """r in [0, 1]; the lag checks."""
        return _unit_interval(self.r, "r") + super().problems()


@attrs.frozen
class PositionDependentShapingParams(ShapingKeys):
    """``position_dependent_shaping``: a (r = √a at the start), plus the `ShapingKeys`."""

    a: NonNegative = attrs.field(default=NonNegative(0.01))


@attrs.frozen
class AdaptiveShapingParams(ShapingKeys):
    """``adaptive_shaping``: epsilon (initial r, in [0, 1]), t_adapt (s), plus the `ShapingKeys`."""

    epsilon: Finite = attrs.field(default=Finite(0.01))
    t_adapt: Positive = attrs.field(default=Positive(5.0))

    def problems(self) -> list[Problem]:
        """epsilon in [0, 1]; t_adapt and the lags not shorter than the step."""
        return (
            _unit_interval(self.epsilon, "epsilon")
            + _not_faster_than_step(self.t_adapt, self.dt, "t_adapt")
            + super().problems()
        )


def defaults_of(params_class: type) -> dict[str, Any]:
    """The documented defaults of a params class (without the keys the simulator supplies)."""
    injected = {f.name for f in attrs.fields(SimulatorKeys)}
    return {f.name: f.default for f in attrs.fields(params_class) if f.name not in injected}


def endpoint_builder(
    controller_class: type[EndpointController], params_class: type[JointDampingKeys]
) -> Callable[[dict[str, Any], Skeleton, Task], EndpointController]:
    """A builder ``(params, skeleton, task) -> controller`` for one reaching law.

    It reads the task's target, structures ``params`` into ``params_class`` (unknown
    keys rejected), runs its cross-key checks, expands ``c_joint`` to one value per
    joint and passes every key but the simulator's to ``controller_class``.
    """

    def build(params: dict[str, Any], skeleton: Skeleton, task: Task) -> EndpointController:
        target = task.require_target()
        parsed = structure(params, params_class, path=PATH)
        problems = parsed.problems()
        if problems:
            raise ConfigError(problems)
        keys = {name: getattr(parsed, name) for name in defaults_of(params_class)}
        keys["c_joint"] = expand_gain(parsed.c_joint, skeleton.num_joints, (*PATH, "c_joint"))
        return controller_class(target, **keys)

    build.__name__ = build.__qualname__ = f"build_{controller_class.__name__}"
    build.__doc__ = f"A `{controller_class.__name__}` aimed at the task's target."
    return build


build_virtual_spring_damper = endpoint_builder(VirtualSpringDamper, VirtualSpringDamperParams)
build_time_varying_stiffness = endpoint_builder(TimeVaryingStiffness, TimeVaryingStiffnessParams)
build_online_shaping = endpoint_builder(OnlineReferenceShaping, OnlineShapingParams)
build_position_dependent_shaping = endpoint_builder(
    PositionDependentShaping, PositionDependentShapingParams
)
build_adaptive_shaping = endpoint_builder(AdaptiveReferenceShaping, AdaptiveShapingParams)
