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

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from skelarm import ArmModel, BatchedMetricSpec, MetricSpec, RunBatch, StateLog, jacobian, lazyjit
from skelarm.task import Task
from skelarm.threads import share_out

__all__ = [
    "GATHER",
    "REACH_METRICS",
    "REACH_METRICS_BATCH",
    "REACH_UNITS",
    "gather",
    "over_runs",
    "pairwise_sum",
    "reach_metrics",
    "reach_metrics_batch",
]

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


GATHER = 32
"""Runs whose columns a batched metric pass copies out together (contiguous per run)."""


def over_runs(
    pass_: Callable[..., None], arguments: tuple[Any, ...], runs: int, threads: int | None = None
) -> None:
    """Call the compiled pass ``pass_(*arguments, a0, a1)`` over runs 0 ≤ a < ``runs``,
    shared out in ranges over ``threads`` threads (None: numba's thread count); each
    run's numbers are computed alone, so the split changes none of them. A range
    starts on a multiple of `GATHER` (the pass gathers its runs that many at a time),
    so every batch of more than `GATHER` runs is split: a run's pass costs ~50 µs (1000
    frames), a range handed to a waiting thread ~0.1 ms. The threads are the process's
    (`skelarm.threads.share_out`), not started per pass."""
    lazyjit.materialize()  # a whole batch: compiled, never the interpreted tier
    if threads is None:
        import numba  # loaded: just materialized

        threads = int(numba.get_num_threads())
    blocks = -(-runs // GATHER)
    workers = max(1, min(threads, blocks))
    if workers == 1:
        pass_(*arguments, 0, runs)
        return
    bounds = [min(runs, GATHER * (blocks * w // workers)) for w in range(workers + 1)]
    share_out(lambda a0, a1: pass_(*arguments, a0, a1), bounds)  # the passes release the GIL


@lazyjit.kernel
def gather(columns, first, out):
    """out[b] = columns[:, first + b] for the runs first ≤ first + b < first + GATHER of
    columns (K, A) (runs past A are left as they are): the copy walks each row once."""
    K, A = columns.shape
    count = min(out.shape[0], A - first)
    for k in range(K):
        for b in range(count):
            out[b, k] = columns[k, first + b]


@lazyjit.kernel
def _block_sum(a, start, count):
    """numpy's sum of up to 128 values: in order below 8, else 8 interleaved partial sums."""
    if count < 8:
        res = -0.0
        for i in range(count):
            res += a[start + i]
        return res
    r0, r1, r2, r3 = a[start], a[start + 1], a[start + 2], a[start + 3]
    r4, r5, r6, r7 = a[start + 4], a[start + 5], a[start + 6], a[start + 7]
    i = 8
    while i < count - (count % 8):
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < count:
        res += a[start + i]
        i += 1
    return res


@lazyjit.kernel
def pairwise_sum(a, start, count):
    """numpy's sum of a[start : start + count] (its pairwise summation, the same rounding).

    Summing a path's steps in order instead would differ from the single run's np.sum
    in the last bits; this is numpy's algorithm (`_block_sum` up to 128 values, above
    that the two halves summed alike, the first half's length a multiple of 8), so the
    batched metrics are the single run's exactly. The halving is walked with an
    explicit stack: a recursive kernel crashed once cached by numba.
    """
    if count == 0:
        return 0.0  # numpy's identity for an empty sum
    if count <= 128:
        return _block_sum(a, start, count)
    starts = np.empty(64, dtype=np.int64)
    counts = np.empty(64, dtype=np.int64)
    stage = np.empty(64, dtype=np.int64)  # 0: split it, 1: left half summing, 2: right half
    left = np.empty(64)
    top = 0
    starts[0], counts[0], stage[0] = start, count, 0
    value = 0.0
    while True:
        n = counts[top]
        if n <= 128 or stage[top] == 2:
            # A block, or a right half just summed into value: this range is done.
            value = _block_sum(a, starts[top], n) if n <= 128 else left[top] + value
            top -= 1
            if top < 0:
                return value
            if stage[top] == 1:  # that was the left half: now the right one
                half = counts[top] // 2
                half -= half % 8
                left[top] = value
                stage[top] = 2
                top += 1
                starts[top], counts[top], stage[top] = starts[top - 1] + half, n, 0
                counts[top] = counts[top - 1] - half
            continue
        half = n // 2
        half -= half % 8
        stage[top] = 1
        top += 1
        starts[top], counts[top], stage[top] = starts[top - 1], half, 0


@lazyjit.inline_kernel
def _tip_velocity(Q, DQ, k, lengths, a, theta, rx, ry):
    """ṗ = J(q) q̇ at frame k of one run (Q, DQ (n, K)) as `jacobian` builds J:
    cumulative angles, segments summed from the tip (theta, rx, ry: scratch (n,))."""
    n = Q.shape[0]
    for j in range(n):
        theta[j] = Q[j, k] if j == 0 else theta[j - 1] + Q[j, k]
    for j in range(n - 1, -1, -1):
        sx = lengths[j, a] * math.cos(theta[j])
        sy = lengths[j, a] * math.sin(theta[j])
        rx[j] = sx if j == n - 1 else rx[j + 1] + sx
        ry[j] = sy if j == n - 1 else ry[j + 1] + sy
    vx = -ry[0] * DQ[0, k]
    vy = rx[0] * DQ[0, k]
    for j in range(1, n):
        vx = vx + -ry[j] * DQ[j, k]
        vy = vy + rx[j] * DQ[j, k]
    return vx, vy


@lazyjit.inline_kernel
def _speed_floor(Q, DQ, lengths, a, bound, theta, rx, ry):
    """Fill bound[k] > the tip speed `_tip_velocity` computes at each frame k of one run,
    without its 2n libm calls, and return the floor (0: none) that a frame's bound
    must reach for the frame to be the peak or tie it.

    ṗ = Σ_i ω_i ⊥(l_i u_i) with ω_i = Σ_{j ≤ i} q̇_j the link's absolute rate and u_i
    its direction, so ‖ṗ‖ ≤ U = Σ_i |l_i| |ω_i|. The sums of J q̇ as computed may
    cancel: their rounding is below ε·C with C = Σ_j |q̇_j| Σ_{i ≥ j} |l_i| (the terms'
    size), so bound = U + 1e-9 (U + C) is above the computed speed by a wide margin.
    The floor is the computed speed at the frame of the largest bound: a frame whose
    bound is below it is slower than that frame, so neither the first frame of the
    peak speed nor a tie for it. Out of range (near zero, huge, NaN) there is no
    floor, and a NaN bound is never below one."""
    n, K = DQ.shape
    for j in range(n - 1, -1, -1):  # the links' reach from joint j to the tip, at most
        rx[j] = abs(lengths[j, a]) if j == n - 1 else rx[j + 1] + abs(lengths[j, a])
    best = 0.0
    frame = -1
    for k in range(K):
        omega = 0.0
        u = 0.0
        c = 0.0
        for j in range(n):
            omega += DQ[j, k]
            u += abs(lengths[j, a]) * abs(omega)
            c += rx[j] * abs(DQ[j, k])
        bound[k] = u + 1e-9 * (u + c)
        if bound[k] > best:
            best = bound[k]
            frame = k
    if frame < 0 or not best < 1e150:
        return 0.0
    vx, vy = _tip_velocity(Q, DQ, frame, lengths, a, theta, rx, ry)
    speed = math.hypot(vx, vy)
    return speed if 1e-150 < speed < 1e150 else 0.0


@lazyjit.kernel
def _reach_pass(tip, q, dq, lengths, target, tolerance, out, a0, a1):
    """The per-run numbers of `reach_metrics` for the runs a0 ≤ a < a1 of a batch, one
    run at a time (a0 a multiple of `GATHER`).

    tip (K, 2, A), q and dq (K, n, A), lengths (n, A), target (2, A), tolerance (A,)
    (NaN: none). ``out`` (7, A): final tip error, within the tolerance at the end (1/0),
    the last frame outside it (−1: none), peak tip speed, its frame, path length and the
    straight distance start → target; each with the single-run arithmetic (np.hypot,
    `jacobian`'s sums, numpy's pairwise sum of the path).
    """
    K, n, _ = q.shape
    steps = np.empty(max(K - 1, 1))
    theta = np.empty(n)
    rx = np.empty(n)
    ry = np.empty(n)
    bound = np.empty(K)
    # One run's columns, contiguous, gathered GATHER runs at a time.
    X = np.empty((GATHER, K))
    Y = np.empty((GATHER, K))
    Q = np.empty((n, GATHER, K))
    DQ = np.empty((n, GATHER, K))
    for a in range(a0, a1):
        b = a % GATHER
        if b == 0:
            gather(tip[:, 0], a, X)
            gather(tip[:, 1], a, Y)
            for j in range(n):
                gather(q[:, j], a, Q[j])
                gather(dq[:, j], a, DQ[j])
        x = X[b]
        y = Y[b]
        tx = target[0, a]
        ty = target[1, a]
        tol = tolerance[a]
        last_outside = -1
        error = 0.0
        top = -np.inf
        bar = 0.0  # below this squared speed a frame cannot be the peak (see below)
        peak = 0
        # A frame's distance decides "within" by its square when that is clearly on one
        # side of tol² (a margin of 1e-10, far above the roundings of either): the same
        # answer as np.hypot's distance, which is computed only near the boundary.
        clear = 1e-150 < tol < 1e150
        Qb = Q[:, b]
        DQb = DQ[:, b]
        floor = _speed_floor(Qb, DQb, lengths, a, bound, theta, rx, ry)
        inside = tol * tol * (1.0 - 1e-10) if clear else 0.0
        outside = tol * tol * (1.0 + 1e-10) if clear else 0.0
        for k in range(K):
            ex = x[k] - tx
            ey = y[k] - ty
            if k == K - 1:
                error = math.hypot(ex, ey)
                if not error <= tol:
                    last_outside = k
            elif clear:
                d2 = ex * ex + ey * ey
                if not d2 < inside and (d2 > outside or not math.hypot(ex, ey) <= tol):
                    last_outside = k
            elif not math.hypot(ex, ey) <= tol:  # NaN tol: every frame is outside
                last_outside = k
            # The peak by np.hypot's speeds: ṗ only where the frame's bound reaches the
            # floor, hypot only where the squared speed could beat the peak so far
            # (with the same margin; near zero, always).
            if not bound[k] < floor:
                vx, vy = _tip_velocity(Qb, DQb, k, lengths, a, theta, rx, ry)
                if not (top > 1e-150 and vx * vx + vy * vy < bar):
                    speed = math.hypot(vx, vy)
                    if speed > top:
                        top = speed
                        peak = k
                        bar = top * top * (1.0 - 1e-10)
            if k > 0:
                steps[k - 1] = math.hypot(x[k] - x[k - 1], y[k] - y[k - 1])
        out[0, a] = error
        out[1, a] = 1.0 if error <= tol else 0.0
        out[2, a] = last_outside
        out[3, a] = top
        out[4, a] = peak
        out[5, a] = pairwise_sum(steps, 0, K - 1)
        out[6, a] = math.hypot(tx - x[0], ty - y[0])


def reach_metrics_batch(batch: RunBatch, tasks: Sequence[Task]) -> dict[str, list[MetricValue]]:
    """`reach_metrics` of every run of ``batch`` at once ({metric: [value per run]}): one
    compiled pass over the runs' arrays (`_reach_pass`, the runs shared out over the
    cores by `over_runs`), the columns built from its rows."""
    target = np.ascontiguousarray(np.stack([task.require_target() for task in tasks], axis=-1))
    tolerances = [None if task.tolerance is None else float(task.tolerance) for task in tasks]
    tol = np.array([np.nan if v is None else v for v in tolerances])
    lengths = np.ascontiguousarray(np.stack([model.lengths for model in batch.models], axis=-1))
    out = np.empty((7, batch.runs))
    over_runs(_reach_pass, (batch.tip, batch.q, batch.dq, lengths, target, tol, out), batch.runs)
    error, within, last_outside, top, peak, path_length, straight = out
    runs = np.arange(batch.runs)
    peak_time = batch.time[peak.astype(np.int64), runs]
    first = batch.time[0]
    after = batch.time[np.minimum(last_outside.astype(np.int64) + 1, batch.time.shape[0] - 1), runs]
    reached: list[MetricValue] = []
    time_to_reach: list[MetricValue] = []
    for a, tolerance in enumerate(tolerances):
        done = None if tolerance is None else bool(within[a])
        reached.append(done)
        if not done:
            time_to_reach.append(None)
        else:
            time_to_reach.append(float(first[a] if last_outside[a] < 0 else after[a]))
    return {
        "final_tip_error": error.tolist(),
        "tolerance": tolerances,
        "reached": reached,
        "time_to_reach": time_to_reach,
        "peak_tip_speed": top.tolist(),
        "peak_tip_speed_time": peak_time.tolist(),
        "path_length": path_length.tolist(),
        "path_length_ratio": [
            length / chord if chord > 1e-9 else None
            for length, chord in zip(path_length.tolist(), straight.tolist(), strict=True)
        ],
    }


REACH_UNITS = {
    "final_tip_error": "m",
    "tolerance": "m",
    "reached": "",
    "time_to_reach": "s",
    "peak_tip_speed": "m/s",
    "peak_tip_speed_time": "s",
    "path_length": "m",
    "path_length_ratio": "",
}
"""The reach metrics and their units (the table above), as the records declare them."""

REACH_METRICS = MetricSpec(
    name="reach",
    compute=reach_metrics,
    task_types=("reaching", "multi_target_reaching"),
    summary="final tip error, reached, time to reach, peak tip speed, path length ratio",
    metrics=REACH_UNITS,
)
"""The ``reach`` metric set record."""

REACH_METRICS_BATCH = BatchedMetricSpec(
    name="reach",
    compute=reach_metrics_batch,
    summary="the reach metrics of many runs at once",
    metrics=REACH_UNITS,
)
"""The batched form of ``reach`` (the ``skelarm_batched_metrics`` hook)."""
