"""skelarm-tasks-reaching: the ``reaching`` and ``multi_target_reaching`` task types.

Also the time-scaling schedules (`evaluate_schedule`), the task-space → joint-space
reference builder that other task plugins reuse (`joint_reference_from_tip_path`) and
the reach metrics (`reach_metrics`). Registered with skelarm through the entry point
``tasks_reaching`` (module `skelarm_tasks_reaching.plugin`).
"""

from skelarm_tasks_reaching.metrics import reach_metrics
from skelarm_tasks_reaching.reference import (
    joint_reference_from_tip_path,
    reference_grid,
    straight_line_path,
)
from skelarm_tasks_reaching.schedules import SCHEDULES, check_schedule, evaluate_schedule
from skelarm_tasks_reaching.tasks import (
    MULTI_TARGET_REACHING,
    REACHING,
    build_reaching_reference,
)

__all__ = [
    "MULTI_TARGET_REACHING",
    "REACHING",
    "SCHEDULES",
    "build_reaching_reference",
    "check_schedule",
    "evaluate_schedule",
    "joint_reference_from_tip_path",
    "reach_metrics",
    "reference_grid",
    "straight_line_path",
]
