"""Rigid-body dynamics of the planar chain: M(q) q̈ + h(q, q̇) = τ + Jᵀ f_tip.

h holds the Coriolis and centrifugal terms, gravity (``gravity`` is the acceleration
vector in the plane, e.g. ``(0, -9.81)``) and viscous joint friction
(``friction`` · q̇, N·m·s/rad, scalar or per joint).

The algorithms are the textbook ones specialised to the plane, where every rotation
is an angle and every cross product a scalar, so each is a short loop:

* `rnea` — recursive Newton–Euler: a forward pass of link accelerations, a backward
  pass of joint forces and moments.
* `mass_matrix` — composite rigid bodies in closed form:
  M_ij = Σ_{k ≥ max(i,j)} m_k (g_k − p_i)·(g_k − p_j) + I_k, with p_i joint i and g_k
  the COM of link k, evaluated with suffix sums in O(n²).
* `forward_dynamics` — q̈ = M⁻¹ (τ + Jᵀ f − h) by a Cholesky solve.

All of them accept leading batch axes on the state arguments (``q`` of shape
``(..., n)``); the compiled kernels (numba, cached on disk) loop over the flattened
batch. The single-state call skips the batching machinery, which is what the
per-step simulation loop relies on.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.lazyjit import inline_kernel, kernel
from skelarm.model import ArmModel

__all__ = [
    "bias_forces",
    "forward_dynamics",
    "gravity_torques",
    "kinetic_energy",
    "mass_matrix",
    "potential_energy",
    "rnea",
    "semi_implicit_euler_step",
]

FloatArray = NDArray[np.float64]
_ZERO2 = np.zeros(2)
_ZERO2.flags.writeable = False

_jit = kernel  # numba.njit(cache=True, nogil=True), compiled on first use


# --------------------------------------------------------------------------------------
# Compiled kernels on one state. P is ArmModel.packed: [l, m, I, cx, cy, qmin, qmax].
# --------------------------------------------------------------------------------------
@_jit
def _rnea_kernel(P, q, dq, ddq, g, f_tip, friction, tau):
    """Inverse dynamics into ``tau`` (n,): the joint torques that give ``ddq`` at
    (``q``, ``dq``) under gravity ``g`` (2,), the tip force ``f_tip`` (2,) and viscous
    ``friction`` (n,). Allocates its scratch; `_rnea_work_kernel` does not."""
    _rnea_work_kernel(P, q, dq, ddq, g, f_tip, friction, np.empty(7 * q.shape[0]), tau)


@_jit
def _rnea_work_kernel(P, q, dq, ddq, g, f_tip, friction, w, tau):
    """`_rnea_kernel` with the scratch array ``w`` (7n,) passed in: allocates nothing
    (for code called every step, such as a control law)."""
    _rnea_at(P, q, 0, dq, 0, ddq, 0, g[0], g[1], f_tip[0], f_tip[1], friction, 0, w, 0, tau)


@inline_kernel  # a law calls it every step: inlined, its arrays cost nothing
def _rnea_at(P, q, iq, dq, idq, ddq, iddq, gx, gy, fx, fy, friction, ifr, w, iw, tau):
    """RNEA with every input read at an offset into a flat array (q[iq + i], …,
    friction[ifr + i]), gravity and the tip force as scalars and the scratch at
    w[iw : iw + 7n]: a law passes its own params and work arrays, with no views."""
    n = P.shape[0]
    # Forward pass: COM accelerations in the world frame. Gravity enters as a base
    # acceleration of -g, the usual RNEA trick.
    theta = 0.0
    omega = 0.0
    acc = 0.0
    apx = -gx
    apy = -gy
    for i in range(n):
        theta += q[iq + i]
        omega += dq[idq + i]
        acc += ddq[iddq + i]
        apx, apy = _rnea_link(P, i, math.cos(theta), math.sin(theta), omega, acc, apx, apy, w, iw)
    _rnea_backward(P, n, fx, fy, dq, idq, friction, ifr, w, iw, tau)


@inline_kernel
def _rnea_cs_at(P, cs, ic, dq, idq, ddq, iddq, gx, gy, fx, fy, friction, ifr, w, iw, tau):
    """`_rnea_at` at the state whose absolute link angles have the cosines cs[ic + i]
    and the sines cs[ic + n + i] (computed once per state by whoever also needs them:
    the same values `_rnea_at` computes from q, so the same torques, bit for bit)."""
    n = P.shape[0]
    omega = 0.0
    acc = 0.0
    apx = -gx
    apy = -gy
    for i in range(n):
        omega += dq[idq + i]
        acc += ddq[iddq + i]
        apx, apy = _rnea_link(P, i, cs[ic + i], cs[ic + n + i], omega, acc, apx, apy, w, iw)
    _rnea_backward(P, n, fx, fy, dq, idq, friction, ifr, w, iw, tau)


@inline_kernel
def _rnea_link(P, i, c, sn, omega, acc, apx, apy, w, iw):
    """RNEA's forward pass at link i (link angle cosine c, sine sn; angular velocity
    omega and acceleration acc): its 7 values into w[iw + 7i …] (COM acceleration,
    joint-to-joint and joint-to-COM vectors, angular acceleration); returns the next
    joint's acceleration (apx, apy). One flat scratch from the caller: allocations
    dominate the cost on short arms, and a law called every step passes its own."""
    rx = P[i, 0] * c
    ry = P[i, 0] * sn
    sx = P[i, 3] * c - P[i, 4] * sn
    sy = P[i, 3] * sn + P[i, 4] * c
    w2 = omega * omega
    k = iw + 7 * i
    w[k] = apx - acc * sy - w2 * sx
    w[k + 1] = apy + acc * sx - w2 * sy
    apx += -acc * ry - w2 * rx
    apy += acc * rx - w2 * ry
    w[k + 2] = rx
    w[k + 3] = ry
    w[k + 4] = sx
    w[k + 5] = sy
    w[k + 6] = acc
    return apx, apy


@inline_kernel
def _rnea_backward(P, n, fx, fy, dq, idq, friction, ifr, w, iw, tau):
    """RNEA's backward pass: force f and moment m that link i-1 exerts on link i. The
    world pushes on the tip with f_tip = (fx, fy), i.e. a "child" force of -f_tip."""
    fx = -fx
    fy = -fy
    m = 0.0
    for i in range(n - 1, -1, -1):
        k = iw + 7 * i
        fix = P[i, 1] * w[k] + fx
        fiy = P[i, 1] * w[k + 1] + fy
        dx = w[k + 2] - w[k + 4]
        dy = w[k + 3] - w[k + 5]
        m = P[i, 2] * w[k + 6] + m + (w[k + 4] * fiy - w[k + 5] * fix) + (dx * fy - dy * fx)
        tau[i] = m + friction[ifr + i] * dq[idq + i]
        fx = fix
        fy = fiy


@_jit
def _mass_matrix_kernel(P, q, M):
    """The joint-space mass matrix at ``q`` into ``M`` (n, n)."""
    n = q.shape[0]
    pos = np.empty((4, n))  # one allocation: joint x, joint y, COM x, COM y
    px = pos[0]
    py = pos[1]
    gx = pos[2]
    gy = pos[3]
    # Positions relative to joint 1: the mass matrix does not depend on the base.
    theta = 0.0
    x = 0.0
    y = 0.0
    for i in range(n):
        theta += q[i]
        c = math.cos(theta)
        sn = math.sin(theta)
        px[i] = x
        py[i] = y
        gx[i] = x + P[i, 3] * c - P[i, 4] * sn
        gy[i] = y + P[i, 3] * sn + P[i, 4] * c
        x += P[i, 0] * c
        y += P[i, 0] * sn
    s0 = 0.0
    s1x = 0.0
    s1y = 0.0
    s2 = 0.0
    for k in range(n - 1, -1, -1):
        m = P[k, 1]
        s0 += m
        s1x += m * gx[k]
        s1y += m * gy[k]
        s2 += m * (gx[k] * gx[k] + gy[k] * gy[k]) + P[k, 2]
        # Row/column k: every entry (i, k) with i <= k has max(i, k) = k.
        for i in range(k + 1):
            v = (
                s2
                - (px[i] + px[k]) * s1x
                - (py[i] + py[k]) * s1y
                + (px[i] * px[k] + py[i] * py[k]) * s0
            )
            M[i, k] = v
            M[k, i] = v


@_jit
def _cholesky_factor(A, m):
    """In-place lower Cholesky factor of the leading m×m block; False if not positive definite."""
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, m):
            v = A[i, j]
            for k in range(j):
                v -= A[i, k] * A[j, k]
            A[i, j] = v / d
    return True


@_jit
def _cholesky_substitute(L, m, b, x):
    """Solve L Lᵀ x = b with the factor from `_cholesky_factor` (leading m entries)."""
    for i in range(m):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(m - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, m):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]


@_jit
def _cholesky_solve(M, b, out):
    """Solve M x = b for symmetric positive definite M; M is overwritten by its factor.

    A singular M (e.g. massless tip links) gives NaN, which the loop reports as a
    divergence rather than returning a meaningless acceleration.
    """
    n = b.shape[0]
    if _cholesky_factor(M, n):
        _cholesky_substitute(M, n, b, out)
    else:
        out[:] = np.nan


@_jit
def _forward_dynamics_kernel(P, q, dq, tau, g, f_tip, friction, ddq):
    """Forward dynamics into ``ddq`` (n,): M(q)⁻¹ (tau − h(q, dq)), with the bias h of
    gravity ``g``, the tip force ``f_tip`` and ``friction`` (a Cholesky solve)."""
    n = q.shape[0]
    rhs = np.empty(n)
    _rnea_kernel(P, q, dq, np.zeros(n), g, f_tip, friction, rhs)  # the bias h
    for i in range(n):
        rhs[i] = tau[i] - rhs[i]
    M = np.empty((n, n))
    _mass_matrix_kernel(P, q, M)
    _cholesky_solve(M, rhs, ddq)


@_jit
def _step_kernel(P, q, dq, tau, dt, g, f_tip, friction, enforce, q_out, dq_out):
    """One semi-implicit Euler step of ``dt`` into ``q_out``, ``dq_out``; with
    ``enforce``, a joint past its limit (``P[:, 5:7]``) stops there, its velocity zeroed."""
    n = q.shape[0]
    ddq = np.empty(n)
    _forward_dynamics_kernel(P, q, dq, tau, g, f_tip, friction, ddq)
    for i in range(n):
        v = dq[i] + ddq[i] * dt
        x = q[i] + v * dt
        if enforce:
            if x < P[i, 5]:
                x = P[i, 5]
                v = 0.0
            elif x > P[i, 6]:
                x = P[i, 6]
                v = 0.0
        q_out[i] = x
        dq_out[i] = v


# Single-state entry points for the common case (no tip force, no friction). Each
# call from Python pays numba's dispatch per argument, so these take as few arrays
# as possible and write into an output the caller allocates (cheaper than returning
# a new array from compiled code).
@_jit
def _rnea_free(P, q, dq, ddq, tau):
    _rnea_kernel(P, q, dq, ddq, np.zeros(2), np.zeros(2), np.zeros(q.shape[0]), tau)


@_jit
def _rnea_gravity(P, q, dq, ddq, g, tau):
    _rnea_kernel(P, q, dq, ddq, g, np.zeros(2), np.zeros(q.shape[0]), tau)


@_jit
def _bias_free(P, q, dq, h):
    n = q.shape[0]
    _rnea_kernel(P, q, dq, np.zeros(n), np.zeros(2), np.zeros(2), np.zeros(n), h)


@_jit
def _forward_dynamics_free(P, q, dq, tau, ddq):
    n = q.shape[0]
    _forward_dynamics_kernel(P, q, dq, tau, np.zeros(2), np.zeros(2), np.zeros(n), ddq)


@_jit
def _forward_dynamics_gravity(P, q, dq, tau, g, ddq):
    n = q.shape[0]
    _forward_dynamics_kernel(P, q, dq, tau, g, np.zeros(2), np.zeros(n), ddq)


# Batched kernels: loop the single-state kernel over the flattened batch axis.
@_jit
def _rnea_batch(P, q, dq, ddq, g, f_tip, friction, tau):
    for b in range(q.shape[0]):
        _rnea_kernel(P, q[b], dq[b], ddq[b], g[b], f_tip[b], friction, tau[b])


@_jit
def _mass_matrix_batch(P, q, M):
    for b in range(q.shape[0]):
        _mass_matrix_kernel(P, q[b], M[b])


@_jit
def _forward_dynamics_batch(P, q, dq, tau, g, f_tip, friction, ddq):
    for b in range(q.shape[0]):
        _forward_dynamics_kernel(P, q[b], dq[b], tau[b], g[b], f_tip[b], friction, ddq[b])


# --------------------------------------------------------------------------------------
# Argument handling
# --------------------------------------------------------------------------------------
def _state(value: ArrayLike) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    return array if array.flags.c_contiguous else np.ascontiguousarray(array)


def _vector2(value: ArrayLike | None) -> FloatArray:
    return _ZERO2 if value is None else _state(value)


_ZEROS: dict[int, FloatArray] = {}


def _zeros(n: int) -> FloatArray:
    """A shared read-only zero vector of length n (no allocation on the hot path)."""
    zeros = _ZEROS.get(n)
    if zeros is None:
        zeros = _ZEROS[n] = np.zeros(n)
        zeros.flags.writeable = False
    return zeros


def _friction(model: ArmModel, friction: ArrayLike) -> FloatArray:
    if friction is None or (type(friction) is float and friction == 0.0):
        return _zeros(model.num_joints)
    array = np.asarray(friction, dtype=np.float64)
    if array.ndim == 0:
        return np.full(model.num_joints, float(array))
    if array.shape != (model.num_joints,):
        raise ValueError(f"friction needs one value or {model.num_joints}, got shape {array.shape}")
    return np.ascontiguousarray(array)


def _flatten(
    model: ArmModel, joint_args: list[FloatArray], plane_args: list[FloatArray]
) -> tuple[tuple[int, ...], list[FloatArray], list[FloatArray]]:
    """Broadcast (..., n) and (..., 2) arguments to one batch shape, flattened to (B, ·)."""
    n = model.num_joints
    for a in joint_args:
        if a.shape[-1:] != (n,):
            raise ValueError(f"joint arrays need a last axis of {n}, got shape {a.shape}")
    for a in plane_args:
        if a.shape[-1:] != (2,):
            raise ValueError(f"planar vectors need a last axis of 2, got shape {a.shape}")
    batch = np.broadcast_shapes(*(a.shape[:-1] for a in joint_args + plane_args))
    size = math.prod(batch)
    joints = [
        np.ascontiguousarray(np.broadcast_to(a, (*batch, n)).reshape(size, n)) for a in joint_args
    ]
    planes = [
        np.ascontiguousarray(np.broadcast_to(a, (*batch, 2)).reshape(size, 2)) for a in plane_args
    ]
    return batch, joints, planes


def _general_call(
    kernel: Any,
    batch_kernel: Any,
    model: ArmModel,
    states: tuple[ArrayLike, ArrayLike, ArrayLike],
    gravity: ArrayLike | None,
    f_tip: ArrayLike | None,
    friction: ArrayLike,
) -> FloatArray:
    """Any-shape call of a (P, a, b, c, g, f_tip, friction, out) kernel: one state, or a
    broadcast batch flattened for its batch twin. (The public functions handle the
    common single-state case inline before getting here: that path is the hot one.)"""
    a, b, c = (_state(x) for x in states)
    g, f = _vector2(gravity), _vector2(f_tip)
    mu = _friction(model, friction)
    n = model.num_joints
    if a.ndim == b.ndim == c.ndim == g.ndim == f.ndim == 1 and a.shape == b.shape == c.shape:
        if a.shape[0] != n:
            raise ValueError(f"q needs {n} values, got {a.shape[0]}")
        out = np.empty(n)
        kernel(model.packed, a, b, c, g, f, mu, out)
        return out
    batch, (a, b, c), (g, f) = _flatten(model, [a, b, c], [g, f])
    out = np.empty_like(a)
    batch_kernel(model.packed, a, b, c, g, f, mu, out)
    return out.reshape(*batch, n)


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------
def rnea(
    model: ArmModel,
    q: ArrayLike,
    dq: ArrayLike,
    ddq: ArrayLike,
    gravity: ArrayLike | None = None,
    f_tip: ArrayLike | None = None,
    friction: ArrayLike = 0.0,
) -> FloatArray:
    """Inverse dynamics: the joint torques τ = M q̈ + h − Jᵀ f_tip, shape (..., n)."""
    shape = model.state_shape
    if (
        f_tip is None
        and (friction is None or (type(friction) is float and friction == 0.0))
        and type(q) is np.ndarray
        and type(dq) is np.ndarray
        and type(ddq) is np.ndarray
        and q.shape == shape
        and dq.shape == shape
        and ddq.shape == shape
    ):
        tau = np.empty(shape)
        if gravity is None:
            _rnea_free(model.packed, q, dq, ddq, tau)
            return tau
        g = _state(gravity)
        if g.shape == (2,):
            _rnea_gravity(model.packed, q, dq, ddq, g, tau)
            return tau
    return _general_call(_rnea_kernel, _rnea_batch, model, (q, dq, ddq), gravity, f_tip, friction)


def bias_forces(
    model: ArmModel,
    q: ArrayLike,
    dq: ArrayLike,
    gravity: ArrayLike | None = None,
    friction: ArrayLike = 0.0,
) -> FloatArray:
    """h(q, q̇): Coriolis, centrifugal, gravity and friction torques, shape (..., n)."""
    shape = model.state_shape
    if (
        gravity is None
        and (friction is None or (type(friction) is float and friction == 0.0))
        and type(q) is np.ndarray
        and type(dq) is np.ndarray
        and q.shape == shape
        and dq.shape == shape
    ):
        h = np.empty(shape)
        _bias_free(model.packed, q, dq, h)
        return h
    q = _state(q)
    return rnea(model, q, dq, np.zeros(q.shape), gravity=gravity, friction=friction)


def gravity_torques(model: ArmModel, q: ArrayLike, gravity: ArrayLike) -> FloatArray:
    """The torques that hold the arm still against gravity, shape (..., n)."""
    q = _state(q)
    zeros = np.zeros(q.shape)
    return rnea(model, q, zeros, zeros, gravity=gravity)


def mass_matrix(model: ArmModel, q: ArrayLike) -> FloatArray:
    """The joint-space inertia matrix M(q), shape (..., n, n); symmetric positive definite."""
    n = model.num_joints
    if type(q) is not np.ndarray or q.dtype != np.float64:
        q = _state(q)
    if q.shape == model.state_shape:
        M = np.empty((n, n))
        _mass_matrix_kernel(model.packed, q, M)
        return M
    batch, (qf,), _ = _flatten(model, [q], [])
    M = np.empty((qf.shape[0], n, n))
    _mass_matrix_batch(model.packed, qf, M)
    return M.reshape(*batch, n, n)


def forward_dynamics(
    model: ArmModel,
    q: ArrayLike,
    dq: ArrayLike,
    tau: ArrayLike,
    gravity: ArrayLike | None = None,
    f_tip: ArrayLike | None = None,
    friction: ArrayLike = 0.0,
) -> FloatArray:
    """Joint accelerations q̈ = M⁻¹ (τ + Jᵀ f_tip − h), shape (..., n)."""
    shape = model.state_shape
    if (
        f_tip is None
        and (friction is None or (type(friction) is float and friction == 0.0))
        and type(q) is np.ndarray
        and type(dq) is np.ndarray
        and type(tau) is np.ndarray
        and q.shape == shape
        and dq.shape == shape
        and tau.shape == shape
    ):
        ddq = np.empty(shape)
        if gravity is None:
            _forward_dynamics_free(model.packed, q, dq, tau, ddq)
            return ddq
        g = _state(gravity)
        if g.shape == (2,):
            _forward_dynamics_gravity(model.packed, q, dq, tau, g, ddq)
            return ddq
    return _general_call(
        _forward_dynamics_kernel,
        _forward_dynamics_batch,
        model,
        (q, dq, tau),
        gravity,
        f_tip,
        friction,
    )


def kinetic_energy(model: ArmModel, q: ArrayLike, dq: ArrayLike) -> FloatArray | float:
    """Kinetic energy ½ q̇ᵀ M(q) q̇ (J), shape (...)."""
    dq = _state(dq)
    M = mass_matrix(model, np.broadcast_to(_state(q), np.broadcast_shapes(np.shape(q), dq.shape)))
    energy = 0.5 * np.einsum("...i,...ij,...j->...", dq, M, dq)
    return float(energy) if energy.ndim == 0 else energy


def potential_energy(model: ArmModel, q: ArrayLike, gravity: ArrayLike) -> FloatArray | float:
    """Gravitational potential energy −Σ m_i g·c_i (J) relative to the COMs at the origin."""
    from skelarm.kinematics import forward_kinematics

    coms = forward_kinematics(model, q).coms
    energy = -np.einsum("...i,...ij,j->...", model.masses, coms, np.asarray(gravity, dtype=float))
    return float(energy) if np.ndim(energy) == 0 else energy


def semi_implicit_euler_step(
    model: ArmModel,
    q: FloatArray,
    dq: FloatArray,
    tau: FloatArray,
    dt: float,
    *,
    gravity: FloatArray = _ZERO2,
    f_tip: FloatArray = _ZERO2,
    friction: FloatArray | None = None,
    enforce_limits: bool = True,
) -> tuple[FloatArray, FloatArray]:
    """One step of the plant: q̈ from forward dynamics, q̇ += q̈ dt, q += q̇ dt.

    With ``enforce_limits`` the limits are hard stops: q is clipped into range and the
    velocity of every clipped joint is set to exactly zero. Arguments must be float64
    arrays of the right shapes (this is the hot path; no conversion happens here).
    """
    n = model.num_joints
    mu = _zeros(n) if friction is None else friction
    q_out = np.empty(n)
    dq_out = np.empty(n)
    _step_kernel(model.packed, q, dq, tau, dt, gravity, f_tip, mu, enforce_limits, q_out, dq_out)
    return q_out, dq_out
