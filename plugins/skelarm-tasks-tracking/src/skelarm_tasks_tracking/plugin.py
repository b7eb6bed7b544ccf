"""The skelarm plugin of this distribution (entry point ``tasks_tracking``).

Registers the task types ``periodic_curve``, ``trajectory_tracking`` and
``joint_trajectory_tracking``, the five built-in curves and the ``tracking`` metrics.
"""

from __future__ import annotations

from collections.abc import Sequence

import skelarm
from skelarm import CurveSpec, MetricSpec, TaskTypeSpec
from skelarm_tasks_tracking import periodic, tracking
from skelarm_tasks_tracking.curves import BUILTIN_CURVES
from skelarm_tasks_tracking.metrics import TRACKING_TASK_TYPES, TRACKING_UNITS, tracking_metrics

__all__ = ["skelarm_curves", "skelarm_metrics", "skelarm_task_types"]


@skelarm.hookimpl
def skelarm_task_types() -> Sequence[TaskTypeSpec]:
    """The three tracking task types."""
    return [
        TaskTypeSpec(
            "periodic_curve",
            summary="trace a closed curve (circle, ellipse, lemniscate, rose, …) period after period",
            validate=periodic.validate_periodic,
            reference_builder=periodic.build_periodic_reference,
            initial_pose=periodic.periodic_initial_pose,
            overlay=periodic.periodic_overlay,
            uses=(),
        ),
        TaskTypeSpec(
            "trajectory_tracking",
            summary="follow the tip path of a recorded run (.sklog.npz), converted by IK",
            prepare=tracking.preparer(tracking.TIP_CHANNEL),
            validate=tracking.validator(tracking.TIP_CHANNEL),
            reference_builder=tracking.build_tip_tracking_reference,
            initial_pose=tracking.tip_tracking_initial_pose,
            overlay=tracking.tip_tracking_overlay,
            uses=(),
        ),
        TaskTypeSpec(
            "joint_trajectory_tracking",
            summary="follow the joint angles q of a recorded run (.sklog.npz)",
            prepare=tracking.preparer(tracking.JOINT_CHANNEL),
            validate=tracking.validator(tracking.JOINT_CHANNEL),
            reference_builder=tracking.build_joint_tracking_reference,
            initial_pose=tracking.joint_tracking_initial_pose,
            overlay=tracking.joint_tracking_overlay,
            uses=(),
        ),
    ]


@skelarm.hookimpl
def skelarm_curves() -> Sequence[CurveSpec]:
    """circle, ellipse, lemniscate, vertical_lemniscate, rose."""
    return list(BUILTIN_CURVES)


@skelarm.hookimpl
def skelarm_metrics() -> Sequence[MetricSpec]:
    """Tip tracking error against the task's path."""
    return [
        MetricSpec(
            "tracking",
            tracking_metrics,
            task_types=TRACKING_TASK_TYPES,
            summary="RMS, maximum and final tip distance from the reference path (m)",
            metrics=TRACKING_UNITS,
        )
    ]
