"""The pluggy hook specifications of skelarm.

A plugin is any importable object (usually a module) with functions marked
``@skelarm.hookimpl`` whose names match the hooks below. An installed distribution
makes itself known through an entry point in the group ``skelarm``::

    [project.entry-points.skelarm]
    my_controllers = "my_package.plugin"

Every hook takes no arguments and returns a list of records (`skelarm.specs`). Each
plugin's hooks are called separately, so one that raises is reported and skipped
without affecting the others. A name two plugins provide is unusable until the user
disables one (`skelarm.plugins`). The built-in task types and controllers arrive through
exactly these hooks.
"""

from __future__ import annotations

from collections.abc import Sequence

import pluggy

from skelarm.specs import (
    BatchedMetricSpec,
    CommandSpec,
    ControllerSpec,
    CurveSpec,
    MetricSpec,
    ReferenceBuilderSpec,
    TaskTypeSpec,
)

__all__ = [
    "HOOK_NAMES",
    "hookimpl",
    "hookspec",
    "skelarm_batched_metrics",
    "skelarm_commands",
    "skelarm_controllers",
    "skelarm_curves",
    "skelarm_metrics",
    "skelarm_reference_builders",
    "skelarm_task_types",
]

PROJECT = "skelarm"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def skelarm_controllers() -> Sequence[ControllerSpec]:
    """Controller types this plugin provides. Called once when the registry loads.

    Example::

        @skelarm.hookimpl
        def skelarm_controllers():
            return [ControllerSpec("gravity_comp", build_gravity_comp,
                                   summary="τ = g(q)", defaults={})]
    """
    raise NotImplementedError


@hookspec
def skelarm_task_types() -> Sequence[TaskTypeSpec]:
    """Task types this plugin provides (parser/validator, joint-reference builder, overlay).

    Example::

        @skelarm.hookimpl
        def skelarm_task_types():
            return [TaskTypeSpec("hold", summary="hold the initial pose",
                                 reference_builder=build_hold_reference)]
    """
    raise NotImplementedError


@hookspec
def skelarm_reference_builders() -> Sequence[ReferenceBuilderSpec]:
    """Joint-reference builders for task types defined elsewhere (they replace the
    task type's own builder; one two plugins provide for the same task type is
    ambiguous: unusable until the user disables one).

    Example::

        @skelarm.hookimpl
        def skelarm_reference_builders():
            return [ReferenceBuilderSpec("reaching", build_joint_space_reach)]
    """
    raise NotImplementedError


@hookspec
def skelarm_curves() -> Sequence[CurveSpec]:
    """Closed curves for periodic tasks (``[task] curve = "<name>"``).

    Example::

        @skelarm.hookimpl
        def skelarm_curves():
            return [CurveSpec("square_ish", evaluate_square_ish, defaults={"size": 0.3})]
    """
    raise NotImplementedError


@hookspec
def skelarm_commands() -> Sequence[CommandSpec]:
    """Extra ``skelarm`` subcommands.

    Example::

        @skelarm.hookimpl
        def skelarm_commands():
            return [CommandSpec("sweep", "run a gain sweep", configure=add_args, run=run_sweep)]
    """
    raise NotImplementedError


@hookspec
def skelarm_metrics() -> Sequence[MetricSpec]:
    """Metrics computed from a finished run's log (printed by ``skelarm run`` and ``info``).

    Example::

        @skelarm.hookimpl
        def skelarm_metrics():
            return [MetricSpec("effort", lambda log, task: {"mean_abs_tau": ...})]
    """
    raise NotImplementedError


@hookspec
def skelarm_batched_metrics() -> Sequence[BatchedMetricSpec]:
    """Metric sets computed for many finished runs at once (used by studies).

    Each record names a metric set of `skelarm_metrics` (usually the same plugin's) and
    computes it for a `skelarm.specs.RunBatch` — the runs' channels as arrays with the
    run axis last — in one vectorised or compiled pass. Each run's values must equal the
    per-run ``compute(log, task)`` (exactly, or within 1e-12 for floats). A metric set
    without a batched record is computed run by run, so this hook is only about speed.

    Example::

        @skelarm.hookimpl
        def skelarm_batched_metrics():
            return [BatchedMetricSpec("effort", lambda batch, tasks: {
                "mean_abs_tau": abs(batch.tau).mean(axis=(0, 1)).tolist()})]
    """
    raise NotImplementedError


HOOK_NAMES = (
    "skelarm_controllers",
    "skelarm_task_types",
    "skelarm_reference_builders",
    "skelarm_curves",
    "skelarm_commands",
    "skelarm_metrics",
    "skelarm_batched_metrics",
)
"""Every hook, in the order the registry calls them."""
