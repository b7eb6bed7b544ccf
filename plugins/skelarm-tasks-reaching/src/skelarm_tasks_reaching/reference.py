"""From a tip path p(t) to a joint reference q_r(t), q̇_r(t), q̈_r(t) that trackers follow.

`joint_reference_from_tip_path` is the conversion every task type with a task-space
path uses (reaching here; curves and recorded tip paths in skelarm-tasks-tracking):

* **positions** — q_r at each sample by numerical IK, warm-started from a prediction
  of that sample: the previous sample advanced one step along the pseudoinverse flow
  q̇ = J⁺(q) ṗ(t) with RK4. The prediction is already on the path to ~1e-12 m, so IK only
  polishes it (0–1 iterations) and the samples lie on one smooth branch of solutions.
  All samples are one compiled call (`skelarm.ik.inverse_kinematics_along_path`).
* **rates** — q̇_r = J⁺ ṗ with J⁺ = Jᵀ(JJᵀ)⁻¹ (the inverse of J for a two-joint arm).
* **accelerations** — the exact time derivative of J⁺ṗ along the flow:

      q̈_r = J⁺ (p̈ − J̇ q̇_r) + (I − J⁺J) J̇ᵀ (JJᵀ)⁻¹ ṗ

  The first term is the familiar one (it makes p̈ = J q̈_r + J̇ q̇_r hold); the second,
  zero for a square J, is the null-space part of d(J⁺)/dt ṗ, without which q̈_r of a
  redundant arm would not be the derivative of q̇_r.

So q_r, q̇_r and q̈_r are mutually consistent (finite differences of q_r agree with q̇_r
to O(dt²)), which is what lets computed torque follow the path with almost no error.
No finite differences of samples are involved: ṗ and p̈ come from the path itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import SampledJointReference, Skeleton, compiled, lazyjit
from skelarm.config import ConfigError, Problem
from skelarm.ik import (
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_STEP_TOLERANCE,
    SEGMENT_X,
    SEGMENT_Y,
    ik_method_code,
    inverse_kinematics_along_path,
    path_workspace,
    solve_path_sample,
)
from skelarm.model import LENGTH, ArmModel
from skelarm.threads import share_out
from skelarm_tasks_reaching.schedules import evaluate_schedule

__all__ = [
    "IK_DAMPING",
    "IK_TOLERANCE",
    "PATH_TOLERANCE",
    "joint_rates",
    "joint_reference_from_tip_path",
    "joint_references_along_lines",
    "reference_grid",
    "straight_line_path",
]

FloatArray = NDArray[np.float64]
KeyPath = tuple[str | int, ...]

PATH_TOLERANCE = 1e-6
"""Largest distance (m) between a sample's tip and the path before the path counts as unreachable."""

# IK polishes each predicted sample to this residual (m): far below any tracking error.
IK_TOLERANCE = 1e-11
# Levenberg–Marquardt damping (m²) of that polish. The start is already next to the
# solution, where an almost undamped (Gauss–Newton) step is what converges; the default
# 1e-3 would crawl along a nearly singular direction (e.g. folding a stretched arm).
IK_DAMPING = 1e-12
# Regularisation of JJᵀ (m²) so that a pose exactly on a singularity gives finite rates;
# six orders of magnitude below JJᵀ of any pose a path can be followed through.
_EPSILON = 1e-12


def reference_grid(duration: float, dt: float) -> FloatArray:
    """The loop's sample times t_k = k·dt for k = 0..round(duration/dt) (the same floats)."""
    steps = round(duration / dt)
    return np.arange(steps + 1, dtype=np.float64) * dt


