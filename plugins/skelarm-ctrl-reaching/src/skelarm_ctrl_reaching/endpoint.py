"""The endpoint law every reaching controller shares, and the cascaded lags of the shaping laws.

All five reaching controllers apply the same virtual spring-damper at the tip::

    F = k (p_eq − p) − D ṗ,      ṗ = J q̇
    τ = Jᵀ F − c_joint q̇

and differ only in how the equilibrium point p_eq, the stiffness k and the damping D
are chosen. `EndpointController` implements the target, retargeting and the
``endpoint`` / ``equilibrium`` channels once; each subclass names its compiled law
(`skelarm_ctrl_reaching.laws`), which the Python loop and the compiled run both call.
`ShapingController` adds the two cascaded first-order lags that turn a shaped goal
into a smoothly moving equilibrium point (Seto & Sugihara). Gravity is not
compensated: these laws model the arm as a human would drive it, through a spring.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo, Controller, Skeleton
from skelarm.compiled import CompiledLaw, tip_jacobian
from skelarm_ctrl_reaching import laws

__all__ = [
    "ENDPOINT_CHANNELS",
    "RATIO_CHANNEL",
    "CascadedLags",
    "EndpointController",
    "ShapingController",
    "endpoint_torque",
]

FloatArray = NDArray[np.float64]

ENDPOINT_CHANNELS: Mapping[str, ChannelInfo] = {
    "endpoint": ChannelInfo(unit="m", label="endpoint (tip) position", columns=("x", "y")),
    "equilibrium": ChannelInfo(unit="m", label="equilibrium point p_eq", columns=("x", "y")),
}
"""The channels every endpoint controller logs."""

RATIO_CHANNEL: Mapping[str, ChannelInfo] = {
    "ratio": ChannelInfo(unit="", label="shaping ratio r"),
}
"""The shaping ratio r, logged by the three shaping laws."""


def endpoint_torque(
    jac: FloatArray,
    tip: FloatArray,
    dq: FloatArray,
    p_eq: FloatArray,
    stiffness: float,
    damping: float,
    c_joint: FloatArray,
) -> FloatArray:
    """τ = Jᵀ (k (p_eq − p) − D J q̇) − c_joint q̇ (N·m), shape (n,).

    ``jac`` is the endpoint Jacobian (2, n), ``tip`` the tip position p (m), ``dq`` the
    joint velocities (rad/s), ``stiffness`` k (N/m), ``damping`` D (N·s/m) and ``c_joint``
    the joint damping (N·m·s/rad), shape (n,). (The compiled laws' own function,
    `skelarm_ctrl_reaching.laws.endpoint_force_torque`.)
    """
    dq = np.ascontiguousarray(dq, dtype=np.float64)
    tau = np.empty(dq.shape[0])
    laws.endpoint_force_torque(
        np.ascontiguousarray(jac, dtype=np.float64),
        np.ascontiguousarray(tip, dtype=np.float64),
        dq,
        float(p_eq[0]),
        float(p_eq[1]),
        float(stiffness),
        float(damping),
        np.ascontiguousarray(np.broadcast_to(c_joint, dq.shape), dtype=np.float64),
        tau,
    )
    return tau


def _point(value: ArrayLike, what: str) -> FloatArray:
    point = np.array(value, dtype=np.float64).reshape(-1)
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise ValueError(
            f"{what} must be two finite numbers [x, y], got {np.asarray(value).tolist()}"
        )
    return point


class EndpointController(Controller):
    """Base of the reaching controllers: the tip spring-damper law toward an equilibrium point.

    Each subclass names its compiled ``law`` and ``update`` (`skelarm_ctrl_reaching.laws`),
    its constants (`_constants`) and its initial state (`_initial_state`); `reset` packs
    them into a `CompiledLaw`, which the Python `update`/`control` and the compiled run
    (`compiled_law`) both call. ``set_target`` moves the goal live; the law's own restart
    rule runs at the next update (the first step of the new reach, when the tip is known).

    Logs ``endpoint`` (tip p, m) and ``equilibrium`` (p_eq, m).
    """

    channels: Mapping[str, ChannelInfo] = ENDPOINT_CHANNELS
    law: Any = staticmethod(laws.virtual_spring_damper_law)
    update_law: Any = staticmethod(laws.retarget_update)
    state_size = 1
    """Length of the law's state: the retarget flag, then the subclass's own."""

    def __init__(self, target: ArrayLike, *, c_joint: ArrayLike = 0.0):
        self._target = _point(target, "target")
        self.c_joint = np.array(c_joint, dtype=np.float64)
        self._compiled: CompiledLaw | None = None

    # -- the goal --------------------------------------------------------------------
    @property
    def target(self) -> FloatArray:
        """The point being reached (m), shape (2,)."""
        return self._target.copy()

    def set_target(self, target: ArrayLike) -> None:
        """Aim at ``target`` (m) from now on; what else restarts is the law's restart rule."""
        self._target = _point(target, "target")
        if self._compiled is not None:
            self._compiled.params[1:3] = self._target
            self._compiled.state[0] = 1.0

    # -- what subclasses provide -----------------------------------------------------
    def _constants(self) -> list[float]:
        """The law's constants after [base, target, c_joint] in ``params``."""
        raise NotImplementedError

    def _initial_state(self, tip: FloatArray) -> list[float]:
        """The law's state after the retarget flag, with the arm at rest at ``tip``."""
        return []

    # -- the loop --------------------------------------------------------------------
    def reset(self, skeleton: Skeleton) -> None:
        """Start from ``skeleton``'s state, aiming at the current target."""
        model = skeleton.model
        n = model.num_joints
        c_joint = np.broadcast_to(self.c_joint, (n,))
        tip, jac = np.empty(2), np.empty((2, n))
        tip_jacobian(model.packed, float(model.base_length), skeleton.q, tip, jac)
        channels = self.channel_info()
        self._compiled = CompiledLaw(
            self.law,
            self.update_law,
            params=[model.base_length, *self._target, *c_joint, *self._constants()],
            state=[0.0, *self._initial_state(tip)],
            channels=channels,
            work=np.zeros(laws.work_size(n)),
            num_joints=n,
        )
        self._compiled.chan[:2] = np.nan  # nothing logged before the first control
        self._compiled.chan[2:4] = self._target

    def _law(self) -> CompiledLaw:
        if self._compiled is None:
            raise RuntimeError(f"{type(self).__name__}.reset(skeleton) must be called first")
        return self._compiled

    def compiled_law(self) -> CompiledLaw | None:
        """The law, its constants and its state (as of `reset`)."""
        return self._law()

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """Advance the law's state once per step (a pending retarget first)."""
        self._law().advance(t, dt, skeleton.model.packed, skeleton.q, skeleton.dq)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """τ = Jᵀ (k (p_eq − p) − D J q̇) − c_joint q̇ at the current state."""
        return self._law().control(t, skeleton.model.packed, skeleton.q, skeleton.dq)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """``endpoint`` and ``equilibrium`` (and the law's own) as of the last `control`."""
        if self._compiled is None:
            return {"endpoint": np.full(2, np.nan), "equilibrium": self._target.copy()}
        return self._compiled.channel_values()


