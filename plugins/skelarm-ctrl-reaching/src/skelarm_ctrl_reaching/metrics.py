"""How human-like a reach is: path straightness, speed peaks, peak timing, initial acceleration.

Human point-to-point reaches run along a nearly straight path with a single
bell-shaped speed profile whose peak sits near the middle of the movement, and they
start gently. The functions here measure that from a tip trajectory (time (K,),
tip (K, 2)); `human_likeness` applies them to a run log.

Tip velocity and acceleration come from finite differences of the logged ``tip``
channel (``numpy.gradient``: central differences inside, one-sided at the ends), so
the metrics work on any log with ``time`` and ``tip``, recorded or synthetic.
`human_likeness_batch` computes them for many runs at once (a study's batched runs),
with each run's values those `human_likeness` gives its log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import (
    ConfigError,
    RunBatch,
    StateLog,
    Task,
    active_target_index,
    lazyjit,
    multi_target_specs,
)
from skelarm_tasks_reaching.metrics import GATHER, gather, over_runs, pairwise_sum

__all__ = [
    "HUMAN_LIKENESS_UNITS",
    "INITIAL_WINDOW",
    "MOVEMENT_THRESHOLD",
    "PEAK_FRACTION",
    "count_speed_peaks",
    "human_likeness",
    "human_likeness_batch",
    "max_path_deviation",
    "movement_interval",
    "path_straightness",
    "peak_initial_acceleration",
    "peak_speed_time_ratio",
    "tip_acceleration",
    "tip_speed",
]

FloatArray = NDArray[np.float64]

PEAK_FRACTION = 0.1
"""Speed peaks count only above this fraction of the peak speed, and only when the
speed dips by at least this fraction between them (ripples are not peaks)."""

MOVEMENT_THRESHOLD = 0.05
"""The movement runs from the first to the last time the speed is >= this fraction of its peak."""

INITIAL_WINDOW = 0.1
"""Length (s) of the initial phase over which the peak initial acceleration is taken."""

HUMAN_LIKENESS_UNITS = {
    "path_straightness": "",
    "max_path_deviation": "m",
    "speed_peaks": "",
    "peak_speed_time_ratio": "",
    "peak_speed": "m/s",
    "movement_time": "s",
    "peak_initial_acceleration": "m/s²",
}
"""The human-likeness metrics and their units, as the ``human_likeness`` records declare them."""


def _trajectory(time: ArrayLike, tip: ArrayLike) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    p = np.asarray(tip, dtype=np.float64)
    if p.shape != (t.shape[0], 2):
        raise ValueError(f"tip must have shape ({t.shape[0]}, 2) to match time, got {p.shape}")
    if t.shape[0] < 2:
        raise ValueError("a trajectory needs at least two samples")
    return t, p


def tip_speed(time: ArrayLike, tip: ArrayLike) -> FloatArray:
    """Tip speed ‖ṗ‖ (m/s) per sample, from finite differences of the tip positions."""
    t, p = _trajectory(time, tip)
    return np.linalg.norm(np.gradient(p, t, axis=0), axis=1)


def tip_acceleration(time: ArrayLike, tip: ArrayLike) -> FloatArray:
    """Tip acceleration magnitude ‖p̈‖ (m/s²) per sample (finite differences, twice)."""
    t, p = _trajectory(time, tip)
    velocity = np.gradient(p, t, axis=0)
    return np.linalg.norm(np.gradient(velocity, t, axis=0), axis=1)


def path_straightness(tip: ArrayLike) -> float | None:
    """Chord over path length, ‖p_end − p_start‖ / Σ‖Δp‖: 1 for a straight path, less when it bends.

    None when the tip did not move.
    """
    p = np.asarray(tip, dtype=np.float64)
    length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    if length <= 0.0:
        return None
    return float(np.linalg.norm(p[-1] - p[0])) / length


def max_path_deviation(tip: ArrayLike, target: ArrayLike) -> float:
    """Largest distance (m) of the path from the straight segment start → target."""
    p = np.asarray(tip, dtype=np.float64)
    start, end = p[0], np.asarray(target, dtype=np.float64).reshape(2)
    chord = end - start
    length2 = float(chord @ chord)
    if length2 == 0.0:
        return float(np.max(np.linalg.norm(p - start, axis=1)))
    s = np.clip((p - start) @ chord / length2, 0.0, 1.0)
    closest = start + s[:, None] * chord
    return float(np.max(np.linalg.norm(p - closest, axis=1)))


def count_speed_peaks(speed: ArrayLike, fraction: float = PEAK_FRACTION) -> int:
    """Number of distinct peaks of a speed profile, ignoring ripples.

    Hysteresis on the signal: a peak is a maximum of at least ``fraction``·max that
    the speed rose to by at least ``fraction``·max from the previous trough and (unless
    the profile ends there) falls from by that much again. A minimum-jerk bell has
    one; two submovements separated by a clear dip have two.
    """
    v = np.asarray(speed, dtype=np.float64).reshape(-1, 1)
    # One hysteresis for one run and for a batch (plain Python for the first calls).
    return int(_speed_peaks_each(v, float(fraction))[0])


def movement_interval(
    time: ArrayLike, speed: ArrayLike, threshold: float = MOVEMENT_THRESHOLD
) -> tuple[float, float] | None:
    """(onset, offset) times (s): first and last sample with speed >= ``threshold``·peak; None at rest."""
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    v = np.asarray(speed, dtype=np.float64).reshape(-1)
    top = float(np.max(v)) if v.size else 0.0
    if top <= 0.0:
        return None
    moving = np.flatnonzero(v >= threshold * top)
    return float(t[moving[0]]), float(t[moving[-1]])


def peak_speed_time_ratio(
    time: ArrayLike, speed: ArrayLike, threshold: float = MOVEMENT_THRESHOLD
) -> float | None:
    """(t_peak − onset) / (offset − onset): 0.5 for a symmetric bell; None at rest or for an instant move."""
    interval = movement_interval(time, speed, threshold)
    if interval is None or interval[1] <= interval[0]:
        return None
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    t_peak = float(t[int(np.argmax(np.asarray(speed, dtype=np.float64)))])
    onset, offset = interval
    return (t_peak - onset) / (offset - onset)


def peak_initial_acceleration(
    time: ArrayLike, tip: ArrayLike, window: float = INITIAL_WINDOW
) -> float:
    """Largest tip acceleration magnitude (m/s²) in the first ``window`` seconds of the run.

    A human-like reach starts from rest with a gently rising acceleration; a plain
    spring toward a distant target jerks the arm at t = 0.
    """
    t, p = _trajectory(time, tip)
    accel = tip_acceleration(t, p)
    early = t <= t[0] + window
    return float(np.max(accel[early]))


def human_likeness(log: StateLog, task: Task) -> Mapping[str, float | int | None]:
    """The human-likeness metrics of a reaching run (the ``human_likeness`` metric set).

    ``path_straightness`` (chord / path length, 1 = straight), ``max_path_deviation``
    (m, from the start → target segment; only with a target), ``speed_peaks`` (count),
    ``peak_speed_time_ratio`` (time of peak speed within the movement, 0.5 = centred),
    ``peak_speed`` (m/s), ``movement_time`` (s, onset to offset at 5 % of peak speed),
    ``peak_initial_acceleration`` (m/s², first 0.1 s).
    """
    time, tip = _trajectory(log.time, log["tip"])
    speed = tip_speed(time, tip)
    interval = movement_interval(time, speed)
    results: dict[str, float | int | None] = {
        "path_straightness": path_straightness(tip),
        "max_path_deviation": None,
        "speed_peaks": count_speed_peaks(speed),
        "peak_speed_time_ratio": peak_speed_time_ratio(time, speed),
        "peak_speed": float(np.max(speed)),
        "movement_time": None if interval is None else interval[1] - interval[0],
        "peak_initial_acceleration": peak_initial_acceleration(time, tip),
    }
    target = _reach_target(task)
    if target is not None:
        results["max_path_deviation"] = max_path_deviation(tip, target)
    return results


def _reach_target(task: Task) -> FloatArray | None:
    """The target of the run: ``task.target``, else the active one of a multi-target task."""
    if task.target is not None:
        return task.target
    if "targets" in task.params:
        try:
            return multi_target_specs(task)[active_target_index(task)].pos
        except ConfigError:
            return None
    return None


# --------------------------------------------------------------------------------------
# Many runs at once
# --------------------------------------------------------------------------------------
@lazyjit.kernel  # numba.njit(cache=True): loading the plugin imports no numba
def _speed_peaks_each(speed: FloatArray, fraction: float) -> NDArray[np.int64]:
    """`count_speed_peaks` of every column of ``speed`` (K, A), which it is for one."""
    count = np.zeros(speed.shape[1], dtype=np.int64)
    for a in range(speed.shape[1]):
        v = speed[:, a]
        if v.size == 0:
            continue
        top = np.max(v)
        if top <= 0.0:
            continue
        drop = fraction * top
        height = fraction * top
        peaks = 0
        rising = True
        trough = v[0]
        crest = v[0]
        for k in range(1, v.size):
            value = v[k]
            if rising:
                if value > crest:
                    crest = value
                if crest - value >= drop:
                    if crest >= height and crest - trough >= drop:
                        peaks += 1
                    rising = False
                    trough = value
            else:
                if value < trough:
                    trough = value
                if value - trough >= drop:
                    rising = True
                    crest = value
        if rising and crest >= height and crest - trough >= drop:
            peaks += 1  # the profile ends on (or after) a maximum that never came down
        count[a] = peaks
    return count


@lazyjit.kernel  # numba.njit(cache=True): loading the plugin imports no numba
def _gradient_weights(diffx, weights):
    """The weights of numpy's non-uniform second-order formula at each inner sample k
    of the spacing ``diffx`` = diff(t): out[k] = w0 f[k−1] + w1 f[k] + w2 f[k+1] with
    ``weights[:, k]`` = (w0, w1, w2), numpy's arithmetic. They depend on the times
    alone: a run's four gradients share them, and so do the runs on the same times."""
    for k in range(1, diffx.shape[0]):
        dx1 = diffx[k - 1]
        dx2 = diffx[k]
        weights[0, k] = -(dx2) / (dx1 * (dx1 + dx2))
        weights[1, k] = (dx2 - dx1) / (dx1 * dx2)
        weights[2, k] = dx1 / (dx2 * (dx1 + dx2))


