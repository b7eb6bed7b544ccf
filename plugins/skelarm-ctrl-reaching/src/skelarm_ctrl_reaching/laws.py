"""The compiled endpoint laws (the `skelarm.compiled` protocol) of the five reaching controllers.

Every law drives the tip through F = k (p_eq − p) − D ṗ, τ = Jᵀ F − c_joint q̇. Layouts
(n joints, o = 3 + n):

* ``params`` = [base length, target x, target y, c_joint (n), law constants from o]:
  ``virtual_spring_damper`` k_task, d_task; ``time_varying_stiffness`` k0, alpha,
  zeta1; the shaping laws k_task, d_task, t1, t2, then r (online), a (position
  dependent) or epsilon, t_adapt (adaptive).
* ``state`` = [retarget pending (1.0 after `set_target`), …]: the stiffness ramp's start
  time (``time_varying_stiffness``); z (2), p_s (2), r, and p0 or p_a (2) (shaping laws).
* ``work`` = tip (2) and the Jacobian (2n) of the current state, 2n + 2 values.
* ``chan`` = endpoint (2), equilibrium (2), then stiffness, or r (and p_a, adaptive).

The rules of `skelarm_ctrl_reaching.controllers` (``stiffness_ramp``,
``position_dependent_ratio``, ``adaptive_ratio``) are compiled functions defined here.
"""

from __future__ import annotations

import math

from skelarm.compiled import compiled_function, tip_jacobian

__all__ = [
    "DEGENERATE_DISTANCE",
    "adaptive_ratio",
    "adaptive_shaping_law",
    "adaptive_shaping_update",
    "endpoint_force_torque",
    "lag_step",
    "online_shaping_update",
    "position_dependent_ratio",
    "position_dependent_shaping_update",
    "retarget_update",
    "shaping_law",
    "stiffness_ramp",
    "time_varying_stiffness_law",
    "time_varying_stiffness_update",
    "virtual_spring_damper_law",
    "work_size",
]

DEGENERATE_DISTANCE = 1e-9
"""Distances (m) at or below this count as zero in the ratio rules (no reach to shape)."""


def work_size(num_joints: int) -> int:
    """Length of the ``work`` array of every endpoint law."""
    return 2 * num_joints + 2


# --------------------------------------------------------------------------------------
# Pure rules (callable from Python too)
# --------------------------------------------------------------------------------------
@compiled_function
def stiffness_ramp(t, k0, alpha):
    """k(t) = k0 [1 − (1 + αt + α²t²/2) e^(−αt)] (N/m), and 0 for t ≤ 0.

    The stiffness of a critically shaped third-order rise: k(0) = k̇(0) = k̈(0) = 0,
    k → k0 as t → ∞ (Sekimoto & Arimoto 2006).
    """
    if t <= 0.0:
        return 0.0
    at = alpha * t
    return k0 * (1.0 - (1.0 + at + 0.5 * at * at) * math.exp(-at))


@compiled_function
def position_dependent_ratio(d, a):
    """r = clip(½ (√((d − 1)² + 4a) − (d − 1)), 0, 1): the positive root of r² + (d − 1) r = a.

    ``d`` is the remaining fraction of the reach (1 at the start, 0 at the target):
    r = √a at d = 1 (a gentle start) and r = 1 at d = 0.
    """
    b = d - 1.0
    return min(max(0.5 * (math.sqrt(b * b + 4.0 * a) - b), 0.0), 1.0)


@compiled_function
def adaptive_ratio(remaining, span, epsilon):
    """r = clip(1 − (1 − ε) rem/span, ε, 1), and 1 when span ≤ 1e-9 m.

    ``remaining`` = ‖target − p‖, ``span`` = ‖target − p_a‖ with p_a the apparent
    initial point: r = ε at the start of a reach, rising to 1 at the target.
    """
    if span <= DEGENERATE_DISTANCE:
        return 1.0
    return min(max(1.0 - (1.0 - epsilon) * remaining / span, epsilon), 1.0)


@compiled_function
def endpoint_force_torque(jac, tip, dq, px, py, k, damping, c_joint, tau):
    """τ = Jᵀ (k (p_eq − p) − D J q̇) − c_joint q̇ into ``tau``, p_eq = (px, py)."""
    n = dq.shape[0]
    vx = 0.0
    vy = 0.0
    for i in range(n):
        vx += jac[0, i] * dq[i]
        vy += jac[1, i] * dq[i]
    fx = k * (px - tip[0]) - damping * vx
    fy = k * (py - tip[1]) - damping * vy
    for i in range(n):
        tau[i] = jac[0, i] * fx + jac[1, i] * fy - c_joint[i] * dq[i]


@compiled_function
def lag_step(z, p_s, ux, uy, t1, t2, dt):
    """Two first-order lags in series, forward Euler: z toward u first, then p_s toward z."""
    z[0] = z[0] + dt * (ux - z[0]) / t1
    z[1] = z[1] + dt * (uy - z[1]) / t1
    p_s[0] = p_s[0] + dt * (z[0] - p_s[0]) / t2
    p_s[1] = p_s[1] + dt * (z[1] - p_s[1]) / t2


