"""Forward kinematics, the endpoint Jacobian and J̇q̇ of the planar chain.

Absolute link angles θ_i = q_1 + … + q_i; joint 1 sits at (base_length, 0) and joint
i+1 at p_i + l_i (cos θ_i, sin θ_i). The endpoint Jacobian's column i is the tip
position relative to joint i turned by +90°: (−(y_tip − y_i), x_tip − x_i), so that
ṗ = J q̇ and p̈ = J q̈ + J̇ q̇.

Every function broadcasts over leading batch axes: ``q`` of shape (..., n).
Inverse kinematics lives in `skelarm.ik` and is re-exported here.
"""

from __future__ import annotations

import math

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.lazyjit import kernel
from skelarm.model import ArmModel

__all__ = [
    "IKResult",
    "Kinematics",
    "forward_kinematics",
    "inverse_kinematics",
    "jacobian",
    "jdot_qdot",
    "tip_position",
    "two_link_ik",
]

FloatArray = NDArray[np.float64]


def _perp(v: FloatArray) -> FloatArray:
    """Rotate planar vectors (..., 2) by +90°: (x, y) → (−y, x)."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


@attrs.frozen(eq=False)
class Kinematics:
    """Positions (and, when given q̇ / q̈, velocities and accelerations) of a pose.

    Shapes for a state of shape (..., n): ``angles`` (..., n); ``joints`` and ``coms``
    (..., n, 2); ``tip`` (..., 2); ``jacobian`` (..., 2, n). Velocity and acceleration
    fields are None when ``dq`` (resp. ``ddq``) was not given.
    """

    angles: FloatArray
    joints: FloatArray
    tip: FloatArray
    coms: FloatArray
    jacobian: FloatArray
    joint_velocities: FloatArray | None = None
    tip_velocity: FloatArray | None = None
    com_velocities: FloatArray | None = None
    joint_accelerations: FloatArray | None = None
    tip_acceleration: FloatArray | None = None
    com_accelerations: FloatArray | None = None


def _chain(start: FloatArray, segments: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joint points (..., n, 2) and tip (..., 2) of a chain of segment vectors from ``start``."""
    ends = start + np.cumsum(segments, axis=-2)
    starts = np.concatenate(
        [np.broadcast_to(start, ends[..., :1, :].shape), ends[..., :-1, :]], axis=-2
    )
    return starts, ends[..., -1, :]


def forward_kinematics(
    model: ArmModel, q: ArrayLike, dq: ArrayLike | None = None, ddq: ArrayLike | None = None
) -> Kinematics:
    """Joint, tip and COM positions (and velocities/accelerations when given q̇, q̈)."""
    q = np.asarray(q, dtype=np.float64)
    theta = np.cumsum(q, axis=-1)
    u = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # link directions (..., n, 2)
    u_perp = _perp(u)
    segments = model.lengths[:, None] * u
    offsets = model.com[:, 0, None] * u + model.com[:, 1, None] * u_perp  # joint → COM
    base = np.array([model.base_length, 0.0])
    joints, tip = _chain(base, segments)
    coms = joints + offsets
    jac = np.swapaxes(_perp(tip[..., None, :] - joints), -1, -2)
    fields: dict[str, FloatArray] = {}
    if dq is not None or ddq is not None:
        omega = np.cumsum(
            np.broadcast_to(np.asarray(dq if dq is not None else 0.0, float), q.shape), axis=-1
        )
        seg_vel = (model.lengths * omega)[..., None] * u_perp
        joint_vel, tip_vel = _chain(np.zeros(2), seg_vel)
        fields.update(
            joint_velocities=joint_vel,
            tip_velocity=tip_vel,
            com_velocities=joint_vel + omega[..., None] * _perp(offsets),
        )
        if ddq is not None:
            alpha = np.cumsum(np.broadcast_to(np.asarray(ddq, float), q.shape), axis=-1)
            w2 = (omega * omega)[..., None]
            seg_acc = model.lengths[:, None] * (alpha[..., None] * u_perp - w2 * u)
            joint_acc, tip_acc = _chain(np.zeros(2), seg_acc)
            fields.update(
                joint_accelerations=joint_acc,
                tip_acceleration=tip_acc,
                com_accelerations=joint_acc + alpha[..., None] * _perp(offsets) - w2 * offsets,
            )
    return Kinematics(angles=theta, joints=joints, tip=tip, coms=coms, jacobian=jac, **fields)


@kernel  # numba.njit(cache=True, nogil=True), compiled on first use
def _tip_kernel(P, base_length, q, out):
    theta = 0.0
    x = base_length
    y = 0.0
    for i in range(q.shape[0]):
        theta += q[i]
        x += P[i, 0] * math.cos(theta)
        y += P[i, 0] * math.sin(theta)
    out[0] = x
    out[1] = y


def tip_position(model: ArmModel, q: ArrayLike) -> FloatArray:
    """Tip position (..., 2)."""
    if type(q) is np.ndarray and q.shape == model.state_shape:
        # One state (the per-step case in the loop): a compiled loop beats ~10 numpy calls.
        out = np.empty(2)
        _tip_kernel(model.packed, model.base_length, q, out)
        return out
    q = np.asarray(q, dtype=np.float64)
    theta = np.cumsum(q, axis=-1)
    x = model.base_length + np.sum(model.lengths * np.cos(theta), axis=-1)
    y = np.sum(model.lengths * np.sin(theta), axis=-1)
    return np.stack([x, y], axis=-1)


def jacobian(model: ArmModel, q: ArrayLike) -> FloatArray:
    """Endpoint Jacobian J(q), shape (..., 2, n): ṗ_tip = J q̇."""
    q = np.asarray(q, dtype=np.float64)
    theta = np.cumsum(q, axis=-1)
    seg = model.lengths * np.stack([np.cos(theta), np.sin(theta)], axis=-2)  # (..., 2, n)
    # Tip relative to joint i = sum of the segments from link i on: a reversed cumsum.
    rel = np.flip(np.cumsum(np.flip(seg, axis=-1), axis=-1), axis=-1)
    return np.stack([-rel[..., 1, :], rel[..., 0, :]], axis=-2)


def jdot_qdot(model: ArmModel, q: ArrayLike, dq: ArrayLike) -> FloatArray:
    """The velocity-product term J̇ q̇ (..., 2): the tip acceleration when q̈ = 0."""
    q = np.asarray(q, dtype=np.float64)
    theta = np.cumsum(q, axis=-1)
    omega = np.cumsum(np.broadcast_to(np.asarray(dq, dtype=np.float64), q.shape), axis=-1)
    w2l = model.lengths * omega * omega
    return -np.stack(
        [np.sum(w2l * np.cos(theta), axis=-1), np.sum(w2l * np.sin(theta), axis=-1)], axis=-1
    )


# Inverse kinematics builds on the functions above; re-exported so that
# `from skelarm.kinematics import inverse_kinematics` works as documented.
from skelarm.ik import IKResult, inverse_kinematics, two_link_ik  # noqa: E402
