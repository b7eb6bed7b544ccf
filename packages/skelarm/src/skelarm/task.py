"""The ``[task]`` and ``[simulator]`` tables as objects: `Task`, `Target`, `Simulator`.

The kernel parses the keys every task shares — ``type``, ``target``, ``duration``,
``schedule`` — and keeps every other key on ``task.params`` for the task type's
plugin to validate. Targets are ``[x, y]`` or ``{ pos = [x, y], label, color,
tolerance }``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.config import (
    ConfigError,
    NonNegative,
    Positive,
    Problem,
    SimulatorConfig,
    Vec2,
    structure,
)

if TYPE_CHECKING:
    from skelarm.control import JointReference
    from skelarm.model import Skeleton

__all__ = [
    "COMMON_TASK_KEYS",
    "DEFAULT_DURATION",
    "DEFAULT_SCHEDULE",
    "Simulator",
    "Target",
    "Task",
    "active_target_index",
    "apply_active_target",
    "multi_target_specs",
    "parse_simulator",
    "parse_target",
    "parse_task",
    "task_duration_given",
]

DEFAULT_DURATION = 2.0
DEFAULT_SCHEDULE = "minimum_jerk"
COMMON_TASK_KEYS = ("type", "target", "duration", "schedule")
SIMULATOR_ONLY_KEYS = ("dt", "enforce_limits", "gravity", "friction")


@attrs.frozen(eq=False)
class Target:
    """A point to reach (m), with an optional tolerance radius (m) and display hints."""

    pos: NDArray[np.float64] = attrs.field(converter=lambda v: np.array(v, dtype=float).reshape(2))
    label: str | None = None
    color: str = "purple"
    tolerance: float | None = None

    def to_config(self) -> dict[str, Any]:
        """The target as a config table (for exports)."""
        table: dict[str, Any] = {"pos": self.pos.tolist(), "color": self.color}
        if self.label is not None:
            table["label"] = self.label
        if self.tolerance is not None:
            table["tolerance"] = self.tolerance
        return table


@attrs.frozen
class _TargetTable:
    pos: Vec2
    label: str | None = None
    color: str = "purple"
    tolerance: NonNegative | None = None


def parse_target(value: Any, path: tuple[str | int, ...] = ("task", "target")) -> Target:
    """Parse ``[x, y]`` or ``{ pos, label, color, tolerance }``; errors name ``path``."""
    if isinstance(value, Mapping):
        table = structure(value, _TargetTable, path=path)
        return Target(table.pos, table.label, table.color, table.tolerance)
    if isinstance(value, Sequence) and not isinstance(value, str):
        return Target(structure(value, Vec2, path=path))
    raise ConfigError([Problem(path, f"must be [x, y] or a table with pos, got {value!r}")])


@attrs.frozen
class _CommonTaskKeys:
    type: str
    duration: Positive | None = None
    schedule: str = DEFAULT_SCHEDULE


@attrs.frozen(eq=False)
class Task:
    """A parsed ``[task]`` table.

    Attributes:
        type: the registered task type.
        target: the target, when the task has one.
        duration: run length (s).
        schedule: time-scaling schedule name (used by the task types that shape motion).
        params: every task-specific key of the table, as given (after the task type's
            ``prepare`` step, e.g. with reference samples inlined).
        reference_builder: the registry's joint-reference builder for this type.
    """

    type: str
    target: Target | None = None
    duration: float = DEFAULT_DURATION
    schedule: str = DEFAULT_SCHEDULE
    params: Mapping[str, Any] = attrs.field(factory=dict)
    reference_builder: Callable[[Task, Skeleton, float], JointReference] | None = attrs.field(
        default=None, repr=False
    )

    def require_target(self) -> NDArray[np.float64]:
        """The target position (2,); a `ConfigError` naming ``[task].target`` when absent."""
        if self.target is None:
            raise ConfigError(
                [Problem(("task", "target"), f"is required by task type {self.type!r}")]
            )
        return self.target.pos.copy()

    def joint_reference(self, skeleton: Skeleton, dt: float) -> JointReference:
        """The joint reference q_r(t) this task asks of a tracker, starting at ``skeleton``'s pose."""
        if self.reference_builder is None:
            raise ConfigError(
                [Problem(("task", "type"), f"{self.type!r} provides no joint reference to track")]
            )
        return self.reference_builder(self, skeleton, dt)

    def with_target(self, target: Target | ArrayLike) -> Task:
        """A copy aimed at another target (a `Target` or a position)."""
        if not isinstance(target, Target):
            old = self.target
            target = Target(target) if old is None else attrs.evolve(old, pos=target)
        return attrs.evolve(self, target=target)


