"""Joint-space trackers: `JointPD`, `InverseDynamicsFeedforwardPD`, `ComputedTorque`.

Each follows the task's joint reference q_r(t), q̇_r(t), q̈_r(t) (built once, from the
arm's initial state, by the task type's reference builder) with the tracking errors
e = q_r − q and ė = q̇_r − q̇:

========================  ================================  ===================================  =========
type                      class                             law                                  defaults
========================  ================================  ===================================  =========
``joint_pd``              `JointPD`                         τ = Kp e + Kd ė                      kp 300, kd 40
``inverse_dynamics_pd``   `InverseDynamicsFeedforwardPD`    τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė  kp 100, kd 20
``computed_torque``       `ComputedTorque`                  τ = M(q)(q̈_r + Kd ė + Kp e) + h(q, q̇)  kp 200, kd 30
========================  ================================  ===================================  =========

Keys of ``[controller]`` (all three):

* ``kp`` — stiffness, N·m/rad (``joint_pd``, ``inverse_dynamics_pd``) or 1/s²
  (``computed_torque``, where it multiplies an acceleration): one number or one per joint.
* ``kd`` — damping, N·m·s/rad or 1/s likewise.

The model-based laws (``inverse_dynamics_pd``, ``computed_torque``) also compensate
gravity and viscous joint friction. They are not ``[controller]`` keys: the kernel passes
the plant's ``[simulator].gravity`` (m/s²) and ``[simulator].friction`` (N·m·s/rad) to
every builder as ``params["gravity"]`` / ``params["friction"]`` (absent: none), so the
model always matches the simulated arm. ``joint_pd`` receives and ignores them.

ID and h are computed by the recursive Newton–Euler algorithm: computed torque is a
single ``rnea(q, q̇, q̈_r + Kd ė + Kp e)`` call, which equals M(q)(…) + h(q, q̇).
Each law is one compiled function (`skelarm_ctrl_classic.laws`) that both the Python
`control` and the compiled whole-run loop call (`JointTracker.compiled_law`).

Channels logged every frame: ``q_ref`` (q_r, rad) and ``error`` (e = q_r − q, rad),
columns q1..qn.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, TypeVar

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo, Controller, JointReference, Skeleton
from skelarm.compiled import CompiledLaw, joint_reference_table, no_update
from skelarm.config import Gain, Positive, Vec2, expand_gain, structure
from skelarm.task import Task
from skelarm_ctrl_classic.laws import (
    computed_torque_arms,
    computed_torque_law,
    inverse_dynamics_pd_arms,
    inverse_dynamics_pd_law,
    joint_pd_arms,
    joint_pd_law,
    work_size,
)

__all__ = [
    "ComputedTorque",
    "ComputedTorqueParams",
    "InverseDynamicsFeedforwardPD",
    "InverseDynamicsPDParams",
    "JointPD",
    "JointPDParams",
    "JointTracker",
    "TrackerParams",
    "build_computed_torque",
    "build_inverse_dynamics_pd",
    "build_joint_pd",
]

FloatArray = NDArray[np.float64]

# Defaults of SPEC §7 (module constants: attrs defaults must not be calls).
_JOINT_PD_KP, _JOINT_PD_KD = Gain(300.0), Gain(40.0)
_ID_PD_KP, _ID_PD_KD = Gain(100.0), Gain(20.0)
_CT_KP, _CT_KD = Gain(200.0), Gain(30.0)
_DT = Positive(0.002)


@attrs.frozen
class TrackerParams:
    """The keys every joint tracker takes besides its gains: the model terms the kernel
    passes in from ``[simulator]`` (``gravity`` m/s², ``friction`` N·m·s/rad) and ``dt`` (s)."""

    gravity: Vec2 | None = None
    friction: Gain | None = None
    dt: Positive = _DT


@attrs.frozen
class JointPDParams(TrackerParams):
    """``[controller]`` keys of ``joint_pd``: kp (N·m/rad), kd (N·m·s/rad)."""

    kp: Gain = _JOINT_PD_KP
    kd: Gain = _JOINT_PD_KD


@attrs.frozen
class InverseDynamicsPDParams(TrackerParams):
    """``[controller]`` keys of ``inverse_dynamics_pd``: kp (N·m/rad), kd (N·m·s/rad)."""

    kp: Gain = _ID_PD_KP
    kd: Gain = _ID_PD_KD


@attrs.frozen
class ComputedTorqueParams(TrackerParams):
    """``[controller]`` keys of ``computed_torque``: kp (1/s²), kd (1/s)."""

    kp: Gain = _CT_KP
    kd: Gain = _CT_KD


@functools.cache
def _channels(num_joints: int) -> dict[str, ChannelInfo]:
    """The trackers' channels for ``num_joints`` joints (made once: a study builds many)."""
    columns = tuple(f"q{i + 1}" for i in range(num_joints))
    return {
        "q_ref": ChannelInfo(unit="rad", label="joint reference", columns=columns),
        "error": ChannelInfo(unit="rad", label="joint tracking error", columns=columns),
    }


