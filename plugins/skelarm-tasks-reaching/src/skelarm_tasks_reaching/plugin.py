"""The skelarm plugin module of skelarm-tasks-reaching (entry point ``tasks_reaching``)."""

from __future__ import annotations

from skelarm import BatchedMetricSpec, MetricSpec, TaskTypeSpec, hookimpl
from skelarm_tasks_reaching.metrics import REACH_METRICS, REACH_METRICS_BATCH
from skelarm_tasks_reaching.tasks import task_type_specs


@hookimpl
def skelarm_task_types() -> list[TaskTypeSpec]:
    """``reaching`` and ``multi_target_reaching``."""
    return task_type_specs()


@hookimpl
def skelarm_metrics() -> list[MetricSpec]:
    """The ``reach`` metrics."""
    return [REACH_METRICS]


@hookimpl
def skelarm_batched_metrics() -> list[BatchedMetricSpec]:
    """The ``reach`` metrics of many runs at once (used by studies)."""
    return [REACH_METRICS_BATCH]