def parse_task(table: Any) -> tuple[Task, list[Problem]]:
    """Parse the shared keys of a ``[task]`` table; the rest go to ``params``.

    Returns the task (None-free defaults filled in) and the problems found; the
    caller adds the task type's own checks and raises.
    """
    problems: list[Problem] = []
    if not isinstance(table, Mapping):
        return Task(type="?"), [Problem(("task",), f"must be a table, got {table!r}")]
    for key in SIMULATOR_ONLY_KEYS:
        if key in table:
            problems.append(Problem(("task", key), "has moved to the [simulator] table"))
    common = {k: table[k] for k in ("type", "duration", "schedule") if k in table}
    parsed: _CommonTaskKeys | None = None
    try:
        parsed = structure(common, _CommonTaskKeys, path=("task",))
    except ConfigError as exc:
        problems += exc.problems
    target = None
    if "target" in table:
        try:
            target = parse_target(table["target"])
        except ConfigError as exc:
            problems += exc.problems
    params = {
        k: copy.deepcopy(v)
        for k, v in table.items()
        if k not in COMMON_TASK_KEYS and k not in SIMULATOR_ONLY_KEYS
    }
    task = Task(
        type=parsed.type if parsed else str(table.get("type", "?")),
        target=target,
        duration=(parsed.duration if parsed and parsed.duration is not None else DEFAULT_DURATION),
        schedule=parsed.schedule if parsed else DEFAULT_SCHEDULE,
        params=params,
    )
    return task, problems


def task_duration_given(table: Mapping[str, Any]) -> bool:
    """Whether the ``[task]`` table sets ``duration`` itself (task types may default it)."""
    return "duration" in table


@attrs.frozen(eq=False)
class Simulator:
    """The ``[simulator]`` table: step ``dt`` (s), hard stops, gravity (m/s²), friction
    (N·m·s/rad), ``duration``: the run length when it should differ from the task's
    (None: run for ``[task].duration``), the ``integrator`` and how enforced
    ``limits`` act (see `skelarm.integrators`)."""

    dt: float = 0.002
    enforce_limits: bool = True
    gravity: NDArray[np.float64] = attrs.field(
        default=(0.0, 0.0), converter=lambda v: np.array(v, dtype=float).reshape(2)
    )
    friction: float | tuple[float, ...] = 0.0
    duration: float | None = None
    integrator: str = "semi_implicit_euler"
    limits: str = "clamp"


def parse_simulator(table: Any, num_joints: int | None = None) -> Simulator:
    """Validate ``[simulator]`` (a per-joint friction list must have one value per joint)."""
    parsed = structure(table if table is not None else {}, SimulatorConfig, path=("simulator",))
    friction = parsed.friction
    if isinstance(friction, tuple) and num_joints is not None and len(friction) != num_joints:
        raise ConfigError(
            [
                Problem(
                    ("simulator", "friction"),
                    f"needs one value or {num_joints} (one per joint), got {len(friction)}",
                )
            ]
        )
    return Simulator(
        parsed.dt,
        parsed.enforce_limits,
        parsed.gravity,
        friction,  # type: ignore[arg-type]
        parsed.duration,
        parsed.integrator,
        parsed.limits,
    )


# --------------------------------------------------------------------------------------
# Multi-target tasks: ``targets = [...]`` and ``active = i``
# --------------------------------------------------------------------------------------
def multi_target_specs(task: Task) -> list[Target]:
    """The parsed ``targets`` list of a multi-target task (each ``[x, y]`` or a table)."""
    raw = task.params.get("targets")
    if not isinstance(raw, list) or not raw:
        raise ConfigError([Problem(("task", "targets"), "must be a non-empty list of targets")])
    problems: list[Problem] = []
    targets: list[Target] = []
    for i, item in enumerate(raw):
        try:
            targets.append(parse_target(item, ("task", "targets", i)))
        except ConfigError as exc:
            problems += exc.problems
    if problems:
        raise ConfigError(problems)
    return targets


def active_target_index(task: Task) -> int:
    """The validated ``active`` index (default 0) into ``targets``."""
    count = len(multi_target_specs(task))
    active = task.params.get("active", 0)
    if isinstance(active, bool) or not isinstance(active, int):
        raise ConfigError([Problem(("task", "active"), f"must be an integer, got {active!r}")])
    if not 0 <= active < count:
        raise ConfigError(
            [
                Problem(
                    ("task", "active"),
                    f"is {active}, out of range for {count} targets (0..{count - 1})",
                )
            ]
        )
    return active


def apply_active_target(config: Mapping[str, Any], index: int) -> dict[str, Any]:
    """A copy of a scenario config with ``[task].active = index``."""
    new = copy.deepcopy(dict(config))
    task = dict(new.get("task", {}))
    task["active"] = int(index)
    new["task"] = task
    return new
