"""Plant step kernels: the integrator and the joint-limit model, selectable per run.

``[simulator]`` picks them (``integrator``, ``limits``); the Python loop
(`skelarm.Simulation`) and compiled run loops call the same kernel, `plant_step`.

Integrators
    ``semi_implicit_euler`` (code `SEMI_IMPLICIT_EULER`, the default): q̈ from the
    dynamics, q̇ += q̈ dt, q += q̇ dt.
    ``rk4`` (code `RK4`): the classical fourth-order Runge–Kutta step on (q, q̇), with
    τ and the tip force held over the step. Energy-accurate (a passive arm keeps its
    energy to ~1e-9 per second at dt = 2 ms, where semi-implicit Euler drifts by %).

Joint limits (only when ``enforce_limits``; code `NO_LIMITS` otherwise)
    ``clamp`` (code `CLAMP`, the default): after the step a joint past a stop is put
    back on it and its velocity is set to zero; the other joints never feel the stop.
    ``constraint`` (code `CONSTRAINT`): each stop is a unilateral constraint.

    * In the dynamics, a joint resting on a stop (at it, not moving away) may be held
      there by a constraint torque that can only push: the accelerations solve
      M q̈ = τ + Jᵀf − h + r with, for each such joint, r_i pushing away from the stop,
      q̈_i not into it, and r_i q̈_i = 0 (a linear complementarity problem; M is
      positive definite so it has exactly one solution, found by Murty's least-index
      principal pivoting). The other joints feel r; a joint leaves its stop as soon
      as holding it would need a pulling torque.
    * At the end of the step a joint past its stop is put on it, and the velocity into
      every stop is removed by an inelastic impulse p through the mass matrix:
      M q̇⁺ = M q̇ + p with the same complementarity at the velocity level. Such an
      impulse changes the kinetic energy by −½ pᵀ M⁻¹ p ≤ 0: an impact never adds
      energy (zeroing one velocity, as ``clamp`` does, can).

    Until a stop is touched, ``constraint`` runs are bit-identical to ``clamp`` runs.

All kernels are numba-compiled (cached on disk) and take flat float64 arrays; nothing
is checked, so pass C-contiguous float64 arrays of the right shapes and Python ints for
the codes. ``P`` is ``ArmModel.packed`` (n, 7): length, mass, inertia, com x, com y,
q min, q max.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from skelarm.config import INTEGRATORS, LIMIT_MODELS
from skelarm.dynamics import (
    _cholesky_factor,
    _cholesky_substitute,
    _forward_dynamics_kernel,
    _mass_matrix_kernel,
    _rnea_kernel,
    _step_kernel,
)
from skelarm.lazyjit import kernel
from skelarm.model import ArmModel

__all__ = [
    "CLAMP",
    "CONSTRAINT",
    "INTEGRATORS",
    "LIMIT_MODELS",
    "NO_LIMITS",
    "RK4",
    "SEMI_IMPLICIT_EULER",
    "advance",
    "constrained_forward_dynamics",
    "impact",
    "integrator_code",
    "limits_code",
    "plant_step",
    "unilateral_solve",
]

# Kernel codes. An integrator's code is its index in `INTEGRATORS`; a limit model's
# is its index in `LIMIT_MODELS` + 1 (0: limits not enforced).
SEMI_IMPLICIT_EULER = 0
RK4 = 1
NO_LIMITS = 0
CLAMP = 1
CONSTRAINT = 2

FloatArray = NDArray[np.float64]
_MAX_PIVOTS = 64  # Murty's method needs a handful of pivots on these sizes; a cap for safety

_jit = kernel  # numba.njit(cache=True, nogil=True), compiled on first use


def integrator_code(name: str) -> int:
    """The kernel code of an integrator name (``"semi_implicit_euler"`` → 0, ``"rk4"`` → 1)."""
    return INTEGRATORS.index(name)


def limits_code(name: str, enforce_limits: bool = True) -> int:
    """The kernel code of a limit model: `NO_LIMITS` unless ``enforce_limits``, else
    `CLAMP` (``"clamp"``) or `CONSTRAINT` (``"constraint"``)."""
    if not enforce_limits:
        return NO_LIMITS
    return LIMIT_MODELS.index(name) + 1


@_jit
def unilateral_solve(M, b, side, active, x):
    """Solve M x = b + r with unilateral conditions on the joints where ``side`` ≠ 0.

    ``side[i]`` is +1 for a joint against its lower stop, −1 against its upper stop,
    0 for a free joint (r_i = 0). For the others: side_i·x_i ≥ 0 (not into the stop),
    side_i·r_i ≥ 0 (the stop only pushes) and r_i·x_i = 0. ``active`` (bool, n) is the
    starting guess of the joints held (x_i = 0); on return it is the held set. M is
    symmetric positive definite and is not modified; x (n) is the output (NaN when a
    reduced M is not positive definite).

    Call from numba: ``unilateral_solve(M, b, side, active, x_out)``.
    """
    n = b.shape[0]
    W = np.empty((n, n))
    free = np.empty(n, dtype=np.int64)
    bf = np.empty(n)
    xf = np.empty(n)
    for _ in range(_MAX_PIVOTS):
        # The motion with the held joints fixed: M_FF x_F = b_F.
        m = 0
        for i in range(n):
            if not active[i]:
                free[m] = i
                m += 1
        for a in range(m):
            bf[a] = b[free[a]]
            for c in range(m):
                W[a, c] = M[free[a], free[c]]
        x[:] = 0.0
        if not _cholesky_factor(W, m):
            x[:] = np.nan
            return
        _cholesky_substitute(W, m, bf, xf)
        for a in range(m):
            x[free[a]] = xf[a]
        # Least-index rule: flip the first joint whose condition fails.
        flip = -1
        for i in range(n):
            if side[i] == 0.0:
                continue
            if active[i]:
                r = -b[i]
                for k in range(n):
                    r += M[i, k] * x[k]
                if side[i] * r < 0.0:  # holding it would need the stop to pull
                    flip = i
                    break
            elif side[i] * x[i] < 0.0:  # it would move into the stop
                flip = i
                break
        if flip < 0:
            return
        active[flip] = not active[flip]


@_jit
def _resting_side(P, q, dq, side):
    """+1/−1 for a joint at its lower/upper stop and not moving away from it, else 0."""
    any_side = False
    for i in range(q.shape[0]):
        side[i] = 0.0
        if q[i] <= P[i, 5] and dq[i] <= 0.0:
            side[i] = 1.0
            any_side = True
        elif q[i] >= P[i, 6] and dq[i] >= 0.0:
            side[i] = -1.0
            any_side = True
    return any_side


@_jit
def constrained_forward_dynamics(P, q, dq, tau, g, f_tip, friction, ddq):
    """q̈ with every joint resting on a stop held by a unilateral constraint (see the
    module docstring); identical to ``forward_dynamics_into`` when none rests on one.

    Call from numba: ``constrained_forward_dynamics(P, q, dq, tau, g, f_tip, friction, ddq_out)``
    with g, f_tip of shape (2,), the rest (n,).
    """
    n = q.shape[0]
    side = np.empty(n)
    if not _resting_side(P, q, dq, side):
        _forward_dynamics_kernel(P, q, dq, tau, g, f_tip, friction, ddq)
        return
    rhs = np.empty(n)
    _rnea_kernel(P, q, dq, np.zeros(n), g, f_tip, friction, rhs)  # the bias h − Jᵀf
    for i in range(n):
        rhs[i] = tau[i] - rhs[i]
    M = np.empty((n, n))
    _mass_matrix_kernel(P, q, M)
    unilateral_solve(M, rhs, side, np.zeros(n, dtype=np.bool_), ddq)


@_jit
def impact(P, q, dq):
    """Remove the velocity into every stop ``q`` is on by an inelastic impulse through
    M(q), in place on ``dq``; returns True when an impulse was applied.

    Joints at a stop moving away keep moving unless the impulse holds them; free
    joints feel the impulse through the coupling. Kinetic energy never increases.

    Call from numba: ``impact(P, q, dq)`` (dq is overwritten).
    """
    n = q.shape[0]
    side = np.empty(n)
    active = np.zeros(n, dtype=np.bool_)
    hit = False
    for i in range(n):
        side[i] = 0.0
        if q[i] <= P[i, 5]:
            side[i] = 1.0
        elif q[i] >= P[i, 6]:
            side[i] = -1.0
        if side[i] * dq[i] < 0.0:
            active[i] = True  # start from the joints moving into their stop
            hit = True
    if not hit:
        return False
    M = np.empty((n, n))
    _mass_matrix_kernel(P, q, M)
    momentum = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += M[i, k] * dq[k]
        momentum[i] = s
    unilateral_solve(M, momentum, side, active, dq)
    return True


@_jit
def _clamp(P, q_out, dq_out):
    for i in range(q_out.shape[0]):
        if q_out[i] < P[i, 5]:
            q_out[i] = P[i, 5]
            dq_out[i] = 0.0
        elif q_out[i] > P[i, 6]:
            q_out[i] = P[i, 6]
            dq_out[i] = 0.0


@_jit
def _kinetic_energy(P, q, dq, M):
    _mass_matrix_kernel(P, q, M)
    energy = 0.0
    for i in range(q.shape[0]):
        for k in range(q.shape[0]):
            energy += dq[i] * M[i, k] * dq[k]
    return 0.5 * energy


@_jit
def _project_and_impact(P, q_out, dq_out):
    """Put joints past a stop back on it, then the impact (see `impact`)."""
    n = q_out.shape[0]
    crossed = False
    for i in range(n):
        crossed |= q_out[i] < P[i, 5] or q_out[i] > P[i, 6]
    if not crossed:
        impact(P, q_out, dq_out)
        return
    # Moving a joint back onto its stop changes M(q), and with it the kinetic energy
    # of the same velocities (by O(overshoot)); on a grazing impact that can exceed
    # what the impulse removes. The impact must not add energy: cap it at the
    # energy the step arrived with.
    M = np.empty((n, n))
    arrived = _kinetic_energy(P, q_out, dq_out, M)
    for i in range(n):
        q_out[i] = min(max(q_out[i], P[i, 5]), P[i, 6])
    impact(P, q_out, dq_out)
    left = _kinetic_energy(P, q_out, dq_out, M)
    if left > arrived:
        scale = math.sqrt(arrived / left)
        for i in range(n):
            dq_out[i] *= scale


@_jit
def _accelerations(P, q, dq, tau, g, f_tip, friction, constrained, ddq):
    if constrained:
        constrained_forward_dynamics(P, q, dq, tau, g, f_tip, friction, ddq)
    else:
        _forward_dynamics_kernel(P, q, dq, tau, g, f_tip, friction, ddq)


@_jit
def _rk4(P, q, dq, tau, dt, g, f_tip, friction, constrained, q_out, dq_out):
    n = q.shape[0]
    k = np.empty((4, n))  # the four stages' accelerations
    v = np.empty((4, n))  # and velocities
    qs = np.empty(n)
    qs[:] = q
    v[0, :] = dq
    # One call site for the four stage evaluations: each call site of the dynamics is
    # compiled (and inlined) separately, so this keeps the kernel's compile time down.
    for stage in range(4):
        if stage > 0:
            h = 0.5 * dt if stage < 3 else dt
            for i in range(n):
                qs[i] = q[i] + h * v[stage - 1, i]
                v[stage, i] = dq[i] + h * k[stage - 1, i]
        _accelerations(P, qs, v[stage], tau, g, f_tip, friction, constrained, k[stage])
    sixth = dt / 6.0
    for i in range(n):
        q_out[i] = q[i] + sixth * (v[0, i] + 2.0 * v[1, i] + 2.0 * v[2, i] + v[3, i])
        dq_out[i] = dq[i] + sixth * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@_jit
def plant_step(P, q, dq, tau, dt, g, f_tip, friction, integrator, limits, q_out, dq_out):
    """One plant step of ``dt`` under torque ``tau`` and tip force ``f_tip``.

    ``integrator``: `SEMI_IMPLICIT_EULER` (0) or `RK4` (1); ``limits``: `NO_LIMITS` (0),
    `CLAMP` (1) or `CONSTRAINT` (2) — see `integrator_code` / `limits_code`. Codes
    (0, 0) and (0, 1) are exactly ``kernels.step_into`` with enforce_limits False/True.

    Call from numba: ``plant_step(P, q, dq, tau, dt, g, f_tip, friction, integrator,
    limits, q_out, dq_out)`` — q, dq, tau, friction, q_out, dq_out of shape (n,),
    g and f_tip (2,), dt a float, integrator and limits ints; q_out/dq_out must not
    alias q/dq.
    """
    constrained = limits == CONSTRAINT
    if integrator == SEMI_IMPLICIT_EULER:
        if not constrained:
            _step_kernel(P, q, dq, tau, dt, g, f_tip, friction, limits == CLAMP, q_out, dq_out)
            return
        n = q.shape[0]
        ddq = np.empty(n)
        constrained_forward_dynamics(P, q, dq, tau, g, f_tip, friction, ddq)
        for i in range(n):
            v = dq[i] + ddq[i] * dt
            q_out[i] = q[i] + v * dt
            dq_out[i] = v
    else:
        _rk4(P, q, dq, tau, dt, g, f_tip, friction, constrained, q_out, dq_out)
        if limits == CLAMP:
            _clamp(P, q_out, dq_out)
            return
    if constrained:
        _project_and_impact(P, q_out, dq_out)


def advance(
    model: ArmModel,
    q: FloatArray,
    dq: FloatArray,
    tau: FloatArray,
    dt: float,
    *,
    gravity: FloatArray,
    f_tip: FloatArray,
    friction: FloatArray,
    integrator: int = SEMI_IMPLICIT_EULER,
    limits: int = CLAMP,
) -> tuple[FloatArray, FloatArray]:
    """One plant step from Python: the new (q, q̇) as fresh arrays.

    ``integrator`` and ``limits`` are kernel codes (`integrator_code`, `limits_code`).
    Arguments must be float64 arrays of the right shapes (the per-step hot path of
    `skelarm.Simulation`; nothing is converted). The default semi-implicit Euler step
    calls its own kernel, so a run that needs nothing else compiles nothing else.
    """
    n = model.num_joints
    q_out = np.empty(n)
    dq_out = np.empty(n)
    if integrator == SEMI_IMPLICIT_EULER and limits != CONSTRAINT:
        _step_kernel(
            model.packed, q, dq, tau, dt, gravity, f_tip, friction, limits == CLAMP, q_out, dq_out
        )
    else:
        plant_step(
            model.packed,
            q,
            dq,
            tau,
            dt,
            gravity,
            f_tip,
            friction,
            integrator,
            limits,
            q_out,
            dq_out,
        )
    return q_out, dq_out
