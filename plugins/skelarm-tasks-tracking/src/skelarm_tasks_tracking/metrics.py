"""Tracking metrics: how far the tip stayed from the task's path.

For every frame of a run the reference tip point at that frame's time is compared
with the recorded tip: ``rms_tip_error``, ``max_tip_error`` and ``final_tip_error``
(m). The reference point is the curve point (``periodic_curve``), the filtered and
resampled recorded tip (``trajectory_tracking``) or the tip the filtered recorded q
gives on the logged arm (``joint_trajectory_tracking``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from skelarm import StateLog, Task
from skelarm.kinematics import tip_position
from skelarm_tasks_tracking.periodic import periodic_curve
from skelarm_tasks_tracking.tracking import JOINT_CHANNEL, TIP_CHANNEL, recorded_reference

__all__ = ["TRACKING_TASK_TYPES", "TRACKING_UNITS", "reference_tip", "tracking_metrics"]

FloatArray = NDArray[np.float64]


def _curve_tip(task: Task, log: StateLog) -> FloatArray:
    curve = periodic_curve(task)
    p, _, _ = curve.path(log.time, curve.period_for(task.duration))
    return p


def _recorded_tip(task: Task, log: StateLog) -> FloatArray:
    p, _, _ = recorded_reference(task, TIP_CHANNEL).resample(np.asarray(log.time))
    return p


def _recorded_joint_tip(task: Task, log: StateLog) -> FloatArray:
    q, _, _ = recorded_reference(task, JOINT_CHANNEL).resample(np.asarray(log.time))
    return np.asarray(tip_position(log.skeleton().model, q))


_REFERENCE_TIP: Mapping[str, Callable[[Task, StateLog], FloatArray]] = {
    "periodic_curve": _curve_tip,
    "trajectory_tracking": _recorded_tip,
    "joint_trajectory_tracking": _recorded_joint_tip,
}
TRACKING_TASK_TYPES = tuple(_REFERENCE_TIP)

TRACKING_UNITS = {"rms_tip_error": "m", "max_tip_error": "m", "final_tip_error": "m"}
"""The tracking metrics and their units, as the ``tracking`` record declares them."""


def reference_tip(log: StateLog, task: Task) -> FloatArray:
    """The reference tip point (m) at each frame time of ``log``, shape (frames, 2)."""
    return _REFERENCE_TIP[task.type](task, log)


def tracking_metrics(log: StateLog, task: Task) -> dict[str, float]:
    """RMS, maximum and final distance (m) between the logged tip and the reference."""
    error = np.linalg.norm(np.asarray(log["tip"]) - reference_tip(log, task), axis=-1)
    return {
        "rms_tip_error": float(np.sqrt(np.mean(error**2))),
        "max_tip_error": float(np.max(error)),
        "final_tip_error": float(error[-1]),
    }
