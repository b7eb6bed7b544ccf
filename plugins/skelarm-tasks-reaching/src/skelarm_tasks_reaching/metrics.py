"""Reach metrics: how well, how fast and how directly a run reached its target.

Computed from a finished run's log (`MetricSpec` ``"reach"``, for the task types
``reaching`` and ``multi_target_reaching``; ``skelarm run`` prints them):

=========================  =====  ============================================================
metric                     unit   meaning
=========================  =====  ============================================================
``final_tip_error``        m      ‖tip − target‖ at the last frame
``tolerance``              m      the target's tolerance; None when it has none
``reached``                —      final_tip_error ≤ tolerance; None without a tolerance (no
                                  success criterion: nothing claims reached or failed)
``time_to_reach``          s      first time after which the tip stays within tolerance to the
                                  end of the run; None when it is not within it at the end,
                                  or without a tolerance
``peak_tip_speed``         m/s    largest ‖ṗ‖ with ṗ = J(q) q̇ (from the logged q, q̇)
``peak_tip_speed_time``    s      when that peak happened
``path_length``            m      length of the tip's path
``path_length_ratio``      —      path_length / straight-line distance start → target (1 is a
                                  straight reach); None when the tip started on the target
=========================  =====  ============================================================
"""

from __future__ import annotations

import numpy as np

from skelarm import ArmModel, MetricSpec, StateLog, jacobian
from skelarm.task import Task

__all__ = ["REACH_METRICS", "reach_metrics"]

MetricValue = float | bool | None


def _tip_speed(log: StateLog) -> np.ndarray:
    """‖ṗ‖ per frame: analytic J(q) q̇ when the log carries its geometry, else a gradient of tip."""
    if log.geometry is not None and "dq" in log:
        model = ArmModel.from_dict(log.geometry)
        velocity = np.einsum("kij,kj->ki", jacobian(model, log["q"]), log["dq"])
    elif len(log) > 1:
        velocity = np.gradient(log["tip"], log.time, axis=0)
    else:
        velocity = np.zeros((len(log), 2))
    return np.hypot(velocity[:, 0], velocity[:, 1])


def reach_metrics(log: StateLog, task: Task) -> dict[str, MetricValue]:
    """The reach metrics of ``log`` towards ``task.target`` (plain floats, bools and None)."""
    target = task.require_target()
    tolerance = None if task.tolerance is None else float(task.tolerance)
    tip = log["tip"]
    time = log.time
    error = np.hypot(*(tip - target).T)
    reached: bool | None = None
    time_to_reach: float | None = None
    if tolerance is not None:
        within = error <= tolerance
        reached = bool(within[-1])
        if reached:
            outside = np.flatnonzero(~within)
            time_to_reach = float(time[0] if outside.size == 0 else time[outside[-1] + 1])
    speed = _tip_speed(log)
    peak = int(np.argmax(speed))
    path_length = float(np.sum(np.hypot(*np.diff(tip, axis=0).T)))
    straight = float(np.hypot(*(target - tip[0])))
    return {
        "final_tip_error": float(error[-1]),
        "tolerance": tolerance,
        "reached": reached,
        "time_to_reach": time_to_reach,
        "peak_tip_speed": float(speed[peak]),
        "peak_tip_speed_time": float(time[peak]),
        "path_length": path_length,
        "path_length_ratio": path_length / straight if straight > 1e-9 else None,
    }


REACH_METRICS = MetricSpec(
    name="reach",
    compute=reach_metrics,
    task_types=("reaching", "multi_target_reaching"),
    summary="final tip error, reached, time to reach, peak tip speed, path length ratio",
)
"""The ``reach`` metric set record."""