@lazyjit.kernel  # numba.njit(cache=True): loading the plugin imports no numba
def _gradient_into(f, diffx, uniform, weights, out):
    """``np.gradient(f, t)`` of one run's samples f (K,) into out, numpy's arithmetic:
    second-order central differences inside (its uniform formula, or its non-uniform
    one with `_gradient_weights` of the spacing ``diffx`` = diff(t), as numpy picks by
    the spacing), first-order at the two ends."""
    K = f.shape[0]
    if uniform:
        dx = diffx[0]
        for k in range(1, K - 1):
            out[k] = (f[k + 1] - f[k - 1]) / (2.0 * dx)
    else:
        for k in range(1, K - 1):
            out[k] = weights[0, k] * f[k - 1] + weights[1, k] * f[k] + weights[2, k] * f[k + 1]
    out[0] = (f[1] - f[0]) / diffx[0]
    out[K - 1] = (f[K - 1] - f[K - 2]) / diffx[K - 2]


@lazyjit.kernel  # numba.njit(cache=True): loading the plugin imports no numba
def _spacing_into(t, diffx, known):
    """diffx = diff(t) in place; returns (uniform: every step equals the first, as numpy
    tests it; same: ``known`` and every step the one diffx held, bit for bit — a zero's
    sign too, which a division by it keeps)."""
    uniform = True
    same = known
    for k in range(t.shape[0] - 1):
        d = t[k + 1] - t[k]
        old = diffx[k]
        if same and not (
            d == old and (d != 0.0 or math.copysign(1.0, d) == math.copysign(1.0, old))
        ):
            same = False
        diffx[k] = d
        if d != diffx[0]:
            uniform = False
    return uniform, same


