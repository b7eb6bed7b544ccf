"""The five human-like reaching laws (SPEC §7), each a choice of p_eq, k and D.

Every law drives the tip through F = k (p_eq − p) − D ṗ, τ = Jᵀ F − c_joint q̇
(`skelarm_ctrl_reaching.endpoint`); none compensates gravity.

| class | p_eq | k | D |
|---|---|---|---|
| `VirtualSpringDamper` | target | k_task | d_task |
| `TimeVaryingStiffness` | target | k0 [1 − (1 + αt + α²t²/2) e^(−αt)] | ζ1·k0 |
| `OnlineReferenceShaping` | p_s (lags of r·target + (1 − r)·p, r fixed) | k_task | d_task |
| `PositionDependentShaping` | p_s, r from the remaining fraction d of the reach | k_task | d_task |
| `AdaptiveReferenceShaping` | p_s, r from the distance to an apparent initial point | k_task | d_task |
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo
from skelarm_ctrl_reaching import laws
from skelarm_ctrl_reaching.endpoint import (
    ENDPOINT_CHANNELS,
    RATIO_CHANNEL,
    EndpointController,
    ShapingController,
)

__all__ = [
    "DEGENERATE_DISTANCE",
    "AdaptiveReferenceShaping",
    "OnlineReferenceShaping",
    "PositionDependentShaping",
    "TimeVaryingStiffness",
    "VirtualSpringDamper",
    "adaptive_ratio",
    "position_dependent_ratio",
    "stiffness_ramp",
]

FloatArray = NDArray[np.float64]

# The pure rules are the compiled laws' own (callable from Python with floats).
DEGENERATE_DISTANCE = laws.DEGENERATE_DISTANCE
stiffness_ramp = laws.stiffness_ramp
position_dependent_ratio = laws.position_dependent_ratio
adaptive_ratio = laws.adaptive_ratio


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------
class VirtualSpringDamper(EndpointController):
    """Virtual spring-damper hypothesis (Arimoto & Sekimoto 2006): a fixed spring to the target.

    F = k_task (target − p) − d_task ṗ,  τ = Jᵀ F − c_joint q̇.

    Keys (defaults): ``k_task`` 150 N/m, ``d_task`` 25 N·s/m, ``c_joint`` 0 N·m·s/rad
    (scalar or per joint). Logs ``endpoint``, ``equilibrium`` (= target).
    A retarget only moves the target.
    """

    law = staticmethod(laws.virtual_spring_damper_law)
    update_law = staticmethod(laws.retarget_update)

    def __init__(
        self,
        target: ArrayLike,
        *,
        k_task: float = 150.0,
        d_task: float = 25.0,
        c_joint: ArrayLike = 0.0,
    ):
        super().__init__(target, c_joint=c_joint)
        self.k_task = float(k_task)
        self.d_task = float(d_task)

    def _constants(self) -> list[float]:
        return [self.k_task, self.d_task]

    def damping(self) -> float:
        """D = d_task (N·s/m)."""
        return self.d_task


class TimeVaryingStiffness(EndpointController):
    """Time-varying stiffness (Sekimoto & Arimoto 2006): the spring to the target stiffens smoothly.

    k(t) = k0 [1 − (1 + αt + α²t²/2) e^(−αt)] (0 for t ≤ 0), evaluated at the control
    time t (measured from the start of the reach); D = ζ1·k0 (constant);
    F = k(t) (target − p) − D ṗ,  τ = Jᵀ F − c_joint q̇.

    Keys (defaults): ``k0`` 150 N/m, ``alpha`` 6 1/s, ``zeta1`` 0.15 s, ``c_joint`` 0.
    Logs ``endpoint``, ``equilibrium`` (= target), ``stiffness`` (k, N/m).
    A retarget restarts the ramp: k(t − t_r) with t_r the time of the first step after
    the retarget, so each new reach starts as gently as the first.
    """

    channels: Mapping[str, ChannelInfo] = {
        **ENDPOINT_CHANNELS,
        "stiffness": ChannelInfo(unit="N/m", label="endpoint stiffness k(t)"),
    }
    law = staticmethod(laws.time_varying_stiffness_law)
    update_law = staticmethod(laws.time_varying_stiffness_update)

    def __init__(
        self,
        target: ArrayLike,
        *,
        k0: float = 150.0,
        alpha: float = 6.0,
        zeta1: float = 0.15,
        c_joint: ArrayLike = 0.0,
    ):
        super().__init__(target, c_joint=c_joint)
        self.k0 = float(k0)
        self.alpha = float(alpha)
        self.zeta1 = float(zeta1)

    def _constants(self) -> list[float]:
        return [self.k0, self.alpha, self.zeta1]

    def _initial_state(self, tip: FloatArray) -> list[float]:
        return [0.0]  # the ramp starts at t = 0

    @property
    def start_time(self) -> float:
        """t_r, the start of the current reach (s; 0 unless retargeted)."""
        return float(self._compiled.state[1]) if self._compiled is not None else 0.0

    def damping(self) -> float:
        """D = ζ1·k0 (N·s/m)."""
        return self.zeta1 * self.k0


class OnlineReferenceShaping(ShapingController):
    """Online reference shaping (Seto & Sugihara 2009): the equilibrium trails a blended goal.

    Each step (forward Euler, z first, then p_s from the new z)::

        z   ← z   + dt (r·target + (1 − r)·p − z) / t1
        p_s ← p_s + dt (z − p_s) / t2

    with ``reset`` setting z = p_s = p; p_eq = p_s, k = k_task, D = d_task.

    Keys (defaults): ``k_task`` 150, ``d_task`` 25, ``c_joint`` 0, ``r`` 0.5, ``t1`` 0.2 s,
    ``t2`` 0.2 s. Logs ``endpoint``, ``equilibrium`` (p_s), ``ratio`` (r).
    A retarget keeps the lag states, so p_eq moves on continuously toward the new goal.
    """

    update_law = staticmethod(laws.online_shaping_update)

    def __init__(self, target: ArrayLike, *, r: float = 0.5, **shared: Any):
        super().__init__(target, **shared)
        self.r = float(r)

    def _shaping_constants(self) -> list[float]:
        return [self.r]


class PositionDependentShaping(ShapingController):
    """Position-dependent reference shaping (Seto & Sugihara 2010): r grows as the tip nears the target.

    Each step, before the lags: d = ‖target − p‖ / ‖target − p0‖ (d = 0 when
    ‖target − p0‖ ≤ 1e-9 m; p0 = the tip at ``reset``) and
    r = clip(½ (√((d − 1)² + 4a) − (d − 1)), 0, 1); then the lags of
    `OnlineReferenceShaping` with this r.

    Keys (defaults): ``a`` 0.01, ``t1`` 0.2 s, ``t2`` 0.2 s, ``k_task`` 150, ``d_task`` 25,
    ``c_joint`` 0. Logs ``endpoint``, ``equilibrium``, ``ratio``.
    A retarget makes the tip at the first step after it the new p0 (the lags keep their state).
    """

    update_law = staticmethod(laws.position_dependent_shaping_update)

    def __init__(self, target: ArrayLike, *, a: float = 0.01, **shared: Any):
        super().__init__(target, **shared)
        self.a = float(a)

    def _shaping_constants(self) -> list[float]:
        return [self.a]

    @property
    def start_point(self) -> FloatArray:
        """p0, the tip where the current reach started (m)."""
        return self._law().state[6:8].copy()


class AdaptiveReferenceShaping(ShapingController):
    """Adaptive reference shaping (Seto & Sugihara 2010): r from the distance to an apparent start p_a.

    Each step, in this order: rem = ‖target − p‖, span = ‖target − p_a‖; rapid
    adaptation: if span > 1e-9 and rem > span (the arm was pushed away), p_a ← p and
    span ← rem; r = clip(1 − (1 − ε) rem/span, ε, 1) (r = 1 when span ≤ 1e-9); slow
    adaptation: p_a ← p_a + dt (p − p_a) / t_adapt; then the lags of
    `OnlineReferenceShaping` with this r. ``reset`` sets p_a = p.

    Keys (defaults): ``epsilon`` 0.01, ``t_adapt`` 5 s, ``t1`` 0.2 s, ``t2`` 0.2 s, ``k_task``
    150, ``d_task`` 25, ``c_joint`` 0. Logs ``endpoint``, ``equilibrium``, ``ratio``,
    ``apparent_initial`` (p_a, m). A retarget sets p_a to the tip at the first step after
    it (a new reach starts there; the lags keep their state).
    """

    channels: Mapping[str, ChannelInfo] = {
        **ENDPOINT_CHANNELS,
        **RATIO_CHANNEL,
        "apparent_initial": ChannelInfo(
            unit="m", label="apparent initial point p_a", columns=("x", "y")
        ),
    }
    law = staticmethod(laws.adaptive_shaping_law)
    update_law = staticmethod(laws.adaptive_shaping_update)

    def __init__(
        self, target: ArrayLike, *, epsilon: float = 0.01, t_adapt: float = 5.0, **shared: Any
    ):
        super().__init__(target, **shared)
        self.epsilon = float(epsilon)
        self.t_adapt = float(t_adapt)

    def _shaping_constants(self) -> list[float]:
        return [self.epsilon, self.t_adapt]

    @property
    def apparent_initial(self) -> FloatArray:
        """p_a, the apparent initial point (m), as of the last update."""
        return self._law().state[6:8].copy()

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """``endpoint``, ``equilibrium``, ``ratio`` and ``apparent_initial``."""
        return {**super().log_channels(), "apparent_initial": self.apparent_initial}
