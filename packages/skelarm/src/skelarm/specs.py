"""The small frozen records that plugins hand to skelarm through its hooks.

Each hook in `skelarm.hookspecs` returns a list of one of these. A record names a
thing (a controller type, a task type, a curve, a command, a metric set) and the
callables that implement it; the registry adds the providing distribution.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from skelarm.control import Controller, JointReference
    from skelarm.model import Skeleton
    from skelarm.recording import StateLog
    from skelarm.task import Task

__all__ = [
    "BatchedMetricSpec",
    "CommandSpec",
    "ControllerSpec",
    "CurveSpec",
    "MetricSpec",
    "Overlay",
    "PathMarker",
    "ReferenceBuilderSpec",
    "RunBatch",
    "TargetMarker",
    "TaskTypeSpec",
]

ControllerBuilder = Callable[[dict[str, Any], "Skeleton", "Task"], "Controller"]
"""``builder(params, skeleton, task) -> Controller``; ``params`` is the ``[controller]``
table without ``type``, plus what the kernel injects from ``[simulator]``:
``params["dt"]`` (the step), ``params["gravity"]`` ([gx, gy]) and ``params["friction"]``
(scalar or per joint), so model-based laws can compensate the plant exactly."""

ReferenceBuilder = Callable[["Task", "Skeleton", float], "JointReference"]
"""``builder(task, skeleton, dt) -> JointReference`` from the arm's initial state (the hook
form: it may sample on the controller's step ``dt``). The runtime
`skelarm.register_reference_builder` takes the two-argument ``builder(skeleton, task)``."""


ReferenceBatchBuilder = Callable[
    [Sequence[tuple["Task", "Skeleton", float]]], Sequence["JointReference | None"]
]
"""``batch(requests) -> references``: a `ReferenceBuilder` for many ``(task, skeleton,
dt)`` at once; None for a request it leaves to the single builder."""


def _names(value: Sequence[str]) -> tuple[str, ...]:
    return tuple(str(v) for v in value)


def _frozen_mapping(value: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return dict(value or {})


def _declared_metrics(value: Mapping[str, str] | None) -> Mapping[str, str] | None:
    """A metric set's declared {metric: unit} (None: not declared), checked and copied."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise TypeError(f"metrics must be a mapping {{name: unit}} or None, got {value!r}")
    declared: dict[str, str] = {}
    for name, unit in value.items():
        if not isinstance(name, str) or not isinstance(unit, str):
            raise TypeError(
                f"metrics maps metric names to unit strings ('' for none), got {name!r}: {unit!r}"
            )
        declared[name] = unit
    return declared


@attrs.frozen
class ControllerSpec:
    """A controller type.

    Attributes:
        name: the ``[controller].type`` value, e.g. ``"computed_torque"``.
        builder: ``builder(params, skeleton, task) -> Controller``.
        summary: one line for ``skelarm plugins``.
        defaults: the default value of every key the controller reads (for docs and
            the ``plugins`` listing; the builder applies them itself).
        deterministic: re-running gives bit-identical channels (apart from the
            ``volatile_channels``); False means only close agreement is expected.
        volatile_channels: channels that legitimately differ between identical runs,
            such as wall-clock solve times; re-run checks skip them.
    """

    name: str
    builder: ControllerBuilder
    summary: str = ""
    defaults: Mapping[str, Any] = attrs.field(factory=dict, converter=_frozen_mapping)
    deterministic: bool = True
    volatile_channels: tuple[str, ...] = attrs.field(default=(), converter=_names)


@attrs.frozen
class TaskTypeSpec:
    """A task type.

    Attributes:
        name: the ``[task].type`` value.
        summary: one line for ``skelarm plugins``.
        prepare: ``prepare(table, base_dir) -> table``: rewrite the raw ``[task]`` table
            before parsing, e.g. inline the samples of a reference file so the
            embedded config needs no external file. Raises `ConfigError`.
        validate: ``validate(task) -> task``: check the task-specific keys in
            ``task.params`` (raise `ConfigError` with key paths under ``("task",)``) and
            return the task, possibly completed (``attrs.evolve``).
        reference_builder: ``builder(task, skeleton, dt) -> JointReference`` for
            controllers that track a joint reference.
        reference_batch_builder: ``batch([(task, skeleton, dt), …]) -> [JointReference
            or None, …]``: ``reference_builder`` for many requests at once (a study
            builds every run's reference with it before the runs), each result bit for
            bit the single builder's; None for a request it leaves to the single
            builder. Used only while ``reference_builder`` is the task type's own.
        initial_pose: ``initial_pose(task, skeleton) -> q, (q, dq) or None``: a pose
            (rad), optionally with joint velocities (rad/s), to start from instead of
            ``[initial]`` (e.g. on the path's first point, moving with it).
        overlay: ``overlay(task, skeleton) -> Overlay``: what viewers draw over the arm.
        requires_target: ``[task].target`` must be given.
        uses: which optional shared ``[task]`` keys (``"target"``, ``"schedule"``) this
            type reads; any other one in the table is an error naming it. None (the
            default): accept both, as a type that does not say cannot be checked.
    """

    name: str
    summary: str = ""
    prepare: Callable[[dict[str, Any], Any], dict[str, Any]] | None = None
    validate: Callable[[Task], Task] | None = None
    reference_builder: ReferenceBuilder | None = None
    reference_batch_builder: ReferenceBatchBuilder | None = None
    initial_pose: Callable[[Task, Skeleton], Any] | None = None
    overlay: Callable[[Task, Skeleton], Overlay] | None = None
    requires_target: bool = False
    uses: tuple[str, ...] | None = attrs.field(
        default=None, converter=lambda v: None if v is None else tuple(v)
    )


