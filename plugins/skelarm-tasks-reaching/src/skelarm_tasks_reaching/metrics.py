"""Reach metrics: how well, how fast and how directly a run reached its target.

Computed from a finished run's log (`MetricSpec` ``"reach"``, for the task types
``reaching`` and ``multi_target_reaching``; ``skelarm run`` prints them), or for many
runs at once from a `RunBatch` (`BatchedMetricSpec` ``"reach"``, what a study uses;
`reach_metrics_batch` gives each run the values `reach_metrics` gives its log):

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

from collections.abc import Sequence

import numpy as np

from skelarm import ArmModel, BatchedMetricSpec, MetricSpec, RunBatch, StateLog, jacobian
from skelarm.task import Task

__all__ = ["REACH_METRICS", "REACH_METRICS_BATCH", "reach_metrics", "reach_metrics_batch"]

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


def _batch_tip_speed(batch: RunBatch) -> np.ndarray:
    """‖J(q) q̇‖ per frame and run (K, A): `jacobian`'s arithmetic with each run's
    lengths, on the (K, n, A) arrays as they are (no per-run copies)."""
    lengths = np.stack([model.lengths for model in batch.models], axis=-1)  # (n, A)
    theta = np.cumsum(batch.q, axis=1)
    rel_x = np.flip(np.cumsum(np.flip(lengths * np.cos(theta), axis=1), axis=1), axis=1)
    rel_y = np.flip(np.cumsum(np.flip(lengths * np.sin(theta), axis=1), axis=1), axis=1)
    # J = [[-rel_y], [rel_x]] (2, n) per frame; J q̇ summed over joints in order.
    vx = -rel_y[:, 0] * batch.dq[:, 0]
    vy = rel_x[:, 0] * batch.dq[:, 0]
    for j in range(1, batch.q.shape[1]):
        vx = vx + -rel_y[:, j] * batch.dq[:, j]
        vy = vy + rel_x[:, j] * batch.dq[:, j]
    return np.hypot(vx, vy)


def reach_metrics_batch(batch: RunBatch, tasks: Sequence[Task]) -> dict[str, list[MetricValue]]:
    """`reach_metrics` of every run of ``batch`` at once ({metric: [value per run]})."""
    target = np.stack([task.require_target() for task in tasks], axis=-1)  # (2, A)
    tolerances = [None if task.tolerance is None else float(task.tolerance) for task in tasks]
    tip, time = batch.tip, batch.time
    error = np.hypot(tip[:, 0] - target[0], tip[:, 1] - target[1])  # (K, A)
    tol = np.array([np.nan if v is None else v for v in tolerances])
    within = error <= tol  # NaN (no tolerance): never within, and not reported
    last_outside = error.shape[0] - 1 - np.argmax(~within[::-1], axis=0)
    speed = _batch_tip_speed(batch)
    peak = np.argmax(speed, axis=0)
    runs = np.arange(batch.runs)
    steps = np.hypot(np.diff(tip[:, 0], axis=0), np.diff(tip[:, 1], axis=0))
    # Summed per run along a contiguous row: numpy's pairwise sum, as for one log.
    path_length = np.ascontiguousarray(steps.T).sum(axis=1)
    straight = np.hypot(target[0] - tip[0, 0], target[1] - tip[0, 1])
    reached: list[MetricValue] = []
    time_to_reach: list[MetricValue] = []
    for a, tolerance in enumerate(tolerances):
        done = None if tolerance is None else bool(within[-1, a])
        reached.append(done)
        if not done:
            time_to_reach.append(None)
        elif within[:, a].all():
            time_to_reach.append(float(time[0, a]))
        else:
            time_to_reach.append(float(time[last_outside[a] + 1, a]))
    return {
        "final_tip_error": error[-1].tolist(),
        "tolerance": tolerances,
        "reached": reached,
        "time_to_reach": time_to_reach,
        "peak_tip_speed": speed[peak, runs].tolist(),
        "peak_tip_speed_time": time[peak, runs].tolist(),
        "path_length": path_length.tolist(),
        "path_length_ratio": [
            float(length / chord) if chord > 1e-9 else None
            for length, chord in zip(path_length.tolist(), straight.tolist(), strict=True)
        ],
    }


REACH_METRICS = MetricSpec(
    name="reach",
    compute=reach_metrics,
    task_types=("reaching", "multi_target_reaching"),
    summary="final tip error, reached, time to reach, peak tip speed, path length ratio",
)
"""The ``reach`` metric set record."""

REACH_METRICS_BATCH = BatchedMetricSpec(
    name="reach", compute=reach_metrics_batch, summary="the reach metrics of many runs at once"
)
"""The batched form of ``reach`` (the ``skelarm_batched_metrics`` hook)."""