# --------------------------------------------------------------------------------------
# Laws
# --------------------------------------------------------------------------------------
@compiled_function
def _spring(P, q, dq, params, work, px, py, k, damping, tau, chan):
    n = q.shape[0]
    tip = work[0:2]
    jac = work[2 : 2 + 2 * n].reshape((2, n))
    tip_jacobian(P, params[0], q, tip, jac)
    endpoint_force_torque(jac, tip, dq, px, py, k, damping, params[3 : 3 + n], tau)
    chan[0] = tip[0]
    chan[1] = tip[1]
    chan[2] = px
    chan[3] = py


@compiled_function
def _tip(P, q, params, work):
    n = q.shape[0]
    tip_jacobian(P, params[0], q, work[0:2], work[2 : 2 + 2 * n].reshape((2, n)))


@compiled_function
def virtual_spring_damper_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """p_eq = target, k = k_task, D = d_task."""
    o = 3 + q.shape[0]
    _spring(P, q, dq, params, work, params[1], params[2], params[o], params[o + 1], tau, chan)


@compiled_function
def retarget_update(t, dt, P, q, dq, params, state, ref, work):
    """A retarget only moves the target (already in ``params``)."""
    state[0] = 0.0


@compiled_function
def time_varying_stiffness_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """p_eq = target, k = stiffness_ramp(t − t_r, k0, α), D = ζ1·k0; logs k."""
    o = 3 + q.shape[0]
    k = stiffness_ramp(t - state[1], params[o], params[o + 1])
    _spring(P, q, dq, params, work, params[1], params[2], k, params[o + 2] * params[o], tau, chan)
    chan[4] = k


@compiled_function
def time_varying_stiffness_update(t, dt, P, q, dq, params, state, ref, work):
    """A retarget restarts the ramp at the first step after it: t_r = t."""
    if state[0] != 0.0:
        state[0] = 0.0
        state[1] = t


@compiled_function
def shaping_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """p_eq = p_s (the lags' output), k = k_task, D = d_task; logs r."""
    o = 3 + q.shape[0]
    _spring(P, q, dq, params, work, state[3], state[4], params[o], params[o + 1], tau, chan)
    chan[4] = state[5]


@compiled_function
def adaptive_shaping_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """`shaping_law`, also logging p_a."""
    shaping_law(t, P, q, dq, params, state, ref, work, tau, chan)
    chan[5] = state[6]
    chan[6] = state[7]


@compiled_function
def _shape(dt, params, state, work, r, n):
    """r is this step's ratio: log it, advance the lags on u = r·target + (1 − r)·p."""
    o = 3 + n
    state[5] = r
    ux = r * params[1] + (1.0 - r) * work[0]
    uy = r * params[2] + (1.0 - r) * work[1]
    lag_step(state[1:3], state[3:5], ux, uy, params[o + 2], params[o + 3], dt)


@compiled_function
def online_shaping_update(t, dt, P, q, dq, params, state, ref, work):
    """r fixed; a retarget keeps the lags."""
    state[0] = 0.0
    _tip(P, q, params, work)
    _shape(dt, params, state, work, params[7 + q.shape[0]], q.shape[0])


@compiled_function
def position_dependent_shaping_update(t, dt, P, q, dq, params, state, ref, work):
    """r from d = ‖target − p‖ / ‖target − p0‖ (0 for a reach of no length)."""
    n = q.shape[0]
    _tip(P, q, params, work)
    if state[0] != 0.0:  # a new reach starts at the tip now
        state[0] = 0.0
        state[6] = work[0]
        state[7] = work[1]
    span = math.hypot(params[1] - state[6], params[2] - state[7])
    d = (
        0.0
        if span <= DEGENERATE_DISTANCE
        else math.hypot(params[1] - work[0], params[2] - work[1]) / span
    )
    _shape(dt, params, state, work, position_dependent_ratio(d, params[7 + n]), n)


@compiled_function
def adaptive_shaping_update(t, dt, P, q, dq, params, state, ref, work):
    """Rapid then slow adaptation of p_a around r = adaptive_ratio(rem, span, ε)."""
    n = q.shape[0]
    o = 3 + n
    _tip(P, q, params, work)
    px = work[0]
    py = work[1]
    if state[0] != 0.0:  # a new reach starts at the tip now
        state[0] = 0.0
        state[6] = px
        state[7] = py
    remaining = math.hypot(params[1] - px, params[2] - py)
    span = math.hypot(params[1] - state[6], params[2] - state[7])
    if span > DEGENERATE_DISTANCE and remaining > span:  # pushed away: restart from here
        state[6] = px
        state[7] = py
        span = remaining
    r = adaptive_ratio(remaining, span, params[o + 4])
    state[6] = state[6] + dt * (px - state[6]) / params[o + 5]
    state[7] = state[7] + dt * (py - state[7]) / params[o + 5]
    _shape(dt, params, state, work, r, n)