@lazyjit.kernel
def _human_likeness_pass(tip, time, target, threshold, window, out, a0, a1):
    """The per-run numbers of `human_likeness` for the runs a0 ≤ a < a1 (a0 a multiple
    of `GATHER`) of tip (K, 2, A), time (K, A), towards target (2, A) (NaN: none).

    ``out`` (9, A): path length, chord, peak speed, time of the peak, onset, offset,
    peak initial acceleration, speed peaks and the largest path deviation from the
    segment start → target (NaN without a target); each as the single-run functions
    compute it (their numpy arithmetic, element by element). Runs one at a time, on
    contiguous copies of their columns gathered `GATHER` runs at a time (the arrays
    hold the runs innermost: one run's column alone is a strided walk).
    """
    K = time.shape[0]
    diffx = np.empty(max(K - 1, 1))
    weights = np.empty((3, max(K - 1, 1)))
    weighted = False  # whether weights are those of the spacing in diffx
    vx = np.empty(K)
    vy = np.empty(K)
    ax = np.empty(K)
    ay = np.empty(K)
    speed = np.empty((K, 1))
    steps = np.empty(max(K - 1, 1))
    T = np.empty((GATHER, K))
    X = np.empty((GATHER, K))
    Y = np.empty((GATHER, K))
    for a in range(a0, a1):
        b = a % GATHER
        if b == 0:
            gather(time, a, T)
            gather(tip[:, 0], a, X)
            gather(tip[:, 1], a, Y)
        t = T[b]
        x = X[b]
        y = Y[b]
        # A study's runs mostly share their times (k·dt): the weights of the last
        # non-uniform spacing are kept for the next run on the very same one.
        uniform, same = _spacing_into(t, diffx, weighted)
        if uniform:
            weighted = False  # diffx no longer the spacing the weights were made for
        elif not same:
            _gradient_weights(diffx, weights)
            weighted = True
        _gradient_into(x, diffx, uniform, weights, vx)
        _gradient_into(y, diffx, uniform, weights, vy)
        _gradient_into(vx, diffx, uniform, weights, ax)
        _gradient_into(vy, diffx, uniform, weights, ay)
        top = -np.inf
        peak = 0
        initial = -np.inf
        early = t[0] + window
        for k in range(K):
            v = math.sqrt(vx[k] * vx[k] + vy[k] * vy[k])
            speed[k, 0] = v
            if v > top:
                top = v
                peak = k
            if t[k] <= early:
                w = math.sqrt(ax[k] * ax[k] + ay[k] * ay[k])
                if w > initial:
                    initial = w
        onset = offset = math.nan
        limit = threshold * top
        for k in range(K):
            if speed[k, 0] >= limit:
                onset = t[k]
                break
        for k in range(K - 1, -1, -1):
            if speed[k, 0] >= limit:
                offset = t[k]
                break
        for k in range(K - 1):
            dx = x[k + 1] - x[k]
            dy = y[k + 1] - y[k]
            steps[k] = math.sqrt(dx * dx + dy * dy)
        cx = x[K - 1] - x[0]
        cy = y[K - 1] - y[0]
        out[0, a] = pairwise_sum(steps, 0, K - 1)
        out[1, a] = math.sqrt(cx * cx + cy * cy)
        out[2, a] = top
        out[3, a] = t[peak]
        out[4, a] = onset
        out[5, a] = offset
        out[6, a] = initial
        out[7, a] = _speed_peaks_each(speed, PEAK_FRACTION)[0]
        out[8, a] = _deviation(x, y, target[0, a], target[1, a])


