"""``gravity_comp_pd``: a joint PD tracker with gravity compensation.

Law, with the task's joint reference q_r(t), q̇_r(t) and e = q_r − q, ė = q̇_r − q̇::

    τ = g(q) + Kp e + Kd ė

where g(q) are the torques that hold the arm still against gravity (the kernel's
`skelarm.gravity_torques`, evaluated with ``[simulator].gravity``). Without
compensation a PD loop on a vertical arm sags until Kp e balances gravity; with it,
the arm holds any pose with zero steady-state error.

``[controller]`` keys (gains are scalars or one value per joint):

====== ======= ======== ======================================
key    default unit     meaning
====== ======= ======== ======================================
kp     100.0   N·m/rad  proportional gain
kd     15.0    N·m·s/rad derivative gain
====== ======= ======== ======================================

Logged channels: ``q_ref`` (rad), ``error`` (rad), ``gravity_torque`` (N·m).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

import skelarm
from skelarm import ChannelInfo, Controller, JointReference, Skeleton, Task
from skelarm.config import Gain, Positive, Vec2, expand_gain, structure

__all__ = ["GravityCompParams", "GravityCompensatedPD", "build_gravity_comp_pd"]

FloatArray = NDArray[np.float64]


@attrs.frozen
class GravityCompParams:
    """The ``[controller]`` table of ``gravity_comp_pd``.

    ``dt``, ``gravity`` and ``friction`` are not written by users: the kernel adds them
    from ``[simulator]`` to every controller's parameters.
    """

    kp: Gain = Gain(100.0)
    kd: Gain = Gain(15.0)
    dt: Positive = Positive(0.002)
    gravity: Vec2 = Vec2((0.0, 0.0))
    friction: Gain = Gain(0.0)


class GravityCompensatedPD(Controller):
    """τ = g(q) + Kp (q_r − q) + Kd (q̇_r − q̇)."""

    channels: Mapping[str, ChannelInfo] = {
        "q_ref": ChannelInfo("rad", "joint reference"),
        "error": ChannelInfo("rad", "joint error"),
        "gravity_torque": ChannelInfo("N·m", "gravity compensation"),
    }

    def __init__(
        self, kp: ArrayLike, kd: ArrayLike, gravity: ArrayLike, reference: JointReference
    ) -> None:
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.gravity = np.asarray(gravity, dtype=float).reshape(2)
        self.reference = reference
        zeros = np.zeros_like(self.kp)
        self._q_ref, self._error, self._g = zeros, zeros, zeros

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """The torques at time ``t`` for the arm posed at the current state."""
        q_ref, dq_ref, _ = self.reference.sample(t)
        self._q_ref = q_ref
        self._error = q_ref - skeleton.q
        self._g = skelarm.gravity_torques(skeleton.model, skeleton.q, self.gravity)
        return self._g + self.kp * self._error + self.kd * (dq_ref - skeleton.dq)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """The values of ``q_ref``, ``error`` and ``gravity_torque`` at the last `control`."""
        return {"q_ref": self._q_ref, "error": self._error, "gravity_torque": self._g}


def build_gravity_comp_pd(
    params: dict[str, Any], skeleton: Skeleton, task: Task
) -> GravityCompensatedPD:
    """The builder skelarm calls for ``[controller] type = "gravity_comp_pd"``.

    Bad keys raise `skelarm.ConfigError` with their key path (``[controller].kp``…).
    """
    p = structure(params, GravityCompParams, path=("controller",))
    n = skeleton.num_joints
    return GravityCompensatedPD(
        kp=expand_gain(p.kp, n, ("controller", "kp")),
        kd=expand_gain(p.kd, n, ("controller", "kd")),
        gravity=p.gravity,
        reference=task.joint_reference(skeleton, p.dt),
    )