def straight_line_path(
    start: ArrayLike,
    target: ArrayLike,
    times: ArrayLike,
    T: float,
    schedule: str = "minimum_jerk",
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The straight path from ``start`` to ``target`` (m) timed by ``schedule`` over ``T`` (s).

    p(t) = start + s(t)(target − start), with its exact first and second derivatives.
    Returns (p, ṗ, p̈), each of shape (K, 2) for K times.
    """
    a = np.asarray(start, dtype=np.float64).reshape(2)
    b = np.asarray(target, dtype=np.float64).reshape(2)
    s, ds, dds = evaluate_schedule(schedule, np.asarray(times, dtype=np.float64).reshape(-1), T)
    d = b - a
    return a + s[:, None] * d, ds[:, None] * d, dds[:, None] * d


def _unreachable(key_path: KeyPath, t: float, point: FloatArray, residual: float) -> ConfigError:
    return ConfigError(
        [
            Problem(
                key_path,
                f"asks for a tip path the arm cannot follow: at t = {t:.4g} s the point "
                f"({point[0]:.4g}, {point[1]:.4g}) m is missed by {residual:.3g} m "
                "(out of reach, or blocked by the joint limits)",
            )
        ]
    )


def joint_reference_from_tip_path(
    skeleton: Skeleton,
    times: ArrayLike,
    p: ArrayLike,
    dp: ArrayLike,
    ddp: ArrayLike,
    *,
    ik_method: str = "lm_sugihara",
    key_path: KeyPath = ("task",),
    path_tolerance: float = PATH_TOLERANCE,
) -> SampledJointReference:
    """The joint reference that moves the tip of ``skeleton``'s arm along p(t).

    Args:
        skeleton: the arm; its current pose seeds the IK of the first sample.
        times: sample times (K,) in s, increasing (use `reference_grid` so the
            simulation loop lands exactly on samples).
        p: tip positions (m), shape (K, 2).
        dp: tip velocities (m/s), shape (K, 2).
        ddp: tip accelerations (m/s²), shape (K, 2).
        ik_method: IK method that polishes each sample (see `skelarm.inverse_kinematics`).
        key_path: where an unreachable path is reported (e.g. ``("task", "target")``).
        path_tolerance: largest tip miss (m) accepted at a sample.

    Returns:
        `SampledJointReference` with q_r (IK on the path), q̇_r = J⁺ṗ and the exact
        derivative q̈_r (see the module docstring).

    Raises:
        ConfigError: at ``key_path`` when a sample cannot be reached within
            ``path_tolerance``, or the arm has a single joint.
    """
    model = skeleton.model
    n = model.num_joints
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    P = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    V = np.asarray(dp, dtype=np.float64).reshape(-1, 2)
    A = np.asarray(ddp, dtype=np.float64).reshape(-1, 2)
    count = t.shape[0]
    if count < 1 or not (P.shape[0] == V.shape[0] == A.shape[0] == count):
        raise ValueError(
            f"times, p, dp and ddp need the same number (>= 1) of samples, got "
            f"{t.shape[0]}, {P.shape[0]}, {V.shape[0]}, {A.shape[0]}"
        )
    if n < 2:
        raise ConfigError(
            [
                Problem(
                    key_path,
                    "needs an arm with at least 2 joints to follow a tip path, this one has 1",
                )
            ]
        )
    try:
        solved = inverse_kinematics_along_path(
            model,
            t,
            P,
            V,
            A,
            skeleton.q,
            method=ik_method,
            tolerance=IK_TOLERANCE,
            damping=IK_DAMPING,
            path_tolerance=path_tolerance,
        )
    except ValueError as exc:
        raise ConfigError(
            [Problem(key_path, f"cannot be converted to joint space: {exc}")]
        ) from None
    if solved.failed is not None:
        k = solved.failed
        raise _unreachable(key_path, float(t[k]), P[k], float(solved.residual_norm[k]))
    q = solved.q
    dq, ddq = joint_rates(model, q, V, A)
    if not (np.all(np.isfinite(dq)) and np.all(np.isfinite(ddq))):
        bad = int(np.flatnonzero(~np.all(np.isfinite(dq) & np.isfinite(ddq), axis=1))[0])
        raise ConfigError(
            [Problem(key_path, f"passes through a singular pose of the arm at t = {t[bad]:.4g} s")]
        )
    return SampledJointReference(times=t, value=q, rate=dq, accel=ddq)


def joint_rates(
    model: ArmModel, q: FloatArray, V: FloatArray, A: FloatArray, *, threads: int = 1
) -> tuple[FloatArray, FloatArray]:
    """q̇ = J⁺ṗ and q̈ = J⁺(p̈ − J̇q̇) + (I − J⁺J) J̇ᵀ(JJᵀ)⁻¹ṗ for every sample (K, n).

    One pass of `_rates_kernel` over the samples (``q`` (K, n), ``V``/``A`` (K, 2)):
    compiled, or interpreted while compiling would cost more than it saves (the rule
    of `skelarm.lazyjit.prefer_python`, as for the path IK). Either tier is the same
    function, so a single run's reference and a study's batched one are the same floats.
    ``threads`` > 1 shares the samples out over that many threads when compiled (each
    sample is computed alone, so the split changes nothing).
    """
    # Fresh writable C-contiguous copies: one compiled specialisation for every caller
    # (a path IK's q is read-only, a batch's concatenation is not).
    qs = np.array(q, dtype=np.float64, order="C")
    count, n = qs.shape
    rates = np.empty((count, n))
    accels = np.empty((count, n))
    if lazyjit.prefer_python(count * n * _RATE_SAMPLE_COST, _rates_kernel):
        solve = lazyjit.python_function(_rates_kernel)
    else:
        lazyjit.materialize()
        solve = _rates_kernel
    arguments = (
        np.array(V, dtype=np.float64, order="C").reshape(count, 2),
        np.array(A, dtype=np.float64, order="C").reshape(count, 2),
        rates,
        accels,
    )
    lengths = model.lengths
    workers = max(1, min(threads, count // _SAMPLES_PER_THREAD)) if solve is _rates_kernel else 1
    if workers == 1:
        solve(lengths, qs, *arguments)
        return rates, accels

    def part(k0: int, k1: int) -> None:  # the kernel releases the GIL
        solve(lengths, qs[k0:k1], *(x[k0:k1] for x in arguments))

    share_out(part, [count * w // workers for w in range(workers + 1)])
    return rates, accels


# CPU seconds per sample and joint of `_rates_kernel` run interpreted.
_RATE_SAMPLE_COST = 8e-6
# CPU seconds per sample and joint of `_lines_kernel` run interpreted (the path IK's
# and the rates').
_LINE_SAMPLE_COST = 48e-6
# Fewest samples worth a thread of their own (a thread's start costs ~50 samples' work).
_SAMPLES_PER_THREAD = 4096


@lazyjit.kernel
def _rates_kernel(lengths, q, V, A, dq, ddq):
    """`joint_rates` of samples q (K, n) into dq, ddq: per sample, the link segments
    (x_i, y_i) = l_i (cos θ_i, sin θ_i) with θ_i = q_1 + … + q_i and J from them
    (column i: the tip relative to joint i, turned +90°), then `_sample_rates`."""
    K, n = q.shape
    S = np.empty((2, n))  # the segments
    J = np.empty((2, n))
    x = np.empty(n)
    for k in range(K):
        theta = 0.0
        for i in range(n):
            theta += q[k, i]
            S[0, i] = lengths[i] * math.cos(theta)
            S[1, i] = lengths[i] * math.sin(theta)
        rx = 0.0
        ry = 0.0
        for i in range(n - 1, -1, -1):
            rx += S[0, i]
            ry += S[1, i]
            J[0, i] = -ry
            J[1, i] = rx
        _sample_rates(J, S, 0, 1, x, V, A, k, dq, ddq, n)


@lazyjit.inline_kernel
def _sample_rates(J, S, sx, sy, x, V, A, k, dq, ddq, n):
    """Sample k's q̇ and q̈ (`joint_rates`) into dq[k], ddq[k], from J (rows 0, 1) and
    the link segments S[sx], S[sy] of its pose (n joints; scaled in place when n > 2;
    a caller passing a constant n gets the joint loops unrolled): G = JJᵀ + εI
    solved in closed form, and for n > 2 the null-space term with J̇ᵀ row i =
    −Σ_{j≥i} ω_j (x_j, y_j) (ω_j = q̇_1 + … + q̇_j); ``x`` (n,) is scratch. Element
    loops in a fixed order: the same floats whichever tier runs it, and whichever pass
    (`_rates_kernel`, or the path's own in `_lines_kernel`) computed J and S.

    q̇ = Jᵀ w with w = G⁻¹ṗ is `skelarm.ik._pinv_apply`'s arithmetic (ε equal to its
    ε), so dq[k] is the first RK4 slope of the path's next prediction, which
    `_line_samples` hands over instead of computing it again."""
    a = _EPSILON
    b = 0.0
    c = _EPSILON
    for i in range(n):
        a += J[0, i] * J[0, i]
        b += J[0, i] * J[1, i]
        c += J[1, i] * J[1, i]
    det = a * c - b * b
    w0 = (c * V[k, 0] - b * V[k, 1]) / det
    w1 = (a * V[k, 1] - b * V[k, 0]) / det
    # J̇q̇ = −Σ_i ω_i² (x_i, y_i), with the rates just found.
    omega = 0.0
    jdx = 0.0
    jdy = 0.0
    for i in range(n):
        rate = J[0, i] * w0 + J[1, i] * w1
        dq[k, i] = rate
        omega += rate
        jdx -= omega * omega * S[sx, i]
        jdy -= omega * omega * S[sy, i]
    ax = A[k, 0] - jdx
    ay = A[k, 1] - jdy
    u0 = (c * ax - b * ay) / det
    u1 = (a * ay - b * ax) / det
    for i in range(n):
        ddq[k, i] = J[0, i] * u0 + J[1, i] * u1
    if n > 2:
        # + (I − J⁺J) J̇ᵀ w: x = J̇ᵀ w, minus its part J⁺(J x) in the row space.
        omega = 0.0
        for i in range(n):
            omega += dq[k, i]
            S[sx, i] *= omega  # ω_i (x_i, y_i) from here on
            S[sy, i] *= omega
        rx = 0.0
        ry = 0.0
        for i in range(n - 1, -1, -1):
            rx += S[sx, i]
            ry += S[sy, i]
            x[i] = -(rx * w0 + ry * w1)
        y0 = 0.0
        y1 = 0.0
        for i in range(n):
            y0 += J[0, i] * x[i]
            y1 += J[1, i] * x[i]
        z0 = (c * y0 - b * y1) / det
        z1 = (a * y1 - b * y0) / det
        for i in range(n):
            ddq[k, i] += x[i] - (J[0, i] * z0 + J[1, i] * z1)


def joint_references_along_lines(
    models: Sequence[ArmModel],
    times: ArrayLike,
    schedule: tuple[ArrayLike, ArrayLike, ArrayLike],
    starts: ArrayLike,
    ends: ArrayLike,
    q0: ArrayLike,
    methods: Sequence[str],
    *,
    path_tolerance: float = PATH_TOLERANCE,
    threads: int | None = 1,
) -> list[SampledJointReference | None]:
    """`joint_reference_from_tip_path` of V straight tip paths at once, bit for bit.

    Path v runs from ``starts[v]`` to ``ends[v]`` (m, (V, 2)) as p = a + s·(b − a),
    ṗ = ṡ·(b − a), p̈ = s̈·(b − a) (`straight_line_path`'s arithmetic) for the schedule
    (s, ṡ, s̈) on ``times`` (K,) that every path shares, and is followed by
    ``models[v]`` (all of one joint count n ≥ 2) from ``q0[v]`` with IK method
    ``methods[v]``. One pass per path (`_lines_kernel`, or `_lines_kernel2` for two
    joints; compiled or interpreted as `skelarm.lazyjit.prefer_python` decides, like
    the single conversion): the path made sample by sample in a scratch the size of
    one path, then per sample its pose
    (`skelarm.ik.solve_path_sample`) and its rates (`_sample_rates`) — the functions
    the single conversion calls — so nothing the size of all paths but the results
    is ever stored. Compiled, the paths are shared out over ``threads`` threads (None:
    numba's thread count; the kernel releases the GIL, and a path does not depend on
    which thread solved it).

    A path that misses a sample by more than ``path_tolerance``, whose start pose is
    not finite, or whose rates are not (a singular pose), is None: convert it with
    `joint_reference_from_tip_path`, which says why.

    Raises:
        ValueError: an unknown IK method, or ``nr`` on an arm without 2 joints.
    """
    count = len(models)
    t = np.array(times, dtype=np.float64).reshape(-1)
    K = t.shape[0]
    n = models[0].num_joints if count else 2
    s, ds, dds = (np.array(v, dtype=np.float64).reshape(K) for v in schedule)
    a = np.array(starts, dtype=np.float64).reshape(count, 2)
    d = np.array(ends, dtype=np.float64).reshape(count, 2) - a
    start = np.array(q0, dtype=np.float64).reshape(count, n)
    if count == 0 or K == 0:
        return [None] * count
    if n < 2 or any(m.num_joints != n for m in models):
        raise ValueError(f"every path's arm needs the same joint count (>= 2), got {n}")
    codes = np.array([ik_method_code(m, n) for m in methods], dtype=np.int64)
    P = np.ascontiguousarray(np.stack([m.packed for m in models]))
    base = np.array([m.base_length for m in models], dtype=np.float64)
    lengths = np.ascontiguousarray(P[:, :, LENGTH])
    # The results written straight into each reference's table (the rows a tracker's
    # law samples, `SampledJointReference.table`): a tracker then copies it whole.
    tables = np.empty((count, K, 1 + 3 * n))
    tables[:, :, 0] = t
    q, dq, ddq = (tables[:, :, 1 + j * n : 1 + (j + 1) * n] for j in range(3))
    ok = np.zeros(count, dtype=np.bool_)
    arguments = (
        P, base, lengths, t, s, ds, dds, a, d, start, codes, float(path_tolerance), q, dq, ddq, ok
    )  # fmt: skip
    # Compiled, or interpreted while compiling would cost more than it saves (the
    # rule of `skelarm.lazyjit.prefer_python`, as for one path's IK and rates).
    kernel = _lines_kernel2 if n == 2 else _lines_kernel
    if lazyjit.prefer_python(count * K * n * _LINE_SAMPLE_COST, kernel):
        solve, workers = lazyjit.python_function(kernel), 1
    else:
        lazyjit.materialize()
        if threads is None:
            import numba  # loaded: just materialized

            threads = int(numba.get_num_threads())
        solve, workers = kernel, max(1, min(count, threads))
    # The paths shared out over the process's threads (the kernel releases the GIL).
    share_out(
        lambda v0, v1: solve(*arguments, v0, v1), [count * w // workers for w in range(workers + 1)]
    )
    tables.flags.writeable = False  # the references' own (they copy no read-only array)
    references = SampledJointReference.from_tables(tables)  # checked once for the batch
    return [references[v] if ok[v] else None for v in range(count)]


@lazyjit.kernel
def _lines_kernel(
    P, base, lengths, times, s, ds, dds, a, d, q0, method, path_tol, q, dq, ddq, ok, v0, v1
):  # fmt: skip
    """`joint_references_along_lines` of paths v0 ≤ v < v1, one `_line` each on one
    workspace (`_lines_workspace`). `_lines_kernel2` is this for two-joint arms."""
    p, dp, ddp, x, scratch, work, free = _lines_workspace(times.shape[0], q.shape[2])
    for v in range(v0, v1):
        _line_start(s, ds, dds, a, d, q0, q, v, p, dp, ddp)
        ok[v] = _line(
            P[v], base[v], times, p, dp, ddp, method[v], path_tol, q[v], dq[v], ddq[v], x,
            scratch, work, free,
        )  # fmt: skip


@lazyjit.kernel
def _lines_kernel2(
    P, base, lengths, times, s, ds, dds, a, d, q0, method, path_tol, q, dq, ddq, ok, v0, v1
):  # fmt: skip
    """`_lines_kernel` of two-joint arms (`_line2`: their joint count a constant). A
    kernel of its own, so that a study of two-joint arms compiles only this one and a
    study of others only that one."""
    p, dp, ddp, x, scratch, work, free = _lines_workspace(times.shape[0], 2)
    for v in range(v0, v1):
        _line_start(s, ds, dds, a, d, q0, q, v, p, dp, ddp)
        ok[v] = _line2(
            P[v], base[v], times, p, dp, ddp, method[v], path_tol, q[v], dq[v], ddq[v], x,
            scratch, work, free,
        )  # fmt: skip


@lazyjit.inline_kernel
def _lines_workspace(K, n):
    """The workspace of `_lines_kernel`: the scratch path (p, ṗ, p̈ per sample), the
    rates' scratch and the path IK's arrays (`path_workspace`)."""
    scratch, work, free = path_workspace(n)
    return np.empty((K, 2)), np.empty((K, 2)), np.empty((K, 2)), np.empty(n), scratch, work, free


@lazyjit.inline_kernel
def _line_start(s, ds, dds, a, d, q0, q, v, p, dp, ddp):
    """Path v into p, dp, ddp (`straight_line_path`'s arithmetic), its start pose into q[v, 0]."""
    for k in range(s.shape[0]):
        for j in range(2):
            p[k, j] = a[v, j] + s[k] * d[v, j]
            dp[k, j] = ds[k] * d[v, j]
            ddp[k, j] = dds[k] * d[v, j]
    for i in range(q.shape[2]):
        q[v, 0, i] = q0[v, i]


@lazyjit.kernel
def _line(P, base, times, p, dp, ddp, method, path_tol, q, dq, ddq, x, scratch, work, free):
    """One path, sample by sample (`_line_samples`), of an arm of any joint count."""
    return _line_samples(
        P, base, times, p, dp, ddp, method, path_tol, q, dq, ddq, x, scratch, work, free,
        q.shape[1],
    )  # fmt: skip


@lazyjit.kernel
def _line2(P, base, times, p, dp, ddp, method, path_tol, q, dq, ddq, x, scratch, work, free):
    """`_line` of a two-joint arm, the common case, with its joint count a constant:
    every loop over the joints unrolled (−12 % of the time, the same floats)."""
    return _line_samples(
        P, base, times, p, dp, ddp, method, path_tol, q, dq, ddq, x, scratch, work, free, 2
    )  # fmt: skip


@lazyjit.inline_kernel
def _line_samples(
    P, base, times, p, dp, ddp, method, path_tol, q, dq, ddq, x, scratch, work, free, n
):  # fmt: skip
    """One path of an n-joint arm, sample by sample: its pose (`solve_path_sample`, as
    `inverse_kinematics_along_path` solves it with `joint_reference_from_tip_path`'s
    settings), then its rates (`_sample_rates`, from the Jacobian and link segments the
    solve leaves: the floats `_rates_kernel` would compute again), whose q̇ is also
    the next sample's first RK4 slope (handed over, not computed again). True when
    every sample is reached and every rate is finite.

    Its arrays are borrowed (`_borrow`: the caller of `_line` owns them while it
    runs): the per-sample calls and views of owned arrays would each take and drop a
    reference, an atomic operation, together more than a sample's arithmetic
    (measured: 15 % of the batch's time)."""
    P = _borrow(P)
    times = _borrow(times)
    p = _borrow(p)
    dp = _borrow(dp)
    ddp = _borrow(ddp)
    q = _borrow(q)
    dq = _borrow(dq)
    ddq = _borrow(ddq)
    x = _borrow(x)
    scratch = _borrow(scratch)
    work = _borrow(work)
    free = _borrow(free)
    for k in range(times.shape[0]):
        res, status = solve_path_sample(
            P, base, times, p, dp, ddp, k, method, DEFAULT_MAX_ITERATIONS, IK_TOLERANCE,
            DEFAULT_STEP_TOLERANCE, IK_DAMPING, q, scratch, work, free, True, n, dq, True,
        )  # fmt: skip
        if status < 0 or not res <= path_tol:
            return False
        _sample_rates(work, scratch, SEGMENT_X, SEGMENT_Y, x, dp, ddp, k, dq, ddq, n)
        for i in range(n):
            if not (math.isfinite(dq[k, i]) and math.isfinite(ddq[k, i])):
                return False
    return True


def _same(array: FloatArray) -> FloatArray:
    return array


@lazyjit.inline_kernel(interpreted=_same)
def _borrow(array):
    """`skelarm.compiled.borrowed` of ``array`` compiled (a view holding no reference),
    the array itself interpreted (where the intrinsic does not run)."""
    return compiled.borrowed(array)