class CascadedLags:
    """Two first-order lags in series, advanced by forward Euler (the laws' `lag_step`).

    One step, z first, then p_s from the new z::

        z   ← z   + dt (u − z)   / t1
        p_s ← p_s + dt (z − p_s) / t2
    """

    def __init__(self, t1: float, t2: float):
        self.t1 = float(t1)
        self.t2 = float(t2)
        self.z = np.zeros(2)
        self.p_s = np.zeros(2)

    def reset(self, point: FloatArray) -> None:
        """Both lags at rest at ``point``: z = p_s = point."""
        self.z = np.array(point, dtype=np.float64)
        self.p_s = self.z.copy()

    def advance(self, u: FloatArray, dt: float) -> FloatArray:
        """One step toward the input ``u``; returns the new output p_s."""
        laws.lag_step(self.z, self.p_s, float(u[0]), float(u[1]), self.t1, self.t2, float(dt))
        return self.p_s


class ShapingController(EndpointController):
    """A spring-damper whose equilibrium is the lagged, shaped goal (Seto & Sugihara).

    ``shared`` keyword arguments of the subclasses: ``k_task`` (150 N/m), ``d_task``
    (25 N·s/m), ``t1``, ``t2`` (0.2 s) and ``c_joint`` (0 N·m·s/rad).

    Each update: r = the subclass's ratio rule (which may advance its own state), then
    the lags advance on u = r·target + (1 − r)·p; p_eq = p_s. With r < 1 the goal
    starts near the tip, so the arm starts gently. `reset` sets z = p_s = p.
    Logs ``ratio`` (r) besides ``endpoint`` and ``equilibrium``.
    """

    channels: Mapping[str, ChannelInfo] = {**ENDPOINT_CHANNELS, **RATIO_CHANNEL}
    law: Any = staticmethod(laws.shaping_law)
    state_size = 8

    def __init__(
        self,
        target: ArrayLike,
        *,
        k_task: float = 150.0,
        d_task: float = 25.0,
        t1: float = 0.2,
        t2: float = 0.2,
        c_joint: ArrayLike = 0.0,
    ):
        super().__init__(target, c_joint=c_joint)
        self.k_task = float(k_task)
        self.d_task = float(d_task)
        self.t1 = float(t1)
        self.t2 = float(t2)

    def _shaping_constants(self) -> list[float]:
        """The ratio rule's constants (after k_task, d_task, t1, t2)."""
        raise NotImplementedError

    def _constants(self) -> list[float]:
        return [self.k_task, self.d_task, self.t1, self.t2, *self._shaping_constants()]

    def _initial_state(self, tip: FloatArray) -> list[float]:
        # z = p_s = p; r not yet computed; p0 / p_a = p.
        return [*tip, *tip, np.nan, *tip]

    def damping(self) -> float:
        """D = d_task (N·s/m)."""
        return self.d_task

    @property
    def ratio(self) -> float:
        """r of the last update (NaN before the first)."""
        return float(self._compiled.state[5]) if self._compiled is not None else np.nan

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """``endpoint``, ``equilibrium`` (last `control`) and ``ratio`` (last update)."""
        return {**super().log_channels(), "ratio": self.ratio}