@attrs.frozen
class ReferenceBuilderSpec:
    """A joint-reference builder for an existing task type (overrides the task type's own)."""

    task_type: str
    builder: ReferenceBuilder


@attrs.frozen
class CurveSpec:
    """A closed planar curve for periodic tasks.

    ``evaluate(theta, **params)`` returns ``(p, dp_dtheta, d2p_dtheta2)``, each of shape
    ``theta.shape + (2,)``, for the curve centred at the origin (the task adds its
    ``center``); ``theta`` runs over [0, 2π) once per period.
    """

    name: str
    evaluate: Callable[..., tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]
    defaults: Mapping[str, float] = attrs.field(factory=dict, converter=_frozen_mapping)
    summary: str = ""


@attrs.frozen
class CommandSpec:
    """A ``skelarm`` subcommand: ``configure(parser)`` adds arguments, ``run(args)`` returns the exit code."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


@attrs.frozen
class MetricSpec:
    """Metrics computed from a finished run: ``compute(log, task) -> {name: value}``.

    ``task_types`` limits them to some task types (None: every task).

    ``metrics`` declares, ahead of any run, the names ``compute`` returns and their
    units: ``{"final_tip_error": "m", "reached": ""}`` ("" for a ratio, a count or a
    boolean). With it a ``skelarm study --plot SET.NAME`` naming no metric of the set
    is refused before the study runs, and plots and ``skelarm run`` show the units.
    None (the default): not declared, the names are known once computed. A
    declaration must list exactly the names ``compute`` returns, for every task.
    """

    name: str
    compute: Callable[[StateLog, Task], Mapping[str, float | int | bool | None]]
    task_types: tuple[str, ...] | None = attrs.field(
        default=None, converter=lambda v: None if v is None else tuple(v)
    )
    summary: str = ""
    metrics: Mapping[str, str] | None = attrs.field(default=None, converter=_declared_metrics)


@attrs.frozen(eq=False)
class RunBatch:
    """Many finished runs of one length, as arrays with the run axis last.

    What a batched metric set reads: ``time[:, a]`` (K,) and ``tip[:, :, a]`` (K, 2)
    are run ``a``'s channels as its log holds them (``log.time``, ``log["tip"]``), so
    ``q``/``dq``/``tau`` are (K, n, A). ``models[a]`` is run ``a``'s arm
    (`skelarm.ArmModel`, as ``ArmModel.from_dict(log.geometry)`` gives it) and
    ``channels`` the controller's extra channels, (K, A) or (K, width, A).
    """

    time: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tau: NDArray[np.float64]
    tip: NDArray[np.float64]
    models: Sequence[Any]
    channels: Mapping[str, NDArray[np.float64]] = attrs.field(factory=dict)

    @property
    def runs(self) -> int:
        """Number of runs A."""
        return int(self.time.shape[-1])


BatchedMetricValues = Mapping[str, Sequence[float | int | bool | None]]
"""{metric name: one value per run of the batch}."""


@attrs.frozen
class BatchedMetricSpec:
    """The metric set ``name`` (a `MetricSpec` of the same name) for many runs at once:
    ``compute(batch, tasks) -> {name: [value per run]}``.

    ``batch`` is a `RunBatch` and ``tasks[a]`` run ``a``'s task. Each run's values must
    be those ``MetricSpec.compute(log, task)`` gives for that run's log (exactly, or
    within 1e-12 for floats): a study uses this instead of the per-run computation.

    ``metrics``: the names and units ``compute`` returns, as `MetricSpec.metrics` (None:
    not declared; the `MetricSpec`'s declaration, when it has one, is the set's).
    """

    name: str
    compute: Callable[[RunBatch, Sequence[Task]], BatchedMetricValues]
    summary: str = ""
    metrics: Mapping[str, str] | None = attrs.field(default=None, converter=_declared_metrics)


# --------------------------------------------------------------------------------------
# What a viewer draws over the arm (built by a task type's ``overlay`` callable)
# --------------------------------------------------------------------------------------
@attrs.frozen
class TargetMarker:
    """A target: a ring of radius ``tolerance`` (m) at ``pos``; inactive ones are drawn dashed."""

    pos: tuple[float, float] = attrs.field(converter=lambda v: (float(v[0]), float(v[1])))
    tolerance: float | None = None
    color: str = "purple"
    label: str | None = None
    active: bool = True


@attrs.frozen(eq=False)
class PathMarker:
    """A polyline (K, 2) in metres, e.g. a planned path or a curve to trace."""

    points: NDArray[np.float64] = attrs.field(converter=lambda v: np.asarray(v, dtype=float))
    color: str = "gray"
    style: str = "dashed"
    label: str | None = None
    closed: bool = False


@attrs.frozen(eq=False)
class Overlay:
    """Everything task-specific a viewer draws: targets and paths."""

    targets: Sequence[TargetMarker] = ()
    paths: Sequence[PathMarker] = ()
