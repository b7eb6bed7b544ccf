"""The ``[task]`` and ``[simulator]`` tables as objects: `Task`, `Target`, `Simulator`.

The kernel parses the keys every task shares — ``type``, ``target``, ``duration``,
``schedule`` — and keeps every other key on ``task.params`` for the task type's
plugin to validate. Targets are ``[x, y]`` or ``{ pos = [x, y], label, color,
tolerance }``; the target's position, label, colour and tolerance become the task's
``target``, ``label``, ``color`` and ``tolerance``.

A task type may declare which of the optional shared keys it reads
(`TaskTypeSpec.uses`); any other one in the table is an error naming the key, not
silently dropped.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.colors import color_problem
from skelarm.config import (
    ConfigError,
    NonNegative,
    Positive,
    Problem,
    SimulatorConfig,
    Vec2,
    load_toml,
    structure,
)
from skelarm.plainfields import set_plain
from skelarm.tomlio import copy_data

if TYPE_CHECKING:
    from skelarm.control import JointReference
    from skelarm.model import Skeleton
    from skelarm.plugins import Registry

__all__ = [
    "COMMON_TASK_KEYS",
    "DEFAULT_DURATION",
    "DEFAULT_SCHEDULE",
    "OPTIONAL_SHARED_KEYS",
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
    "task_from_table",
    "with_active_target",
]

DEFAULT_DURATION = 2.0
DEFAULT_SCHEDULE = "minimum_jerk"
COMMON_TASK_KEYS = ("type", "target", "duration", "schedule")
OPTIONAL_SHARED_KEYS = ("target", "schedule")
"""Shared ``[task]`` keys a task type may not use (`TaskTypeSpec.uses`)."""
SIMULATOR_ONLY_KEYS = ("dt", "enforce_limits", "gravity", "friction")


def _point(value: ArrayLike) -> NDArray[np.float64]:
    try:
        point = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):  # a string, a ragged list…
        point = np.empty(0)
    if point.size != 2:  # Task(…, target=[1, 2, 3]) from code: say so, not "cannot reshape"
        raise ConfigError(
            [Problem(("task", "target"), f"must be two numbers [x, y] (m), got {value!r}")]
        )
    return point.reshape(2)


def _optional_point(value: ArrayLike | None) -> NDArray[np.float64] | None:
    return None if value is None else _point(value)


class Target(NamedTuple):
    """A point to reach: ``(pos, label, color, tolerance)`` — position (m), display
    label and colour, success radius (m; None: no success criterion)."""

    pos: NDArray[np.float64]
    label: str | None = None
    color: str = "purple"
    tolerance: float | None = None

    def to_config(self) -> dict[str, Any]:
        """The target as a config table (for exports)."""
        table: dict[str, Any] = {"pos": [float(v) for v in self.pos], "color": self.color}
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
        why = color_problem(table.color)
        if why is not None:
            raise ConfigError([Problem((*path, "color"), why)])
        return Target(_point(table.pos), table.label, table.color, table.tolerance)
    if isinstance(value, Sequence) and not isinstance(value, str):
        return Target(_point(structure(value, Vec2, path=path)))
    raise ConfigError([Problem(path, f"must be [x, y] or a table with pos, got {value!r}")])


@attrs.frozen
class _CommonTaskKeys:
    type: str
    duration: Positive | None = None
    schedule: str = DEFAULT_SCHEDULE


@attrs.define(eq=False)
class Task:
    """A parsed ``[task]`` table.

    Attributes:
        type: the registered task type.
        target: the endpoint goal, a float64 array (2,) in m, or None.
        label, color: how viewers mark the target (an SVG/Qt colour name or ``#rrggbb``).
        tolerance: success radius around the target (m); None: no success criterion,
            so nothing reports the reach as reached or failed.
        duration: run length (s).
        schedule: time-scaling schedule name (used by the task types that shape motion).
        params: every other key of the table, as given (after the task type's
            ``prepare`` step, e.g. with reference samples inlined).
        reference_builder: the registry's joint-reference builder for this type
            (``builder(task, skeleton, dt)``).
    """

    type: str
    target: NDArray[np.float64] | None = attrs.field(default=None, converter=_optional_point)
    label: str | None = None
    color: str = attrs.field(default="purple")
    tolerance: float | None = None
    duration: float = DEFAULT_DURATION
    schedule: str = DEFAULT_SCHEDULE
    params: dict[str, Any] = attrs.field(factory=dict, converter=dict)
    reference_builder: Callable[[Task, Skeleton, float], JointReference] | None = attrs.field(
        default=None, repr=False, kw_only=True
    )

    @color.validator
    def _check_color(self, attribute: Any, value: str) -> None:
        why = color_problem(value)
        if why is not None:
            raise ConfigError([Problem(("task", "target", "color"), why)])

    @classmethod
    def from_dict(
        cls,
        section: Mapping[str, Any],
        *,
        registry: Registry | None = None,
        base_dir: str | Path | None = None,
        source: str | None = None,
    ) -> Task:
        """The task a ``[task]`` mapping describes, checked by its (registered) task type.

        Raises `ConfigError` (a `ValueError`) listing every problem: a missing or
        unregistered ``type`` (with the valid ones), ``dt``/``enforce_limits`` here,
        a missing or malformed target, keys the task type does not use, …
        """
        from skelarm.plugins import get_registry

        task, problems, _ = task_from_table(
            section, registry or get_registry(), Path(base_dir) if base_dir else None
        )
        if task is None:
            raise ConfigError(problems, source)
        return task

    @classmethod
    def from_toml(cls, path: str | Path, *, registry: Registry | None = None) -> Task:
        """The ``[task]`` table of the TOML file ``path``, through `from_dict`."""
        path = Path(path)
        data = load_toml(path)
        section = data.get("task")
        if not isinstance(section, Mapping):
            raise ConfigError([Problem(("task",), "is required (a [task] table)")], str(path))
        return cls.from_dict(section, registry=registry, base_dir=path.parent, source=str(path))

    @property
    def target_spec(self) -> Target | None:
        """The target with its label, colour and tolerance (None without a target)."""
        if self.target is None:
            return None
        return Target(self.target.copy(), self.label, self.color, self.tolerance)

    def require_target(self) -> NDArray[np.float64]:
        """The target position (2,); a `ConfigError` (`ValueError`) at ``[task].target``
        when this task has none but a controller needs one."""
        if self.target is None:
            raise ConfigError(
                [
                    Problem(
                        ("task", "target"),
                        f"is required: task type {self.type!r} has no target, "
                        "but the controller needs one",
                    )
                ]
            )
        return self.target.copy()

    def joint_reference(self, skeleton: Skeleton, dt: float) -> JointReference:
        """The joint reference q_r(t) this task asks of a tracker, starting at ``skeleton``'s pose.

        A task built in code (``Task("reaching", target=…)``, not `from_dict`) uses the
        default registry's builder for its type, as a parsed one does its registry's.
        """
        builder = self.reference_builder
        if builder is None:
            from skelarm.plugins import get_registry  # plugins imports this module

            builder = get_registry().reference_builder(self.type)
        if builder is None:
            raise ConfigError(
                [Problem(("task", "type"), f"{self.type!r} provides no joint reference to track")]
            )
        return builder(self, skeleton, dt)

    def with_target(self, target: Target | ArrayLike) -> Task:
        """A copy aimed at another target (a `Target`, or a position keeping the label,
        colour and tolerance)."""
        if isinstance(target, Target):
            return attrs.evolve(
                self,
                target=target.pos,
                label=target.label,
                color=target.color,
                tolerance=target.tolerance,
            )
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
        k: copy_data(v)
        for k, v in table.items()
        if k not in COMMON_TASK_KEYS and k not in SIMULATOR_ONLY_KEYS
    }
    aim: dict[str, Any] = {}
    if target is not None:  # as `Task.with_target` aims it, made at once
        aim = {
            "target": target.pos,
            "label": target.label,
            "color": target.color,
            "tolerance": target.tolerance,
        }
    task = Task(
        type=parsed.type if parsed else str(table.get("type", "?")),
        duration=(parsed.duration if parsed and parsed.duration is not None else DEFAULT_DURATION),
        schedule=parsed.schedule if parsed else DEFAULT_SCHEDULE,
        params=params,
        **aim,
    )
    return task, problems


def task_from_table(
    table: Any, registry: Registry, base_dir: Path | None
) -> tuple[Task | None, list[Problem], Any]:
    """Parse and check a ``[task]`` table with its registered task type.

    Returns ``(task or None, problems, table)``: the table as the task type prepared
    it (e.g. reference samples inlined), for the embedded config.
    """
    problems: list[Problem] = []
    kind = table.get("type") if isinstance(table, Mapping) else None
    spec = None
    if kind is None and isinstance(table, Mapping):
        problems.append(Problem(("task", "type"), "is required"))
    elif isinstance(kind, str):
        try:
            spec = registry.task_type(kind)
        except ConfigError as exc:
            problems += exc.problems
    if spec is not None and spec.uses is not None:
        for key in OPTIONAL_SHARED_KEYS:
            if key in table and key not in spec.uses:
                problems.append(Problem(("task", key), f"is not used by {spec.name!r}; remove it"))
    if spec is not None and spec.prepare is not None and not problems:
        try:
            table = spec.prepare(dict(table), base_dir)
        except ConfigError as exc:
            return None, problems + list(exc.problems), table
    task, task_problems = parse_task(table)
    problems += task_problems
    if spec is None or problems:
        return None, problems, table
    try:
        set_plain(task, reference_builder=registry.reference_builder(spec.name))
    except ConfigError as exc:
        return None, problems + list(exc.problems), table
    if spec.requires_target and task.target is None:
        problems.append(Problem(("task", "target"), f"is required by task type {spec.name!r}"))
    if spec.validate is not None and not problems:
        given = task_duration_given(table)
        try:
            validated = spec.validate(task)
        except ConfigError as exc:
            problems += exc.problems
        else:
            # A task type may default the duration (e.g. to its reference's length);
            # an explicit [task].duration always wins (the task itself, returned, has it).
            if given and validated is not task:
                validated = attrs.evolve(validated, duration=task.duration)
            task = validated
    return (None if problems else task), problems, table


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

    @classmethod
    def from_dict(cls, section: Mapping[str, Any] | None) -> Simulator:
        """The simulator a ``[simulator]`` mapping describes (defaults for absent keys);
        a bad value or an unknown key is a `ConfigError` (a `ValueError`) naming it."""
        return parse_simulator(section)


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
    """The ``targets`` list of a multi-target task as ``(pos, label, color, tolerance)``
    tuples (`Target`); a `ConfigError` without a non-empty list or for a bad entry."""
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


def apply_active_target(task: Task) -> None:
    """Aim ``task`` at its active candidate: set ``target``, ``label``, ``color`` and
    ``tolerance`` from ``targets[active]`` (a `ConfigError` when out of range)."""
    pos, label, color, tolerance = multi_target_specs(task)[active_target_index(task)]
    task.target, task.label, task.color, task.tolerance = pos, label, color, tolerance


def with_active_target(config: Mapping[str, Any], index: int) -> dict[str, Any]:
    """A copy of a scenario config with ``[task].active = index``."""
    new = copy.deepcopy(dict(config))
    task = dict(new.get("task", {}))
    task["active"] = int(index)
    new["task"] = task
    return new