class JointTracker(Controller):
    """Shared machinery of the joint trackers: the reference, gains, model terms, channels.

    Subclasses name their compiled law (``law``, from `skelarm_ctrl_classic.laws`); both
    the Python `control` and the compiled run call it (`compiled_law`).
    """

    law: Any = None
    arms: Any = None  # the law over a block of arms (CompiledLaw.arms)

    def __init__(
        self,
        reference: JointReference,
        kp: ArrayLike,
        kd: ArrayLike,
        *,
        gravity: ArrayLike | None = None,
        friction: ArrayLike = 0.0,
        num_joints: int,
    ) -> None:
        self.reference = reference
        self.kp = np.array(kp, dtype=np.float64).reshape(num_joints)
        self.kd = np.array(kd, dtype=np.float64).reshape(num_joints)
        self.gravity = (
            np.zeros(2) if gravity is None else np.array(gravity, dtype=np.float64).reshape(2)
        )
        given = np.asarray(friction, dtype=np.float64)
        self.friction = (
            given.copy()
            if given.shape == (num_joints,)
            else np.broadcast_to(given, (num_joints,)).copy()
        )
        self._channels = dict(_channels(num_joints))  # its own table of shared (frozen) infos
        # A sampled reference's table is the law's (the law copies it into its own);
        # any other is sampled in Python per call into a one-row table (then only the
        # Python loop can run it).
        table = joint_reference_table(reference)
        self._sampled = table is not None
        self._compiled = CompiledLaw(
            self.law,
            no_update,
            params=np.concatenate([self.kp, self.kd, self.gravity, self.friction]),
            state=np.zeros(1),
            channels=self._channels,
            reference=table if table is not None else np.zeros((1, 1 + 3 * num_joints)),
            work=np.zeros(work_size(num_joints)),
            num_joints=num_joints,
            arms=self.arms,
        )

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        """``q_ref`` and ``error`` (rad, columns q1..qn)."""
        return self._channels

    def compiled_law(self) -> CompiledLaw | None:
        """The tracker's law with its gains and reference table (None: reference not sampled)."""
        return self._compiled if self._sampled else None

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """Torques (N·m) from the reference sample at ``t`` and the state of ``skeleton``."""
        if not self._sampled:
            row = self._compiled.reference
            row[0, 0] = t
            row[0, 1:] = np.concatenate(self.reference.sample(t))
        return self._compiled.control(t, skeleton.model.packed, skeleton.q, skeleton.dq)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """The reference and the error of the last `control` call."""
        return self._compiled.channel_values()


class JointPD(JointTracker):
    """``joint_pd``: τ = Kp e + Kd ė. No model terms (gravity is not compensated).

    Keys: kp 300 N·m/rad, kd 40 N·m·s/rad (scalar or per joint). Channels q_ref, error.
    """

    law = staticmethod(joint_pd_law)
    arms = staticmethod(joint_pd_arms)


class InverseDynamicsFeedforwardPD(JointTracker):
    """``inverse_dynamics_pd``: τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė.

    The feedforward is the torque that produces the reference motion exactly (with the
    configured gravity and friction); PD corrects what it misses. Keys: kp 100 N·m/rad,
    kd 20 N·m·s/rad, gravity, friction. Channels q_ref, error.
    """

    law = staticmethod(inverse_dynamics_pd_law)
    arms = staticmethod(inverse_dynamics_pd_arms)


class ComputedTorque(JointTracker):
    """``computed_torque``: τ = M(q)(q̈_r + Kd ė + Kp e) + h(q, q̇).

    Linearises the arm: with an exact model the error obeys ë + Kd ė + Kp e = 0 for each
    joint. Computed as one ``rnea(q, q̇, q̈_r + Kd ė + Kp e)``. Keys: kp 200 1/s², kd 30 1/s,
    gravity, friction. Channels q_ref, error.
    """

    law = staticmethod(computed_torque_law)
    arms = staticmethod(computed_torque_arms)


TrackerT = TypeVar("TrackerT", bound="JointTracker")
_TrackerParams = JointPDParams | InverseDynamicsPDParams | ComputedTorqueParams
"""The gain-carrying parameter classes (each has kp and kd)."""


def _build(
    cls: type[TrackerT],
    params_cls: type[_TrackerParams],
    params: dict[str, Any],
    skeleton: Skeleton,
    task: Task,
) -> TrackerT:
    parsed = structure(params, params_cls, path=("controller",))
    n = skeleton.num_joints
    kp = expand_gain(parsed.kp, n, ("controller", "kp"))
    kd = expand_gain(parsed.kd, n, ("controller", "kd"))
    friction = (
        np.zeros(n)
        if parsed.friction is None
        else expand_gain(parsed.friction, n, ("controller", "friction"))
    )
    reference = task.joint_reference(skeleton, parsed.dt)
    return cls(reference, kp, kd, gravity=parsed.gravity, friction=friction, num_joints=n)


def build_joint_pd(params: dict[str, Any], skeleton: Skeleton, task: Task) -> JointPD:
    """Builder of ``joint_pd`` (``params`` = the ``[controller]`` table without type, plus dt)."""
    return _build(JointPD, JointPDParams, params, skeleton, task)


def build_inverse_dynamics_pd(
    params: dict[str, Any], skeleton: Skeleton, task: Task
) -> InverseDynamicsFeedforwardPD:
    """Builder of ``inverse_dynamics_pd``."""
    return _build(InverseDynamicsFeedforwardPD, InverseDynamicsPDParams, params, skeleton, task)


def build_computed_torque(params: dict[str, Any], skeleton: Skeleton, task: Task) -> ComputedTorque:
    """Builder of ``computed_torque``."""
    return _build(ComputedTorque, ComputedTorqueParams, params, skeleton, task)