@lazyjit.kernel
def _deviation(x, y, tx, ty):
    """`max_path_deviation` of one run's path (x, y) towards (tx, ty) (NaN: no target),
    with the arithmetic of the batched form it replaced, element by element."""
    if math.isnan(tx) or math.isnan(ty):
        return math.nan
    cx = tx - x[0]
    cy = ty - y[0]
    length2 = cx * cx + cy * cy
    still = length2 == 0.0
    scale = 1.0 if still else length2
    # The largest squared distance, its root taken once: a correctly rounded sqrt is
    # monotone, so the root of the largest square is the largest root, bit for bit.
    top = -math.inf
    for k in range(x.shape[0]):
        s = 0.0
        if not still:
            s = min(max(((x[k] - x[0]) * cx + (y[k] - y[0]) * cy) / scale, 0.0), 1.0)
        dx = x[k] - (x[0] + s * cx)
        dy = y[k] - (y[0] + s * cy)
        d2 = dx * dx + dy * dy
        if d2 > top or math.isnan(d2):  # np.max: a NaN wins
            top = d2
            if math.isnan(d2):
                break
    return math.sqrt(top) if top >= 0.0 else top


def human_likeness_batch(
    batch: RunBatch, tasks: Sequence[Task]
) -> dict[str, list[float | int | None]]:
    """`human_likeness` of every run of ``batch`` at once ({metric: [value per run]}): one
    compiled pass over the runs' arrays (`_human_likeness_pass`, the runs shared out
    over the cores by `over_runs`)."""
    tip, time = batch.tip, batch.time
    K, runs = time.shape
    if K < 2:
        raise ValueError("a trajectory needs at least two samples")
    target = np.full((2, runs), np.nan)
    for a, task in enumerate(tasks):
        aim = _reach_target(task)
        if aim is not None:
            target[:, a] = np.asarray(aim, dtype=np.float64).reshape(2)
    out = np.empty((9, runs))
    arguments = (tip, time, target, MOVEMENT_THRESHOLD, INITIAL_WINDOW, out)
    over_runs(_human_likeness_pass, arguments, runs)
    length, chord, top, t_peak, onset, offset, initial, peaks, deviation = (
        row.tolist() for row in out
    )
    straightness: list[float | int | None] = []
    movement: list[float | int | None] = []
    ratio: list[float | int | None] = []
    for a in range(runs):
        straightness.append(chord[a] / length[a] if length[a] > 0.0 else None)
        at_rest = not top[a] > 0.0
        span = offset[a] - onset[a]
        movement.append(None if at_rest else span)
        ratio.append(None if at_rest or not offset[a] > onset[a] else (t_peak[a] - onset[a]) / span)
    return {
        "path_straightness": straightness,
        "max_path_deviation": [
            None if _reach_target(task) is None else deviation[a] for a, task in enumerate(tasks)
        ],
        "speed_peaks": [int(p) for p in peaks],
        "peak_speed_time_ratio": ratio,
        "peak_speed": top,
        "movement_time": movement,
        "peak_initial_acceleration": initial,
    }
