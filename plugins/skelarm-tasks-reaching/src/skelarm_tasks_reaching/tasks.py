"""The task types ``reaching`` and ``multi_target_reaching``.

``reaching`` — move the tip from where it starts to ``[task].target``:

==============  ===================  ====================================================
key             default              meaning
==============  ===================  ====================================================
``target``      (required)           ``[x, y]`` (m) or ``{ pos, label, color, tolerance }``
``duration``    2.0                  motion time T (s): the reference arrives at T
``schedule``    ``minimum_jerk``     ``linear``, ``cubic``, ``quintic``, ``minimum_jerk``
``ik_method``   ``lm_sugihara``      IK method that converts the path to joint space
==============  ===================  ====================================================

The joint reference (for joint trackers such as ``computed_torque``) is the straight
tip path start → target timed by the schedule, converted with
`joint_reference_from_tip_path` on the grid t = k·dt; after T it holds the final pose.
Endpoint controllers read ``task.target`` directly.

``multi_target_reaching`` — the same reach towards one of several targets:
``targets`` (a list, each ``[x, y]`` or a target table) and ``active`` (index, default
0). Validation sets ``task.target`` to the active target, so everything downstream
(references, endpoint controllers, metrics) sees a plain reach; ``[task].target`` itself
is not allowed here. Viewers draw every target, the inactive ones dashed.
"""

from __future__ import annotations

import attrs
import numpy as np

from skelarm import (
    Overlay,
    PathMarker,
    SampledJointReference,
    Skeleton,
    TargetMarker,
    TaskTypeSpec,
)
from skelarm.config import ConfigError, Problem
from skelarm.ik import IK_METHODS
from skelarm.task import (
    Target,
    Task,
    active_target_index,
    apply_active_target,
    multi_target_specs,
)
from skelarm_tasks_reaching.reference import (
    joint_reference_from_tip_path,
    reference_grid,
    straight_line_path,
)
from skelarm_tasks_reaching.schedules import check_schedule

__all__ = [
    "MULTI_TARGET_REACHING",
    "REACHING",
    "build_reaching_reference",
    "multi_target_overlay",
    "reaching_overlay",
    "task_type_specs",
    "validate_multi_target_reaching",
    "validate_reaching",
]

DEFAULT_IK_METHOD = "lm_sugihara"
_REACHING_KEYS = ("ik_method",)
_MULTI_TARGET_KEYS = ("targets", "active", "ik_method")


def _check_keys(task: Task, allowed: tuple[str, ...]) -> list[Problem]:
    """Problems for task-specific keys this task type does not know, and for ``ik_method``."""
    problems = []
    unknown = sorted(set(task.params) - set(allowed))
    if unknown:
        names = ", ".join(repr(k) for k in unknown)
        common = (
            "type, duration, schedule"
            if "targets" in allowed
            else "type, target, duration, schedule"
        )
        problems.append(
            Problem(
                ("task",),
                f"has unknown key{'s' if len(unknown) > 1 else ''} {names} for task type "
                f"{task.type!r} (valid keys: {common}, {', '.join(allowed)})",
            )
        )
    method = task.params.get("ik_method", DEFAULT_IK_METHOD)
    if method not in IK_METHODS:
        problems.append(
            Problem(("task", "ik_method"), f"is {method!r}; valid: {', '.join(IK_METHODS)}")
        )
    try:
        check_schedule(task.schedule)
    except ConfigError as exc:
        problems += exc.problems
    return problems


def validate_reaching(task: Task) -> Task:
    """Check a ``reaching`` task: schedule, ``ik_method``, no unknown keys."""
    problems = _check_keys(task, _REACHING_KEYS)
    if problems:
        raise ConfigError(problems)
    return task


def validate_multi_target_reaching(task: Task) -> Task:
    """Check a ``multi_target_reaching`` task and aim (a copy of) it at its active target.

    ``[task].target`` itself is refused by the kernel (this type does not declare it
    in ``uses``): the targets are listed in ``[task].targets``, one picked by ``active``.
    """
    problems = _check_keys(task, _MULTI_TARGET_KEYS)
    try:
        active_target_index(task)
    except ConfigError as exc:
        problems += exc.problems
    if problems:
        raise ConfigError(problems)
    aimed = attrs.evolve(task)
    apply_active_target(aimed)
    return aimed


def build_reaching_reference(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
    """The joint reference of a reach: the straight tip path from ``skeleton``'s tip to the target."""
    target = task.require_target()
    times = reference_grid(task.duration, dt)
    p, dp, ddp = straight_line_path(skeleton.tip, target, times, task.duration, task.schedule)
    return joint_reference_from_tip_path(
        skeleton,
        times,
        p,
        dp,
        ddp,
        ik_method=str(task.params.get("ik_method", DEFAULT_IK_METHOD)),
        key_path=_target_path(task),
    )


def _target_path(task: Task) -> tuple[str | int, ...]:
    """Where the target of ``task`` was written: ``[task].target`` or ``[task].targets[i]``."""
    if "targets" in task.params:
        return ("task", "targets", active_target_index(task))
    return ("task", "target")


def _marker(target: Target, active: bool) -> TargetMarker:
    return TargetMarker(
        pos=target.pos,
        tolerance=target.tolerance,
        color=target.color,
        label=target.label,
        active=active,
    )


def _planned_path(skeleton: Skeleton, target: Target) -> PathMarker:
    points = np.array([skeleton.tip, target.pos], dtype=np.float64)  # (2, 2)
    return PathMarker(points=points, color="gray", style="dashed", label="planned path")


def reaching_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    """The target ring (at its tolerance) and the planned straight path from the current tip."""
    target = task.target_spec
    if target is None:
        return Overlay()
    return Overlay(targets=[_marker(target, True)], paths=[_planned_path(skeleton, target)])


def multi_target_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    """Every target (the active one solid, the others dashed) and the path to the active one."""
    targets = multi_target_specs(task)
    active = active_target_index(task)
    markers = [_marker(target, i == active) for i, target in enumerate(targets)]
    return Overlay(targets=markers, paths=[_planned_path(skeleton, targets[active])])


REACHING = TaskTypeSpec(
    name="reaching",
    summary="move the tip to [task].target along a scheduled straight path",
    validate=validate_reaching,
    reference_builder=build_reaching_reference,
    overlay=reaching_overlay,
    requires_target=True,
    uses=("target", "schedule"),
)
"""The ``reaching`` task type record."""

MULTI_TARGET_REACHING = TaskTypeSpec(
    name="multi_target_reaching",
    summary="reach the active one of [task].targets (switchable live)",
    validate=validate_multi_target_reaching,
    reference_builder=build_reaching_reference,
    overlay=multi_target_overlay,
    uses=("schedule",),
)
"""The ``multi_target_reaching`` task type record."""


def task_type_specs() -> list[TaskTypeSpec]:
    """Both task type records (what the plugin hook returns)."""
    return [REACHING, MULTI_TARGET_REACHING]
