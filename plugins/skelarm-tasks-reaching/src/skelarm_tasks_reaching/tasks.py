"""The task types ``reaching`` and ``multi_target_reaching``.

``reaching`` — move the tip from where it starts to ``[task].target``:

==============  ===================  ====================================================
key             default              meaning
==============  ===================  ====================================================
``target``      (required)           ``[x, y]`` (m) or ``{ pos, label, color, tolerance }``
``duration``    2.0                  motion time T (s): the reference arrives at T
``schedule``    ``minimum_jerk``     ``linear``, ``cubic``, ``quintic``, ``minimum_jerk``
``ik_method``   ``lm_sugihara``      IK method that converts the path to joint space
``start_velocity``      (none)       tip velocity ``[vx, vy]`` (m/s) the motion starts with
``start_acceleration``  (none)       tip acceleration ``[ax, ay]`` (m/s²) it starts with
==============  ===================  ====================================================

Without the two ``start_*`` keys the plan starts from rest (the usual case). With them
(the GUI writes them when the target is switched mid-motion, see
`skelarm.interactive.retarget`) the path gets a blend term that starts with the given
velocity and acceleration and fades to zero, with zero rate and acceleration, at
T/2 (`blended_path`): the new plan continues the motion in progress, then the
straight reach takes over and still ends exactly on the target at T.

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

from collections.abc import Sequence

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
    joint_references_along_lines,
    reference_grid,
    straight_line_path,
)
from skelarm_tasks_reaching.schedules import check_schedule, evaluate_schedule

__all__ = [
    "MULTI_TARGET_REACHING",
    "REACHING",
    "blended_path",
    "build_reaching_reference",
    "build_reaching_references",
    "multi_target_overlay",
    "reaching_overlay",
    "task_type_specs",
    "validate_multi_target_reaching",
    "validate_reaching",
]

DEFAULT_IK_METHOD = "lm_sugihara"
_START_KEYS = ("start_velocity", "start_acceleration")
_REACHING_KEYS = ("ik_method", *_START_KEYS)
_MULTI_TARGET_KEYS = ("targets", "active", "ik_method", *_START_KEYS)
Schedule = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(s, ṡ, s̈) of a schedule on a time grid."""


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
    for key in _START_KEYS:
        value = task.params.get(key)
        if value is not None and _vector2(value) is None:
            problems.append(
                Problem(("task", key), f"must be [x, y] (two finite numbers), got {value!r}")
            )
    try:
        check_schedule(task.schedule)
    except ConfigError as exc:
        problems += exc.problems
    return problems


def _vector2(value: object) -> np.ndarray | None:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return None
    array = np.array(value, dtype=np.float64)
    return array if np.all(np.isfinite(array)) else None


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
    """The joint reference of a reach: the straight tip path from ``skeleton``'s tip to the target.

    A plain reach (no ``start_*`` blend) is `joint_references_along_lines` of its one
    path, the function a study's batch of reaches calls too; a blended one, or one that
    fails there, goes through `joint_reference_from_tip_path`, which also says why.
    """
    target = task.require_target()
    times = reference_grid(task.duration, dt)
    method = str(task.params.get("ik_method", DEFAULT_IK_METHOD))
    v0, a0 = (task.params.get(key) for key in _START_KEYS)
    if v0 is None and a0 is None and skeleton.model.num_joints >= 2:
        try:
            (line,) = joint_references_along_lines(
                [skeleton.model],
                times,
                evaluate_schedule(task.schedule, times, task.duration),
                [skeleton.tip],
                [target],
                [skeleton.q],
                [method],
            )
        except ValueError:
            line = None  # reported below
        if line is not None:
            return line
    p, dp, ddp = straight_line_path(skeleton.tip, target, times, task.duration, task.schedule)
    if v0 is not None or a0 is not None:
        p, dp, ddp = blended_path(p, dp, ddp, times, task.duration / 2, v0, a0)
    return joint_reference_from_tip_path(
        skeleton, times, p, dp, ddp, ik_method=method, key_path=_target_path(task)
    )


