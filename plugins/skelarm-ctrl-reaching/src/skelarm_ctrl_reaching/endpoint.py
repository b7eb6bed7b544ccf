"""The endpoint law every reaching controller shares, and the cascaded lags of the shaping laws.

All five reaching controllers apply the same virtual spring-damper at the tip::

    F = k (p_eq − p) − D ṗ,      ṗ = J q̇
    τ = Jᵀ F − c_joint q̇

and differ only in how the equilibrium point p_eq, the stiffness k and the damping D
are chosen. `EndpointController` implements that law, the target, retargeting and the
``endpoint`` / ``equilibrium`` channels once; subclasses supply p_eq, k and D.
`ShapingController` adds the two cascaded first-order lags that turn a shaped goal
into a smoothly moving equilibrium point (Seto & Sugihara). Gravity is not
compensated: these laws model the arm as a human would drive it, through a spring.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo, Controller, Skeleton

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
    the joint damping (N·m·s/rad), shape (n,).
    """
    tip_velocity = jac @ dq
    force = stiffness * (p_eq - tip) - damping * tip_velocity
    return jac.T @ force - c_joint * dq


def _point(value: ArrayLike, what: str) -> FloatArray:
    point = np.array(value, dtype=np.float64).reshape(-1)
    if point.shape != (2,) or not np.all(np.isfinite(point)):
        raise ValueError(
            f"{what} must be two finite numbers [x, y], got {np.asarray(value).tolist()}"
        )
    return point


class EndpointController(Controller):
    """Base of the reaching controllers: the tip spring-damper law toward an equilibrium point.

    Subclasses override `equilibrium` (p_eq at the current step), `stiffness` (k at
    control time t) and `damping` (D), and advance their own state in `_advance`,
    which `update` calls once per step. ``set_target`` moves the goal live; the
    subclass's `_restart` hook runs at the next `update` (the first step of the new
    reach, when the current tip is known).

    Logs ``endpoint`` (tip p, m) and ``equilibrium`` (p_eq, m).
    """

    channels: Mapping[str, ChannelInfo] = ENDPOINT_CHANNELS

    def __init__(self, target: ArrayLike, *, c_joint: ArrayLike = 0.0):
        self._target = _point(target, "target")
        self.c_joint = np.array(c_joint, dtype=np.float64)
        self._restart_pending = False
        self._endpoint = np.full(2, np.nan)
        self._equilibrium = self._target.copy()

    # -- the goal --------------------------------------------------------------------
    @property
    def target(self) -> FloatArray:
        """The point being reached (m), shape (2,)."""
        return self._target.copy()

    def set_target(self, target: ArrayLike) -> None:
        """Aim at ``target`` (m) from now on; what else restarts is the subclass's `_restart`."""
        self._target = _point(target, "target")
        self._restart_pending = True

    # -- what subclasses provide -----------------------------------------------------
    def equilibrium(self) -> FloatArray:
        """The equilibrium point p_eq (m) for this step (default: the target)."""
        return self._target

    def stiffness(self, t: float) -> float:
        """The endpoint stiffness k (N/m) at control time ``t``."""
        raise NotImplementedError

    def damping(self) -> float:
        """The endpoint damping D (N·s/m)."""
        raise NotImplementedError

    def _initialize(self, skeleton: Skeleton) -> None:
        """Set the internal state from the arm at rest before the first step."""

    def _restart(self, t: float, skeleton: Skeleton) -> None:
        """Begin a new reach at time ``t`` from the current tip after a retarget."""

    def _advance(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """Advance the internal state by one step."""

    # -- the loop --------------------------------------------------------------------
    def reset(self, skeleton: Skeleton) -> None:
        """Start from ``skeleton``'s state, aiming at the current target."""
        self._restart_pending = False
        self._initialize(skeleton)

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """Advance the controller's state once per step (a pending retarget first)."""
        if self._restart_pending:
            self._restart_pending = False
            self._restart(t, skeleton)
        self._advance(t, skeleton, dt)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """τ = Jᵀ (k (p_eq − p) − D J q̇) − c_joint q̇ at the current state."""
        tip = skeleton.tip
        p_eq = self.equilibrium()
        tau = endpoint_torque(
            skeleton.jacobian(),
            tip,
            skeleton.dq,
            p_eq,
            self.stiffness(t),
            self.damping(),
            self.c_joint,
        )
        self._endpoint = tip.copy()
        self._equilibrium = p_eq.copy()
        return tau

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """``endpoint`` and ``equilibrium`` as of the last `control`."""
        return {"endpoint": self._endpoint, "equilibrium": self._equilibrium}


class CascadedLags:
    """Two first-order lags in series, advanced by forward Euler.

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
        self.z = self.z + dt * (u - self.z) / self.t1
        self.p_s = self.p_s + dt * (self.z - self.p_s) / self.t2
        return self.p_s


class ShapingController(EndpointController):
    """A spring-damper whose equilibrium is the lagged, shaped goal (Seto & Sugihara).

    ``shared`` keyword arguments of the subclasses: ``k_task`` (150 N/m), ``d_task``
    (25 N·s/m), ``t1``, ``t2`` (0.2 s) and ``c_joint`` (0 N·m·s/rad).

    Each `update`: r = `shaping_ratio` (the subclass's rule, which may advance its own
    state), then the lags advance on u = r·target + (1 − r)·p; p_eq = p_s. With r < 1
    the goal starts near the tip, so the arm starts gently. `reset` sets z = p_s = p.
    Logs ``ratio`` (r) besides ``endpoint`` and ``equilibrium``.
    """

    channels: Mapping[str, ChannelInfo] = {**ENDPOINT_CHANNELS, **RATIO_CHANNEL}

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
        self.lags = CascadedLags(t1, t2)
        self.ratio = np.nan

    def shaping_ratio(self, t: float, tip: FloatArray, dt: float) -> float:
        """The ratio r in [0, 1] for this step (called once per `update`, before the lags)."""
        raise NotImplementedError

    def equilibrium(self) -> FloatArray:
        """p_eq = p_s, the output of the second lag."""
        return self.lags.p_s

    def stiffness(self, t: float) -> float:
        """k = k_task (N/m)."""
        return self.k_task

    def damping(self) -> float:
        """D = d_task (N·s/m)."""
        return self.d_task

    def _initialize(self, skeleton: Skeleton) -> None:
        self.lags.reset(skeleton.tip)
        self.ratio = np.nan

    def _advance(self, t: float, skeleton: Skeleton, dt: float) -> None:
        tip = skeleton.tip
        r = self.shaping_ratio(t, tip, dt)
        self.ratio = r
        self.lags.advance(r * self._target + (1.0 - r) * tip, dt)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """``endpoint``, ``equilibrium`` and ``ratio``."""
        return {**super().log_channels(), "ratio": self.ratio}
