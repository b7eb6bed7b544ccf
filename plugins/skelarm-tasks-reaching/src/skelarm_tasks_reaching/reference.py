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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import SampledJointReference, Skeleton, forward_kinematics, jacobian, jdot_qdot
from skelarm.config import ConfigError, Problem
from skelarm.ik import inverse_kinematics_along_path
from skelarm.model import ArmModel
from skelarm_tasks_reaching.schedules import evaluate_schedule

__all__ = [
    "IK_DAMPING",
    "IK_TOLERANCE",
    "PATH_TOLERANCE",
    "joint_rates",
    "joint_reference_from_tip_path",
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


def _solve2(A: FloatArray, b: FloatArray) -> FloatArray:
    """Batched solve of 2×2 systems A (K, 2, 2) x = b (K, 2) in closed form."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    x0 = (A[:, 1, 1] * b[:, 0] - A[:, 0, 1] * b[:, 1]) / det
    x1 = (A[:, 0, 0] * b[:, 1] - A[:, 1, 0] * b[:, 0]) / det
    return np.stack([x0, x1], axis=-1)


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
    model: ArmModel, q: FloatArray, V: FloatArray, A: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """q̇ = J⁺ṗ and q̈ = J⁺(p̈ − J̇q̇) + (I − J⁺J) J̇ᵀ(JJᵀ)⁻¹ṗ for every sample at once."""
    J = jacobian(model, q)  # (K, 2, n)
    JT = np.swapaxes(J, -1, -2)
    G = J @ JT + _EPSILON * np.eye(2)
    w = _solve2(G, V)
    dq = np.einsum("kji,kj->ki", J, w)
    ddq = np.einsum("kji,kj->ki", J, _solve2(G, A - jdot_qdot(model, q, dq)))
    if model.num_joints > 2:
        # J̇ column i = (tip velocity − joint i velocity) turned by +90°.
        kin = forward_kinematics(model, q, dq)
        assert kin.tip_velocity is not None and kin.joint_velocities is not None  # dq was given
        rel = kin.tip_velocity[:, None, :] - kin.joint_velocities  # (K, n, 2)
        jdot_t = np.stack([-rel[..., 1], rel[..., 0]], axis=-1)  # J̇ᵀ, (K, n, 2)
        x = np.einsum("kij,kj->ki", jdot_t, w)
        ddq += x - np.einsum("kji,kj->ki", J, _solve2(G, np.einsum("kij,kj->ki", J, x)))
    return dq, ddq