def build_reaching_references(
    requests: Sequence[tuple[Task, Skeleton, float]],
) -> list[SampledJointReference | None]:
    """`build_reaching_reference` of many (task, skeleton, dt) at once, bit for bit.

    What a study builds before its runs (`TaskTypeSpec.reference_batch_builder`). The
    time grids and schedules are evaluated once per (duration, dt, schedule), and the
    reaches of one grid and joint count are one `joint_references_along_lines` call
    (the single builder's function: per path, the straight path, its IK and rates in
    one compiled pass, the paths shared out over the cores). A request this cannot
    batch (a blended start, a path that fails, a single joint) is None: build it with
    `build_reaching_reference`, which also reports why.
    """
    out: list[SampledJointReference | None] = [None] * len(requests)
    grids: dict[tuple[float, float, str], tuple[np.ndarray, Schedule]] = {}
    # (grid, joint count) -> the requests on it: (index, model, start tip, target, q0, method)
    pending: dict[tuple[tuple[float, float, str], int], list[tuple]] = {}
    for i, (task, skeleton, dt) in enumerate(requests):
        params = task.params
        if any(params.get(key) is not None for key in _START_KEYS):
            continue
        model = skeleton.model
        if model.num_joints < 2 or task.target is None:
            continue
        key = (float(task.duration), float(dt), str(task.schedule))
        if key not in grids:
            times = reference_grid(task.duration, dt)
            grids[key] = (times, evaluate_schedule(task.schedule, times, task.duration))
        method = str(params.get("ik_method", DEFAULT_IK_METHOD))
        pending.setdefault((key, model.num_joints), []).append(
            (i, model, skeleton.tip, task.target, skeleton.q, method)
        )
    for (key, _), members in pending.items():
        times, schedule = grids[key]
        columns = list(zip(*members, strict=True))
        try:
            built = joint_references_along_lines(
                columns[1],
                times,
                schedule,
                columns[2],
                columns[3],
                columns[4],
                columns[5],
                threads=None,
            )
        except ValueError:
            continue  # the single builder then reports the request at fault
        for i, reference in zip(columns[0], built, strict=True):
            out[i] = reference
    return out


def blended_path(
    p: np.ndarray,
    dp: np.ndarray,
    ddp: np.ndarray,
    times: np.ndarray,
    blend: float,
    velocity: object,
    acceleration: object,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The path (p, ṗ, p̈) plus c(t), the quintic with c(0) = 0, ċ(0) = velocity − ṗ(0),
    c̈(0) = acceleration − p̈(0) and c = ċ = c̈ = 0 from ``blend`` (s) on: the sum starts
    with the given velocity and acceleration (None: the path's own) and ends as the path."""
    v = np.zeros(2) if velocity is None else np.asarray(velocity, dtype=np.float64) - dp[0]
    a = np.zeros(2) if acceleration is None else np.asarray(acceleration, dtype=np.float64) - ddp[0]
    u = np.clip(np.asarray(times, dtype=np.float64) / blend, 0.0, 1.0)[:, None]
    inside = u < 1.0
    u2, u3 = u * u, u * u * u
    # Quintic Hermite basis: h1 has slope 1 at 0, h2 curvature 1; all else zero at 0 and 1.
    h1 = u - 6 * u3 + 8 * u3 * u - 3 * u3 * u2
    h1d = 1 - 18 * u2 + 32 * u3 - 15 * u3 * u
    h1dd = -36 * u + 96 * u2 - 60 * u3
    h2 = 0.5 * u2 - 1.5 * u3 + 1.5 * u3 * u - 0.5 * u3 * u2
    h2d = u - 4.5 * u2 + 6 * u3 - 2.5 * u3 * u
    h2dd = 1 - 9 * u + 18 * u2 - 10 * u3
    c = v * blend * h1 + a * blend**2 * h2
    dc = v * h1d + a * blend * h2d
    ddc = v / blend * h1dd + a * h2dd
    return p + c * inside, dp + dc * inside, ddp + ddc * inside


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
    reference_batch_builder=build_reaching_references,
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
    reference_batch_builder=build_reaching_references,
    overlay=multi_target_overlay,
    uses=("schedule",),
)
"""The ``multi_target_reaching`` task type record."""


def task_type_specs() -> list[TaskTypeSpec]:
    """Both task type records (what the plugin hook returns)."""
    return [REACHING, MULTI_TARGET_REACHING]
