"""The MPC optimal-control problem and its box-constrained Gauss–Newton solver (numba).

Decision variables: the torque sequence U = (τ_0 … τ_{N−1}), shape (N, n).
Prediction: the arm's own dynamics integrated by semi-implicit Euler at the
simulator step, exactly as the default plant step does (without the hard stops)::

    q̈_k = FD(q_k, q̇_k, τ_k)      q̇_{k+1} = q̇_k + q̈_k dt      q_{k+1} = q_k + q̇_{k+1} dt

Cost (every term a weighted sum of squares, weights per joint)::

    J = Σ_{k=0}^{N−1} [ w_q‖e_k‖² + w_dq‖ė_k‖² + w_τ‖τ_k − τ_r,k‖² + w_Δτ‖τ_k − τ_{k−1}‖² ]
        + Σ_{k=0}^{N} w_lim‖viol(q_k)‖² + w_f‖e_N‖²

with, for ``joint_reference``, e_k = q_k − q_r,k, ė_k = q̇_k − q̇_r,k; for
``tip_target``, e_k = p(q_k) − p* (tip minus target, m) and ė_k = q̇_k. viol(q) =
max(0, q_min − q) + max(0, q − q_max) per joint; τ_r,k is zero (the textbook cost) or a
feed-forward torque the caller supplies; τ_{−1} is the torque applied at the previous
control step (the Δτ term at k = 0 is dropped when none is given).

Solver: projected Gauss–Newton (Bertsekas' projected Newton on the box
−τ_max ≤ τ ≤ τ_max). Each iteration linearises the rollout exactly — ∂q̈/∂q =
−M⁻¹ ∂ID/∂q, ∂q̈/∂q̇ = −M⁻¹ ∂ID/∂q̇ (forward-mode derivatives of the planar RNEA),
∂q̈/∂τ = M⁻¹ — propagates the state sensitivities S_k = ∂x_k/∂U, forms the exact
gradient ∇J and the Gauss–Newton Hessian H = Σ S_kᵀ W_k S_k + (torque terms), fixes
the variables that sit on a bound with the gradient pushing outward, solves
H_FF d_F = −∇J_F for the others (Cholesky) and backtracks along the projected arc
clip(U + α d) until Armijo's condition holds. The torque bounds therefore hold
exactly at every iterate.

Everything that runs per control step is compiled (``cache=True``) and works in
preallocated arrays owned by `MPCProblem`.
"""

from __future__ import annotations

import math
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ArmModel, forward_dynamics
from skelarm.kernels import cholesky_factor as _cholesky_factor
from skelarm.kernels import cholesky_substitute as _cholesky_substitute
from skelarm.kernels import mass_matrix_into as _mass_matrix_kernel
from skelarm.kernels import rnea_work_into as _rnea_work_kernel
from skelarm.lazyjit import kernel

__all__ = [
    "COST_MODES",
    "SOLVERS",
    "MPCProblem",
    "SolveResult",
    "shift_into",
    "shift_warm_start",
    "solve_mpc",
    "solve_mpc_condensed",
    "solve_mpc_riccati",
    "solver_function",
    "workspace_size",
]

FloatArray = NDArray[np.float64]

COST_MODES = ("joint_reference", "tip_target")
"""The values of ``[controller].cost``, in the order of their numeric codes."""

# Rows of the (6, n) weight table handed to the kernels.
W_Q, W_DQ, W_TAU, W_TERMINAL, W_LIMIT, W_DTAU = range(6)

SOLVERS = ("condensed", "riccati")
"""The values of ``[controller].solver``, in the order of their numeric codes."""
SOLVER_CONDENSED, SOLVER_RICCATI = range(2)

STATUS_CONVERGED, STATUS_MAX_ITER, STATUS_STALLED = 0, 1, 2
STATUS_NAMES = ("converged", "max_iter", "stalled")
"""The solver's status names, in the order of its status codes."""

# Stop when the Newton decrement −∇Jᵀd (twice the decrease the quadratic model
# predicts) is below this fraction of the cost: further steps change the torques by
# far less than the plant's own rounding matters.
_DECREMENT_TOL = 1e-9
_ARMIJO = 1e-4
_MAX_BACKTRACKS = 30

# numba.njit(cache=True, nogil=True), applied on first use: loading the plugin imports no numba.
_jit = kernel


# --------------------------------------------------------------------------------------
# Dynamics derivatives
# --------------------------------------------------------------------------------------
@_jit
def _derivative_scratch(n):
    """Floats of `_rnea_derivatives`' scratch."""
    return 6 * n + 4 * n * n + 10 * n


@_jit
def _derivative_views(tmp, n):
    """`_rnea_derivatives`' work arrays carved from ``tmp`` (`_derivative_scratch` (n) floats).

    Carved once per linearisation, not per stage: a reshape costs as much as a stage's
    arithmetic on a two-link arm.
    """
    return (
        tmp[: 6 * n].reshape((3, n, 2)),
        tmp[6 * n : 6 * n + 4 * n * n].reshape((4, n, n)),
        tmp[6 * n + 4 * n * n : 16 * n + 4 * n * n].reshape((10, n)),
    )


@_jit
def _rnea_derivatives(P, q, dq, ddq, g, friction, dtau, views):
    """∂τ/∂(q, q̇) of the planar RNEA at fixed q̈ (forward mode), dtau shape (n, 2n).

    Mirrors `skelarm.dynamics._rnea_kernel` line by line (with f_tip = 0), every scalar
    carrying its tangents along q_j and q̇_j — only those that can be non-zero. On a
    planar chain ∂θ_i/∂q_j = ∂ω_i/∂q̇_j = 1 for j ≤ i and 0 otherwise, so link i's
    vectors r_i, s_i turn by (−y, x) along every q_j with j ≤ i and not at all along
    the others, and ω_i² grows by 2ω_i along every q̇_j with j ≤ i: the tangents of
    r, s and ω² need no storage, and a term that would multiply an identically zero
    tangent is left out (which changes no result: adding ±0 or multiplying by 1 is
    exact). ``views``: `_derivative_views` (no allocation: it dominates on short arms).
    """
    n = q.shape[0]
    vals, dag, acc_t = views
    ag = vals[0]
    r = vals[1]
    s = vals[2]
    # dag[0..1][i, j]: link i's COM acceleration (x, y) along q_j, dag[2..3] along q̇_j
    # (written for j ≤ i; zero for j > i, never read). acc_t rows: the joint
    # acceleration's tangents along q_j (x, y) and q̇_j (x, y), then the child force's
    # (x, y) and the moment's tangents along q_j, then along q̇_j.
    dagq_x = dag[0]
    dagq_y = dag[1]
    dagv_x = dag[2]
    dagv_y = dag[3]
    acc_t[:, :] = 0.0
    dapq_x = acc_t[0]
    dapq_y = acc_t[1]
    dapv_x = acc_t[2]
    dapv_y = acc_t[3]
    theta = 0.0
    omega = 0.0
    acc = 0.0
    apx = -g[0]
    apy = -g[1]
    for i in range(n):
        theta += q[i]
        omega += dq[i]
        acc += ddq[i]
        c = math.cos(theta)
        sn = math.sin(theta)
        rx = P[i, 0] * c
        ry = P[i, 0] * sn
        sx = P[i, 3] * c - P[i, 4] * sn
        sy = P[i, 3] * sn + P[i, 4] * c
        w2 = omega * omega
        w2d = 2.0 * omega  # ∂ω²/∂q̇_j, j ≤ i
        for j in range(i + 1):
            # Along q_j: ∂r = (−ry, rx), ∂s = (−sy, sx), ∂ω² = 0.
            dagq_x[i, j] = dapq_x[j] - acc * sx + w2 * sy
            dagq_y[i, j] = dapq_y[j] - acc * sy - w2 * sx
            dapq_x[j] += -acc * rx + w2 * ry
            dapq_y[j] += -acc * ry - w2 * rx
            # Along q̇_j: ∂r = ∂s = 0, ∂ω² = 2ω.
            dagv_x[i, j] = dapv_x[j] - w2d * sx
            dagv_y[i, j] = dapv_y[j] - w2d * sy
            dapv_x[j] -= w2d * rx
            dapv_y[j] -= w2d * ry
        ag[i, 0] = apx - acc * sy - w2 * sx
        ag[i, 1] = apy + acc * sx - w2 * sy
        apx += -acc * ry - w2 * rx
        apy += acc * rx - w2 * ry
        r[i, 0] = rx
        r[i, 1] = ry
        s[i, 0] = sx
        s[i, 1] = sy
    fx = 0.0
    fy = 0.0
    dfq_x = acc_t[4]
    dfq_y = acc_t[5]
    dmq = acc_t[6]
    dfv_x = acc_t[7]
    dfv_y = acc_t[8]
    dmv = acc_t[9]
    for i in range(n - 1, -1, -1):
        mass = P[i, 1]
        fix = mass * ag[i, 0] + fx
        fiy = mass * ag[i, 1] + fy
        sx = s[i, 0]
        sy = s[i, 1]
        dx = r[i, 0] - sx
        dy = r[i, 1] - sy
        # ∂(r − s) along q_j (j ≤ i) is (−dy, dx): the moment's terms in it are
        # −dy·fy and dx·fx (rounded as (−ry) − (−sy) and rx − sx would be).
        ddx = -dy
        for j in range(n):
            # The child's force tangents along q_j and q̇_j (read once: locals are
            # cheaper than array reads in the interpreted tier).
            cqx = dfq_x[j]
            cqy = dfq_y[j]
            cvx = dfv_x[j]
            cvy = dfv_y[j]
            if j <= i:  # along q_j, j ≤ i: link i's vectors turn
                dfix = mass * dagq_x[i, j] + cqx
                dfiy = mass * dagq_y[i, j] + cqy
                dmq[j] += (
                    -sy * fiy
                    + sx * dfiy
                    - sx * fix
                    - sy * dfix
                    + ddx * fy
                    + dx * cqy
                    - dx * fx
                    - dy * cqx
                )
                dfq_x[j] = dfix
                dfq_y[j] = dfiy
                dfix = mass * dagv_x[i, j] + cvx
                dfiy = mass * dagv_y[i, j] + cvy
                dmv[j] += sx * dfiy - sy * dfix + dx * cvy - dy * cvx
                dfv_x[j] = dfix
                dfv_y[j] = dfiy
            else:  # j > i: link i's own accelerations and vectors do not move
                dmq[j] += sx * cqy - sy * cqx + dx * cqy - dy * cqx
                dmv[j] += sx * cvy - sy * cvx + dx * cvy - dy * cvx
            dtau[i, j] = dmq[j]
            dtau[i, n + j] = dmv[j]
        dtau[i, n + i] += friction[i]
        fx = fix
        fy = fiy


@_jit
def _jacobian_scratch(n):
    """Floats of `_dynamics_jacobians`' scratch."""
    return 4 * n * n + 2 * n + _derivative_scratch(n)


@_jit
def _jacobian_views(tmp, n):
    """`_dynamics_jacobians`' work arrays carved from ``tmp`` (`_jacobian_scratch` (n) floats)."""
    return (
        tmp[: n * n].reshape((n, n)),
        tmp[n * n : 3 * n * n].reshape((n, 2 * n)),
        tmp[3 * n * n : 4 * n * n].reshape((n, n)),
        tmp[4 * n * n : 4 * n * n + n],
        tmp[4 * n * n + n : 4 * n * n + 2 * n],
        _derivative_views(tmp[4 * n * n + 2 * n :], n),
    )


@_jit
def _dynamics_jacobians(P, q, dq, ddq, g, friction, scale, JA, JB, views):
    """``scale`` times the Jacobians of forward dynamics at (q, q̇) and its acceleration
    q̈: JA (n, 2n) = [∂q̈/∂q, ∂q̈/∂q̇], JB (n, n) = ∂q̈/∂τ = M⁻¹. ``views``:
    `_jacobian_views`. Factors M(q) itself; `_factored_jacobians` takes the factor the
    rollout made."""
    n = q.shape[0]
    M = views[0]
    _mass_matrix_kernel(P, q, M)
    if not _cholesky_factor(M, n):
        M[0, 0] = np.nan
    _factored_jacobians(P, q, dq, ddq, g, friction, M, scale, JA, JB, views)


@_jit
def _factored_jacobians(P, q, dq, ddq, g, friction, L, scale, JA, JB, views):
    """`_dynamics_jacobians` given L, the Cholesky factor of M(q) (`_rollout`'s; L[0, 0]
    NaN: M was not positive definite, and the Jacobians are NaN). With ``scale`` the
    step dt these are the velocity rows of the linearised semi-implicit Euler step
    (`_linearize`)."""
    n = q.shape[0]
    _, dtau, Minv, b, x, derivative_views = views
    if not L[0, 0] > 0.0:
        JA[:, :] = np.nan
        JB[:, :] = np.nan
        return
    # M⁻¹ column by column, then ∂q̈/∂x = −M⁻¹ ∂ID/∂x at the current q̈ (M q̈ + h(q, q̇)
    # = τ holds identically): n substitutions and a product, not 3n substitutions.
    _rnea_derivatives(P, q, dq, ddq, g, friction, dtau, derivative_views)
    for j in range(n):
        for i in range(n):
            b[i] = 1.0 if i == j else 0.0
        _cholesky_substitute(L, n, b, x)
        for i in range(n):
            Minv[i, j] = x[i]
            JB[i, j] = scale * x[i]
    for i in range(n):
        for j in range(2 * n):
            v = 0.0
            for c in range(n):
                v -= Minv[i, c] * dtau[c, j]
            JA[i, j] = scale * v


# --------------------------------------------------------------------------------------
# Rollout and cost
# --------------------------------------------------------------------------------------
@_jit
def _rollout(P, q0, dq0, U, dt, g, friction, Q, DQ, DDQ, MF):
    """Predicted states Q, DQ (N+1, n) and accelerations DDQ (N, n) under U; the same
    arithmetic as the plant's step (`skelarm.kernels.forward_dynamics_into`, call for
    call), keeping each stage's Cholesky factor of M(q_k) in MF (N, n, n) for the
    linearisation at the same states (MF[k, 0, 0] NaN where M is not positive definite;
    q̈ is NaN there, as in the plant)."""
    n = q0.shape[0]
    N = U.shape[0]
    zero2 = np.zeros(2)
    zero = np.zeros(n)
    w = np.empty(7 * n)
    rhs = np.empty(n)
    for i in range(n):
        Q[0, i] = q0[i]
        DQ[0, i] = dq0[i]
    for k in range(N):
        ddq = DDQ[k]
        _rnea_work_kernel(P, Q[k], DQ[k], zero, g, zero2, friction, w, rhs)
        for i in range(n):
            ddq[i] = U[k, i] - rhs[i]
        M = MF[k]
        _mass_matrix_kernel(P, Q[k], M)
        if _cholesky_factor(M, n):
            _cholesky_substitute(M, n, ddq, ddq)
        else:
            ddq[:] = np.nan
            M[0, 0] = np.nan
        for i in range(n):
            v = DQ[k, i] + ddq[i] * dt
            DQ[k + 1, i] = v
            Q[k + 1, i] = Q[k, i] + v * dt


@_jit
def _tip(P, base, q, p, Jt):
    """Tip position p (2,) and its Jacobian Jt (2, n)."""
    n = q.shape[0]
    theta = 0.0
    p[0] = base
    p[1] = 0.0
    for j in range(n):
        Jt[0, j] = 0.0
        Jt[1, j] = 0.0
    for i in range(n):
        theta += q[i]
        c = P[i, 0] * math.cos(theta)
        sn = P[i, 0] * math.sin(theta)
        p[0] += c
        p[1] += sn
        # Segment i swings about every joint j <= i.
        for j in range(i + 1):
            Jt[0, j] -= sn
            Jt[1, j] += c


@_jit
def _stage_cost(mode, k, N, P, base, w, q, dq, qr, dqr, target, want, gx, Wx):
    """State terms of stage k; with ``want`` also their gradient gx (2n) and GN Hessian Wx (2n, 2n).

    Callers pass ``bool(1)``/``bool(0)``, not a literal: numba would compile one
    specialisation per literal value."""
    n = q.shape[0]
    cost = 0.0
    if want:
        gx[:] = 0.0
        Wx[:, :] = 0.0
    # Position term: w_q on stages k < N, w_f on the terminal stage.
    row = W_TERMINAL if k == N else W_Q
    if mode == 0:
        for i in range(n):
            e = q[i] - qr[i]
            wi = w[row, i]
            cost += wi * e * e
            if want:
                gx[i] += 2.0 * wi * e
                Wx[i, i] += 2.0 * wi
    else:
        p = np.empty(2)
        Jt = np.empty((2, n))
        _tip(P, base, q, p, Jt)
        wi = w[row, 0]
        for c in range(2):
            e = p[c] - target[c]
            cost += wi * e * e
            if want:
                for i in range(n):
                    gx[i] += 2.0 * wi * e * Jt[c, i]
                    for j in range(n):
                        Wx[i, j] += 2.0 * wi * Jt[c, i] * Jt[c, j]
    if k < N:
        for i in range(n):
            e = dq[i] - (dqr[i] if mode == 0 else 0.0)
            wi = w[W_DQ, i]
            cost += wi * e * e
            if want:
                gx[n + i] += 2.0 * wi * e
                Wx[n + i, n + i] += 2.0 * wi
    for i in range(n):
        wi = w[W_LIMIT, i]
        if wi == 0.0:
            continue
        e = 0.0
        if q[i] < P[i, 5]:
            e = q[i] - P[i, 5]
        elif q[i] > P[i, 6]:
            e = q[i] - P[i, 6]
        if e != 0.0:
            cost += wi * e * e
            if want:
                gx[i] += 2.0 * wi * e
                Wx[i, i] += 2.0 * wi
    return cost


@_jit
def _torque_cost(w, U, Tr, tau_prev, has_prev):
    N, n = U.shape
    cost = 0.0
    for k in range(N):
        for i in range(n):
            e = U[k, i] - Tr[k, i]
            cost += w[W_TAU, i] * e * e
            if k > 0:
                d = U[k, i] - U[k - 1, i]
                cost += w[W_DTAU, i] * d * d
            elif has_prev:
                d = U[0, i] - tau_prev[i]
                cost += w[W_DTAU, i] * d * d
    return cost


@_jit
def _total_cost(mode, P, base, w, Q, DQ, Qr, DQr, target, U, Tr, tau_prev, has_prev):
    N = U.shape[0]
    n = U.shape[1]
    gx = np.empty(2 * n)
    Wx = np.empty((2 * n, 2 * n))
    cost = _torque_cost(w, U, Tr, tau_prev, has_prev)
    for k in range(N + 1):
        cost += _stage_cost(
            mode, k, N, P, base, w, Q[k], DQ[k], Qr[k], DQr[k], target, bool(0), gx, Wx
        )
    return cost


# --------------------------------------------------------------------------------------
# Gradient and Gauss–Newton Hessian
# --------------------------------------------------------------------------------------
@_jit
def _gauss_newton_system(
    mode,
    P,
    base,
    w,
    Q,
    DQ,
    DDQ,
    Qr,
    DQr,
    target,
    U,
    Tr,
    tau_prev,
    has_prev,
    dt,
    g,
    friction,
    want_hessian,
    S,
    grad,
    H,
    jtmp,
):
    """Exact gradient ``grad`` (N·n) of J at U and, if asked, the GN Hessian ``H``.

    DDQ (N, n): the rollout's accelerations; jtmp: `_jacobian_scratch` (n) floats.

    S (2n, N·n) holds ∂x_k/∂U stage by stage: S_{k+1} = A_k S_k + B_k E_k, where only
    the first n·k columns of S_k are non-zero (τ_j for j ≥ k cannot affect x_k).
    """
    N, n = U.shape
    m_all = N * n
    jviews = _jacobian_views(jtmp, n)
    gx = np.empty(2 * n)
    Wx = np.empty((2 * n, 2 * n))
    T = np.empty((2 * n, m_all))
    JA = np.empty((n, 2 * n))
    JB = np.empty((n, n))
    col = np.empty(2 * n)
    for a in range(m_all):
        grad[a] = 0.0
        for b in range(2 * n):
            S[b, a] = 0.0
        if want_hessian:
            for b in range(m_all):
                H[a, b] = 0.0
    for k in range(N + 1):
        m = n * k  # non-zero columns of S_k
        if k >= 1:
            _stage_cost(mode, k, N, P, base, w, Q[k], DQ[k], Qr[k], DQr[k], target, bool(1), gx, Wx)
            for a in range(m):
                v = 0.0
                for r in range(2 * n):
                    v += S[r, a] * gx[r]
                grad[a] += v
            if want_hessian:
                for r in range(2 * n):
                    for a in range(m):
                        v = 0.0
                        for c in range(2 * n):
                            v += Wx[r, c] * S[c, a]
                        T[r, a] = v
                for a in range(m):
                    for b in range(a, m):
                        v = 0.0
                        for r in range(2 * n):
                            v += S[r, a] * T[r, b]
                        H[a, b] += v
        if k == N:
            break
        _dynamics_jacobians(P, Q[k], DQ[k], DDQ[k], g, friction, 1.0, JA, JB, jviews)
        for a in range(m):
            # Column a of S_{k+1}: q̇' = q̇ + dt (∂q̈/∂q q + ∂q̈/∂q̇ q̇);  q' = q + dt q̇'.
            for i in range(n):
                v = 0.0
                for j in range(n):
                    v += JA[i, j] * S[j, a] + JA[i, n + j] * S[n + j, a]
                col[n + i] = S[n + i, a] + dt * v
            for i in range(n):
                S[n + i, a] = col[n + i]
                S[i, a] = S[i, a] + dt * col[n + i]
        for j in range(n):
            a = m + j
            for i in range(n):
                S[n + i, a] = dt * JB[i, j]
                S[i, a] = dt * S[n + i, a]
    # Torque terms: w_τ‖τ_k‖² and the chain of differences w_Δτ‖τ_k − τ_{k−1}‖².
    for k in range(N):
        for i in range(n):
            a = k * n + i
            grad[a] += 2.0 * w[W_TAU, i] * (U[k, i] - Tr[k, i])
            if want_hessian:
                H[a, a] += 2.0 * w[W_TAU, i]
            wd = w[W_DTAU, i]
            if wd == 0.0:
                continue
            if k > 0 or has_prev:
                prev = U[k - 1, i] if k > 0 else tau_prev[i]
                d = U[k, i] - prev
                grad[a] += 2.0 * wd * d
                if want_hessian:
                    H[a, a] += 2.0 * wd
            if k > 0:
                grad[a - n] -= 2.0 * wd * (U[k, i] - U[k - 1, i])
                if want_hessian:
                    H[a - n, a - n] += 2.0 * wd
                    H[a - n, a] -= 2.0 * wd
    if want_hessian:
        for a in range(m_all):
            for b in range(a):
                H[a, b] = H[b, a]


# --------------------------------------------------------------------------------------
# Stage-wise linearisation, adjoint gradient and the Riccati step
# --------------------------------------------------------------------------------------
@_jit
def _linearize(
    mode, P, base, w, Q, DQ, DDQ, MF, Qr, DQr, target, U, Tr, tau_prev, has_prev, dt, g,
    friction, A, B, lx, Wx, gu, qp, tmp,
):  # fmt: skip
    """Per-stage derivatives of the problem at U (the Riccati solver's input).

    The semi-implicit Euler step, to first order: δq̇_{k+1} = A_k δx_k + B_k δτ_k and
    δq_{k+1} = δq_k + dt δq̇_{k+1}, with A[k] (n, 2n) = [dt ∂q̈/∂q, I + dt ∂q̈/∂q̇] and
    B[k] (n, n) = dt M⁻¹ (the exact dynamics Jacobians, from the rollout's factors MF
    of M(q_k): `_factored_jacobians`). Only the velocity rows are
    kept: the position rows of the full (2n, 2n) state matrix are the identity plus
    dt times these, and the Riccati passes use that structure.
    lx[k], Wx[k]: gradient and GN Hessian of the state terms of stage k ≥ 1; gu[k]:
    gradient of stage k's torque terms in τ_k (w_τ and the Δτ term with τ_{k−1});
    qp[k]: the latter's gradient in τ_{k−1} (k ≥ 1).
    """
    N, n = U.shape
    jviews = _jacobian_views(tmp, n)
    for k in range(N + 1):
        if k >= 1:
            _stage_cost(
                mode, k, N, P, base, w, Q[k], DQ[k], Qr[k], DQr[k], target, bool(1), lx[k], Wx[k]
            )
        if k == N:
            break
        _factored_jacobians(P, Q[k], DQ[k], DDQ[k], g, friction, MF[k], dt, A[k], B[k], jviews)
        for i in range(n):
            A[k, i, n + i] += 1.0
    for k in range(N):
        for i in range(n):
            v = 2.0 * w[W_TAU, i] * (U[k, i] - Tr[k, i])
            qp[k, i] = 0.0
            if k > 0 or has_prev:
                d = 2.0 * w[W_DTAU, i] * (U[k, i] - (U[k - 1, i] if k > 0 else tau_prev[i]))
                v += d
                if k > 0:
                    qp[k, i] = -d
            gu[k, i] = v


@_jit
def _adjoint_gradient(dt, A, B, lx, gu, qp, grad, tmp):
    """∇J (N·n) from the stage derivatives by the adjoint recursion λ_k = lx_k + Φ_kᵀ λ_{k+1}
    (Φ_k the full (2n, 2n) state matrix of the linearised step, `_linearize`: λ is
    pulled back through the position update q' = q + dt q̇' first)."""
    N, n = gu.shape
    nx = 2 * n
    lam = tmp[:nx]
    nxt = tmp[nx : 2 * nx]
    lam[:] = lx[N]
    for k in range(N - 1, -1, -1):
        for i in range(n):
            lam[n + i] += dt * lam[i]
        Bk = B[k]
        for i in range(n):
            v = gu[k, i]
            for r in range(n):
                v += Bk[r, i] * lam[n + r]
            if k + 1 < N:
                v += qp[k + 1, i]
            grad[k * n + i] = v
        if k >= 1:
            Ak = A[k]
            for c in range(nx):
                v = lx[k, c]
                if c < n:
                    v += lam[c]
                for r in range(n):
                    v += Ak[r, c] * lam[n + r]
                nxt[c] = v
            lam[:] = nxt


@_jit
def _riccati_backward(
    w, has_prev, dt, A, B, lx, Wx, gu, qp, free, shift, Kx, Kp, kf, tmp, itmp
):  # fmt: skip
    """Backward Riccati pass of the Gauss–Newton subproblem with the fixed torques held.

    The quadratic model of J in the step (δτ_k) with the linearised step of
    `_linearize`, δx_0 = 0, and δτ_{k,i} = 0 wherever ``free`` is 0 — the reduced
    system H_FF d_F = −∇J_F of the condensed solver, solved stage by stage. The Δτ
    term couples δτ_k with δτ_{k−1}, so the value function is kept over (δx_k, δp_k),
    δp_k = δτ_{k−1}: V_k = ½[δx; δp]ᵀ[[Vxx, Vxp], [Vpx, Vpp]][δx; δp] + vxᵀδx + vpᵀδp.
    ``shift`` is added to every free diagonal (= H_FF + shift·I). Gains: δτ_k = kf_k +
    Kx_k δx_k + Kp_k δp_k (rows of fixed torques zero). Returns (ok, largest free
    diagonal of the Quu_k). Temporaries live in ``tmp`` (`_SCRATCH` floats) and
    ``itmp`` (n ints).

    Each stage first pulls V_{k+1} back through the position update δq_{k+1} = δq_k +
    dt δq̇_{k+1} (Eᵀ V E with E = [[I, dt I], [0, I]]: onto (δq_k, δq̇_{k+1})), then
    through the velocity rows A[k], B[k] (`_linearize`): the full state matrix's
    identity and dt blocks cost no products, about half the arithmetic of a dense
    (2n, 2n) stage.
    """
    N, n = gu.shape
    nx = 2 * n
    at = int(0)  # noqa: UP018, RUF046  (int(0): not a literal, see _carve)
    Vxx, at = _carve(tmp, at, nx * nx)
    Vxx = Vxx.reshape((nx, nx))
    VA, at = _carve(tmp, at, nx * nx)
    VA = VA.reshape((nx, nx))
    Vxp, at = _carve(tmp, at, nx * n)
    Vxp = Vxp.reshape((nx, n))
    VB, at = _carve(tmp, at, n * n)
    VB = VB.reshape((n, n))
    Qux, at = _carve(tmp, at, n * nx)
    Qux = Qux.reshape((n, nx))
    Vpp, at = _carve(tmp, at, n * n)
    Vpp = Vpp.reshape((n, n))
    Quu, at = _carve(tmp, at, n * n)
    Quu = Quu.reshape((n, n))
    L, at = _carve(tmp, at, n * n)
    L = L.reshape((n, n))
    vx, at = _carve(tmp, at, nx)
    vnew, at = _carve(tmp, at, nx)
    vp, at = _carve(tmp, at, n)
    qu, at = _carve(tmp, at, n)
    rhs, at = _carve(tmp, at, n)
    sol, at = _carve(tmp, at, n)
    D, at = _carve(tmp, at, n)
    idx = itmp[:n]
    Vxx[:, :] = Wx[N]
    vx[:] = lx[N]
    Vxp[:, :] = 0.0
    Vpp[:, :] = 0.0
    vp[:] = 0.0
    # Without a Δτ weight the (δx, δp) coupling is identically zero: skip its terms.
    coupled = False
    for i in range(n):
        coupled = coupled or w[W_DTAU, i] != 0.0
    scale = 0.0
    for k in range(N - 1, -1, -1):
        Ak = A[k]
        Bk = B[k]
        # V_{k+1} onto (δq_k, δq̇_{k+1}): Eᵀ Vxx E (kept symmetric), Eᵀ vx, Eᵀ Vxp —
        # the q̇-columns, then the q̇-rows, gain dt times the q-ones.
        for r in range(nx):
            for i in range(n):
                Vxx[r, n + i] += dt * Vxx[r, i]
        for i in range(n):
            for c in range(nx):
                Vxx[n + i, c] += dt * Vxx[i, c]
            vx[n + i] += dt * vx[i]
            for c in range(n if coupled else 0):
                Vxp[n + i, c] += dt * Vxp[i, c]
        for r in range(nx):
            for c in range(r):
                Vxx[r, c] = Vxx[c, r]
        # VA = Ṽ [[I, 0], A_k] and VB = (Ṽ [0; B_k])'s q̇-rows.
        for r in range(nx):
            for c in range(nx):
                v = Vxx[r, c] if c < n else 0.0
                for s in range(n):
                    v += Vxx[r, n + s] * Ak[s, c]
                VA[r, c] = v
        for r in range(n):
            for c in range(n):
                v = 0.0
                for s in range(n):
                    v += Vxx[n + r, n + s] * Bk[s, c]
                VB[r, c] = v
        for i in range(n):
            D[i] = 2.0 * w[W_DTAU, i] if (k > 0 or has_prev) else 0.0
            for c in range(nx):
                v = 0.0
                for s in range(n):
                    v += Bk[s, i] * VA[n + s, c]
                if coupled:
                    if c < n:
                        v += Vxp[c, i]
                    for s in range(n):
                        v += Vxp[n + s, i] * Ak[s, c]
                Qux[i, c] = v
            for j in range(n):
                v = Vpp[i, j]
                for s in range(n):
                    v += Bk[s, i] * VB[s, j]
                if coupled:
                    for s in range(n):
                        v += Bk[s, i] * Vxp[n + s, j] + Vxp[n + s, i] * Bk[s, j]
                Quu[i, j] = v
            Quu[i, i] += 2.0 * w[W_TAU, i] + D[i]
            v = gu[k, i] + vp[i]
            for s in range(n):
                v += Bk[s, i] * vx[n + s]
            qu[i] = v
        m = 0
        for i in range(n):
            if free[k * n + i]:
                idx[m] = i
                m += 1
                scale = max(scale, Quu[i, i])
        for x in range(m):
            for y in range(m):
                L[x, y] = Quu[idx[x], idx[y]]
            L[x, x] += shift
        if not _cholesky_factor(L, m):
            return False, scale
        # Gains (zero rows for the fixed torques).
        Kxk = Kx[k]
        Kpk = Kp[k]
        kfk = kf[k]
        kfk[:] = 0.0
        Kxk[:, :] = 0.0
        Kpk[:, :] = 0.0
        for x in range(m):
            rhs[x] = -qu[idx[x]]
        _cholesky_substitute(L, m, rhs, sol)
        for x in range(m):
            kf[k, idx[x]] = sol[x]
        if k == 0:
            break  # δx_0 = 0 and δp_0 = 0: only the feed-forward step is needed
        for c in range(nx):
            for x in range(m):
                rhs[x] = -Qux[idx[x], c]
            _cholesky_substitute(L, m, rhs, sol)
            for x in range(m):
                Kx[k, idx[x], c] = sol[x]
        for y in range(m if coupled else 0):
            # Q_up = −diag(D) on the free rows: column idx[y] of Kp is Quu_FF⁻¹ e_y D.
            for x in range(m):
                rhs[x] = D[idx[y]] if x == y else 0.0
            _cholesky_substitute(L, m, rhs, sol)
            for x in range(m):
                Kp[k, idx[x], idx[y]] = sol[x]
        # V_k from the optimal gains: Vxx = Qxx + Quxᵀ Kx, Vxp = Quxᵀ Kp,
        # Vpp = diag(D) + Qupᵀ Kp, vx = qx + Quxᵀ kf, vp = qp + Qupᵀ kf; Qxx and qx
        # through [[I, 0], A_k] as VA was. The sums over the gains' rows run over every
        # torque: a fixed one's row is zero and adds nothing (exactly).
        Wk = Wx[k]
        for r in range(nx):
            v = lx[k, r] + (vx[r] if r < n else 0.0)
            for s in range(n):
                v += Ak[s, r] * vx[n + s]
            for i in range(n):
                v += Qux[i, r] * kfk[i]
            vnew[r] = v
            for c in range(n if coupled else 0):
                v = 0.0
                for i in range(n):
                    v += Qux[i, r] * Kpk[i, c]
                Vxp[r, c] = v
        for r in range(nx):
            vx[r] = vnew[r]
            for c in range(r, nx):
                v = Wk[r, c] + (VA[r, c] if r < n else 0.0)
                for s in range(n):
                    v += Ak[s, r] * VA[n + s, c]
                for i in range(n):
                    v += Qux[i, r] * Kxk[i, c]
                Vxx[r, c] = v
        for r in range(nx):
            for c in range(r):
                Vxx[r, c] = Vxx[c, r]
        for i in range(n):
            for j in range(n):
                Vpp[i, j] = -D[i] * Kp[k, i, j] if free[k * n + i] else 0.0
            Vpp[i, i] += D[i]
            vp[i] = qp[k, i] - (D[i] * kf[k, i] if free[k * n + i] else 0.0)
    return True, scale


@_jit
def _riccati_forward(dt, A, B, Kx, Kp, kf, d, tmp):
    """The step d (N·n) from the gains: δx_0 = 0, δτ_k = kf_k + Kx_k δx_k + Kp_k δτ_{k−1},
    δx_{k+1} by the linearised step (`_linearize`)."""
    N, n = kf.shape
    nx = 2 * n
    dx = tmp[:nx]
    dv = tmp[nx : nx + n]
    dp = tmp[nx + n : nx + 2 * n]
    du = tmp[nx + 2 * n : nx + 3 * n]
    dx[:] = 0.0
    dp[:] = 0.0
    for k in range(N):
        for i in range(n):
            v = kf[k, i]
            for c in range(nx):
                v += Kx[k, i, c] * dx[c]
            for c in range(n):
                v += Kp[k, i, c] * dp[c]
            du[i] = v
            d[k * n + i] = v
        Ak = A[k]
        Bk = B[k]
        for r in range(n):
            v = 0.0
            for c in range(nx):
                v += Ak[r, c] * dx[c]
            for c in range(n):
                v += Bk[r, c] * du[c]
            dv[r] = v
        for r in range(n):
            dx[n + r] = dv[r]
            dx[r] += dt * dv[r]
        dp[:] = du


# --------------------------------------------------------------------------------------
# The solver
# --------------------------------------------------------------------------------------
@_jit
def _project(U, lo, hi):
    N, n = U.shape
    for k in range(N):
        for i in range(n):
            if U[k, i] < lo[i]:
                U[k, i] = lo[i]
            elif U[k, i] > hi[i]:
                U[k, i] = hi[i]


@_jit
def _next_shift(shift, scale):
    """The Levenberg shift ladder: 0, then 10⁻¹² of the largest diagonal, ×100 per failure."""
    return 1e-12 * (scale + 1e-300) if shift == 0.0 else shift * 100.0


@_jit
def _active_set(U, lo, hi, grad, d, free, idx):
    """Mark ``free`` 0 where τ sits on a bound with the gradient pushing outward (1
    elsewhere), zero the step ``d``, list the free torques in ``idx``; returns their count."""
    N, n = U.shape
    Uf = U.reshape(N * n)
    m = 0
    for a in range(N * n):
        i = a % n
        at_lo = Uf[a] <= lo[i] and grad[a] > 0.0
        at_hi = Uf[a] >= hi[i] and grad[a] < 0.0
        free[a] = 0 if (at_lo or at_hi) else 1
        d[a] = 0.0
        if free[a]:
            idx[m] = a
            m += 1
    return m


# The two ways to one Gauss–Newton direction at U (with its rollout Q, DQ): the exact
# gradient ``grad``, the active set (``free``, `_active_set`) and the projected GN step
# ``d`` (zero on the active set). Both take the same arguments (each ignores the other's
# work arrays) and return (number of free torques, ok): ok False if even the shifted GN
# Hessian could not be factored. A tiny Levenberg shift rescues a singular GN Hessian
# (all torque weights zero and a saturated arm). `_solve` is handed one of them: the
# choice is made in Python, so only the solver in use is compiled.
@_jit
def _condensed_direction(
    mode, P, base, w, Qr, DQr, Tr, target, tau_prev, has_prev, lo, hi, dt, g, friction,
    U, Q, DQ, DDQ, MF, grad, d, free, S, H, L, rhs, sol, idx, A, B, lx, Wx, gu, qp, Kx, Kp, kf,
    tmp, itmp,
):  # fmt: skip
    """The dense (N n)² Gauss–Newton system, one Cholesky factorisation of H_FF."""
    _gauss_newton_system(
        mode, P, base, w, Q, DQ, DDQ, Qr, DQr, target, U, Tr, tau_prev, has_prev, dt, g,
        friction, bool(1), S, grad, H, tmp,
    )  # fmt: skip
    m = _active_set(U, lo, hi, grad, d, free, idx)
    if m == 0:
        return 0, True
    shift = 0.0
    scale = 0.0
    for x in range(m):
        scale = max(scale, H[idx[x], idx[x]])
    for _attempt in range(12):
        for x in range(m):
            for y in range(m):
                L[x, y] = H[idx[x], idx[y]]
            L[x, x] += shift
        if _cholesky_factor(L, m):
            for x in range(m):
                rhs[x] = -grad[idx[x]]
            _cholesky_substitute(L, m, rhs, sol)
            for x in range(m):
                d[idx[x]] = sol[x]
            return m, True
        shift = _next_shift(shift, scale)
    return m, False


@_jit
def _riccati_direction(
    mode, P, base, w, Qr, DQr, Tr, target, tau_prev, has_prev, lo, hi, dt, g, friction,
    U, Q, DQ, DDQ, MF, grad, d, free, S, H, L, rhs, sol, idx, A, B, lx, Wx, gu, qp, Kx, Kp, kf,
    tmp, itmp,
):  # fmt: skip
    """Stage-wise: the linearisation, the adjoint gradient and a Riccati recursion."""
    _linearize(
        mode, P, base, w, Q, DQ, DDQ, MF, Qr, DQr, target, U, Tr, tau_prev, has_prev, dt, g,
        friction, A, B, lx, Wx, gu, qp, tmp,
    )  # fmt: skip
    _adjoint_gradient(dt, A, B, lx, gu, qp, grad, tmp)
    m = _active_set(U, lo, hi, grad, d, free, idx)
    if m == 0:
        return 0, True
    shift = 0.0
    for _attempt in range(12):
        ok, scale = _riccati_backward(
            w, has_prev, dt, A, B, lx, Wx, gu, qp, free, shift, Kx, Kp, kf, tmp, itmp
        )
        if ok:
            _riccati_forward(dt, A, B, Kx, Kp, kf, d, tmp)
            return m, True
        shift = _next_shift(shift, scale)
    return m, False


def workspace_size(horizon: int, num_joints: int, solver: str = "riccati") -> tuple[int, int]:
    """(float64 entries, int64 entries) of the ``work``/``iwork`` arrays `solve_mpc` needs."""
    N, n = int(horizon), int(num_joints)
    m, nx = N * n, 2 * n
    floats = 5 * m + 2 * (N + 1) * n + 2 * N * n * n + _scratch_size(n)
    if SOLVERS.index(solver) == SOLVER_CONDENSED:
        floats += nx * m + 2 * m * m + 2 * m
    else:
        floats += N * n * nx + N * n * n + (N + 1) * nx + (N + 1) * nx * nx + 2 * N * n
        floats += N * n * nx + N * n * n + N * n
    return floats, 2 * m + n


@_jit
def _scratch_size(n):
    """Floats of the per-iteration temporaries: the Riccati passes' (`_riccati_backward`),
    or the linearisation's (`_jacobian_scratch`)."""
    return max(16 * n * n + 9 * n, _jacobian_scratch(n))


@_jit
def _carve(work, at, size):
    # Callers pass int(0), not 0: numba compiles one specialisation per literal argument.
    return work[at : at + size], at + size


@_jit
def _views(work, iwork, N, n, solver):
    """The work arrays of one solve, carved from ``work``/``iwork`` (layout of `workspace_size`)."""
    m_all = N * n
    nx = 2 * n
    at = int(0)  # noqa: UP018, RUF046  (int(0): not a literal, see _carve)
    Ut, at = _carve(work, at, m_all)
    Qt, at = _carve(work, at, (N + 1) * n)
    DQt, at = _carve(work, at, (N + 1) * n)
    DDQ, at = _carve(work, at, m_all)
    DDQt, at = _carve(work, at, m_all)
    grad, at = _carve(work, at, m_all)
    d, at = _carve(work, at, m_all)
    mc = m_all if solver == SOLVER_CONDENSED else 0  # the condensed solver's arrays
    S, at = _carve(work, at, nx * mc)
    H, at = _carve(work, at, mc * mc)
    L, at = _carve(work, at, mc * mc)
    rhs, at = _carve(work, at, mc)
    sol, at = _carve(work, at, mc)
    Nr = 0 if solver == SOLVER_CONDENSED else N  # the Riccati solver's stage arrays
    Ns = Nr + 1 if Nr else 0
    A, at = _carve(work, at, Nr * n * nx)
    B, at = _carve(work, at, Nr * n * n)
    lx, at = _carve(work, at, Ns * nx)
    Wx, at = _carve(work, at, Ns * nx * nx)
    gu, at = _carve(work, at, Nr * n)
    qp, at = _carve(work, at, Nr * n)
    Kx, at = _carve(work, at, Nr * n * nx)
    Kp, at = _carve(work, at, Nr * n * n)
    kf, at = _carve(work, at, Nr * n)
    tmp, at = _carve(work, at, _scratch_size(n))
    MF, at = _carve(work, at, N * n * n)
    MFt, at = _carve(work, at, N * n * n)
    if at > work.shape[0] or 2 * m_all + n > iwork.shape[0]:
        raise ValueError("solve_mpc: work arrays smaller than workspace_size(N, n, solver)")
    return (
        Ut.reshape((N, n)), Qt.reshape((N + 1, n)), DQt.reshape((N + 1, n)), grad, d,
        S.reshape((nx, mc)), H.reshape((mc, mc)), L.reshape((mc, mc)), rhs, sol,
        A.reshape((Nr, n, nx)), B.reshape((Nr, n, n)), lx.reshape((Ns, nx)),
        Wx.reshape((Ns, nx, nx)), gu.reshape((Nr, n)), qp.reshape((Nr, n)),
        Kx.reshape((Nr, n, nx)), Kp.reshape((Nr, n, n)), kf.reshape((Nr, n)),
        tmp, iwork[:m_all], iwork[m_all : 2 * m_all], iwork[2 * m_all : 2 * m_all + n],
        DDQ.reshape((N, n)), DDQt.reshape((N, n)), MF.reshape((N, n, n)),
        MFt.reshape((N, n, n)),
    )  # fmt: skip


@_jit
def solve_mpc(
    P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
    tau_prev, U, Q, DQ, work, iwork,
):  # fmt: skip
    """Solve one MPC step in compiled code: minimise J over lo ≤ τ ≤ hi from the guess U.

    The entry point for other ``numba.njit`` code, with the solver chosen at run time by
    ``settings[1]`` — so compiling it compiles both solvers. Code that knows its solver
    (`MPCProblem.solve`, the MPC law) calls `solve_mpc_riccati` or `solve_mpc_condensed`
    (`solver_function`), same arguments, and compiles only that one.

    No allocation proportional to the problem, no Python, nothing checked but the workspace size — pass float64 C-contiguous writable arrays
    (int64 for ``iwork``). n joints, N = U.shape[0] steps:

    * P (n, 7) ``model.packed``; base: ``model.base_length`` (float);
    * weights (6, n): rows w_q, w_dq, w_τ, w_f, w_lim, w_Δτ (`MPCProblem.weights`);
    * lo, hi (n,): the torque box (±inf: unbounded); gravity (2,); friction (n,);
    * settings (5,) float64: [cost mode (0 joint_reference, 1 tip_target),
      solver (0 condensed, 1 riccati), dt, max_iter, has_prev (1: τ_{−1} given)]
      (`MPCProblem.settings`);
    * q0, dq0 (n,): the measured state; Qr, DQr (N+1, n): the reference at t + k·dt;
      Tr (N, n): the torque reference; target (2,): the tip target; tau_prev (n,): τ_{−1};
    * U (N, n): in — the warm start (see `shift_into`), out — the solution (apply U[0]);
    * Q, DQ (N+1, n): out — the predicted states under the solution;
    * work (float64), iwork (int64): at least `workspace_size` (N, n, solver) entries.

    Returns (cost J, iterations, status: 0 converged, 1 max_iter, 2 stalled). Bit-for-bit
    deterministic: the same inputs give the same outputs.
    """
    if int(settings[1]) == SOLVER_CONDENSED:
        return solve_mpc_condensed(
            P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr,
            target, tau_prev, U, Q, DQ, work, iwork,
        )  # fmt: skip
    return solve_mpc_riccati(
        P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
        tau_prev, U, Q, DQ, work, iwork,
    )  # fmt: skip


@_jit
def solve_mpc_riccati(
    P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
    tau_prev, U, Q, DQ, work, iwork,
):  # fmt: skip
    """`solve_mpc` with the Riccati solver (``settings[1]`` must be 1)."""
    N, n = U.shape
    mode = int(settings[0])
    dt = settings[2]
    has_prev = settings[4] != 0.0
    views = _views(work, iwork, N, n, int(settings[1]))
    Ut, Qt, DQt, grad, d, S, H, L, rhs, sol, A, B, lx, Wx, gu, qp, Kx, Kp, kf = views[:19]
    tmp, free, idx, itmp, DDQ, DDQt, MF, MFt = views[19:]
    _project(U, lo, hi)
    _rollout(P, q0, dq0, U, dt, gravity, friction, Q, DQ, DDQ, MF)
    cost = _total_cost(mode, P, base, weights, Q, DQ, Qr, DQr, target, U, Tr, tau_prev, has_prev)
    status = _RUNNING
    iterations = 0
    while status == _RUNNING and iterations < int(settings[3]):
        iterations += 1
        m, ok = _riccati_direction(
            mode, P, base, weights, Qr, DQr, Tr, target, tau_prev, has_prev, lo, hi, dt,
            gravity, friction, U, Q, DQ, DDQ, MF, grad, d, free, S, H, L, rhs, sol, idx, A, B,
            lx, Wx, gu, qp, Kx, Kp, kf, tmp, itmp,
        )  # fmt: skip
        status, cost = _search(
            m, ok, cost, mode, P, base, weights, lo, hi, gravity, friction, dt, q0, dq0, Qr,
            DQr, Tr, target, tau_prev, has_prev, U, Q, DQ, DDQ, MF, Ut, Qt, DQt, DDQt, MFt,
            grad, d,
        )  # fmt: skip
    return cost, iterations, STATUS_MAX_ITER if status == _RUNNING else status


@_jit
def solve_mpc_condensed(
    P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
    tau_prev, U, Q, DQ, work, iwork,
):  # fmt: skip
    """`solve_mpc` with the condensed solver (``settings[1]`` must be 0).

    The same iteration as `solve_mpc_riccati`, line for line but the direction
    function: numba compiles what a function calls, so the choice is two functions."""
    N, n = U.shape
    mode = int(settings[0])
    dt = settings[2]
    has_prev = settings[4] != 0.0
    views = _views(work, iwork, N, n, int(settings[1]))
    Ut, Qt, DQt, grad, d, S, H, L, rhs, sol, A, B, lx, Wx, gu, qp, Kx, Kp, kf = views[:19]
    tmp, free, idx, itmp, DDQ, DDQt, MF, MFt = views[19:]
    _project(U, lo, hi)
    _rollout(P, q0, dq0, U, dt, gravity, friction, Q, DQ, DDQ, MF)
    cost = _total_cost(mode, P, base, weights, Q, DQ, Qr, DQr, target, U, Tr, tau_prev, has_prev)
    status = _RUNNING
    iterations = 0
    while status == _RUNNING and iterations < int(settings[3]):
        iterations += 1
        m, ok = _condensed_direction(
            mode, P, base, weights, Qr, DQr, Tr, target, tau_prev, has_prev, lo, hi, dt,
            gravity, friction, U, Q, DQ, DDQ, MF, grad, d, free, S, H, L, rhs, sol, idx, A, B,
            lx, Wx, gu, qp, Kx, Kp, kf, tmp, itmp,
        )  # fmt: skip
        status, cost = _search(
            m, ok, cost, mode, P, base, weights, lo, hi, gravity, friction, dt, q0, dq0, Qr,
            DQr, Tr, target, tau_prev, has_prev, U, Q, DQ, DDQ, MF, Ut, Qt, DQt, DDQt, MFt,
            grad, d,
        )  # fmt: skip
    return cost, iterations, STATUS_MAX_ITER if status == _RUNNING else status


def solver_function(solver: str) -> Any:
    """The compiled `solve_mpc` of one solver (``"riccati"`` or ``"condensed"``):
    `solve_mpc_riccati` or `solve_mpc_condensed`, looked up when called (so a caller
    gets numba's dispatcher once the kernels are materialized)."""
    return globals()[f"solve_mpc_{SOLVERS[SOLVERS.index(solver)]}"]


_RUNNING = -1
"""`_search`'s status while the iteration goes on."""


@_jit
def _search(
    m, ok, cost, mode, P, base, weights, lo, hi, gravity, friction, dt, q0, dq0, Qr, DQr, Tr,
    target, tau_prev, has_prev, U, Q, DQ, DDQ, MF, Ut, Qt, DQt, DDQt, MFt, grad, d,
):  # fmt: skip
    """One iteration after its direction (m free torques, ok): the convergence tests,
    then backtracking along the projected arc clip(U + α d) until Armijo's condition
    holds, and the accepted point into U, Q, DQ, DDQ, MF (its rollout). Returns (status, cost): `_RUNNING`
    to go on, else the final status."""
    if m == 0:
        return STATUS_CONVERGED, cost
    if not ok:
        return STATUS_STALLED, cost
    N, n = U.shape
    m_all = N * n
    decrement = 0.0
    for a in range(m_all):
        decrement -= grad[a] * d[a]
    if decrement <= _DECREMENT_TOL * cost:
        return STATUS_CONVERGED, cost
    Uf = U.reshape(m_all)
    Utf = Ut.reshape(m_all)
    alpha = 1.0
    for _bt in range(_MAX_BACKTRACKS):
        for a in range(m_all):
            Utf[a] = Uf[a] + alpha * d[a]
        _project(Ut, lo, hi)
        slope = 0.0
        for a in range(m_all):
            slope += grad[a] * (Utf[a] - Uf[a])
        _rollout(P, q0, dq0, Ut, dt, gravity, friction, Qt, DQt, DDQt, MFt)
        trial = _total_cost(
            mode, P, base, weights, Qt, DQt, Qr, DQr, target, Ut, Tr, tau_prev, has_prev
        )
        if trial <= cost + _ARMIJO * slope:
            U[:, :] = Ut
            Q[:, :] = Qt
            DQ[:, :] = DQt
            DDQ[:, :] = DDQt
            MF[:, :, :] = MFt
            return _RUNNING, trial
        alpha *= 0.5
    # No decrease is representable any more: optimal to rounding if the model predicted
    # almost nothing, stalled otherwise.
    return (STATUS_CONVERGED if decrement <= 1e-6 * (1.0 + cost) else STATUS_STALLED), cost


@_jit
def _step_at(
    P, base, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
    tau_prev, U, Q, DQ, work, iwork, grad_out, step_out, free_out,
):  # fmt: skip
    """The first Gauss–Newton direction `solve_mpc` would take at U (not projected):
    gradient, step and active set, for tests and diagnostics. Returns ok."""
    N, n = U.shape
    solver = int(settings[1])
    views = _views(work, iwork, N, n, solver)
    grad, d, S, H, L, rhs, sol, A, B, lx, Wx, gu, qp, Kx, Kp, kf = views[3:19]
    tmp, free, idx, itmp, DDQ, _, MF, _ = views[19:]
    _rollout(P, q0, dq0, U, settings[2], gravity, friction, Q, DQ, DDQ, MF)
    if solver == SOLVER_CONDENSED:
        _, ok = _condensed_direction(
            int(settings[0]), P, base, weights, Qr, DQr, Tr, target, tau_prev,
            settings[4] != 0.0, lo, hi, settings[2], gravity, friction, U, Q, DQ, DDQ, MF, grad,
            d, free, S, H, L, rhs, sol, idx, A, B, lx, Wx, gu, qp, Kx, Kp, kf, tmp, itmp,
        )  # fmt: skip
    else:
        _, ok = _riccati_direction(
            int(settings[0]), P, base, weights, Qr, DQr, Tr, target, tau_prev,
            settings[4] != 0.0, lo, hi, settings[2], gravity, friction, U, Q, DQ, DDQ, MF, grad,
            d, free, S, H, L, rhs, sol, idx, A, B, lx, Wx, gu, qp, Kx, Kp, kf, tmp, itmp,
        )  # fmt: skip
    grad_out[:] = grad
    step_out[:] = d
    free_out[:] = free
    return ok


@_jit
def shift_into(U):
    """Shift the solution U (N, n) one step earlier in place, repeating its last row:
    the warm start of the next control step (compiled twin of `shift_warm_start`)."""
    N = U.shape[0]
    for k in range(N - 1):
        U[k, :] = U[k + 1, :]


# --------------------------------------------------------------------------------------
# Python side
# --------------------------------------------------------------------------------------
def shift_warm_start(solution: ArrayLike) -> FloatArray:
    """The warm start for the next step: the solution moved one step earlier, last row repeated."""
    U = np.asarray(solution, dtype=np.float64)
    out = np.empty_like(U)
    out[:-1] = U[1:]
    out[-1] = U[-1]
    return out


@attrs.frozen
class SolveResult:
    """One MPC solve: torques (N, n), predicted states (N+1, n), cost, iterations, status."""

    tau: FloatArray
    q: FloatArray
    dq: FloatArray
    cost: float
    iterations: int
    status: str

    @property
    def converged(self) -> bool:
        """Whether the solver stopped on its convergence test (not on max_iter or a stall)."""
        return self.status == "converged"


class MPCProblem:
    """The finite-horizon problem of one arm: model, step, weights, bounds, cost mode.

    Weights are per joint, shape (n,) each (in ``tip_target`` mode ``q_weight`` and
    ``terminal_weight`` weight the tip distance and only their first entry is used).
    ``tau_max`` (n,) or None (unbounded). ``solver``: ``"riccati"`` (stage-wise, O(N n³)
    per iteration) or ``"condensed"`` (dense (N n)² Hessian, O(N³ n³)); both take the
    same projected Gauss–Newton steps. The work arrays are allocated once here; `solve`
    is the per-step call, a thin wrapper of the compiled `solve_mpc`.
    """

    def __init__(
        self,
        model: ArmModel,
        *,
        horizon: int,
        dt: float,
        q_weight: ArrayLike,
        dq_weight: ArrayLike,
        tau_weight: ArrayLike,
        terminal_weight: ArrayLike,
        limit_weight: ArrayLike = 0.0,
        dtau_weight: ArrayLike = 0.0,
        tau_max: ArrayLike | None = None,
        cost: str = "joint_reference",
        gravity: ArrayLike = (0.0, 0.0),
        friction: ArrayLike = 0.0,
        max_iter: int = 20,
        solver: str = "riccati",
    ):
        if cost not in COST_MODES:
            raise ValueError(f"cost must be one of {COST_MODES}, got {cost!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        if horizon < 1 or max_iter < 1 or not dt > 0:
            raise ValueError("horizon and max_iter must be >= 1 and dt > 0")
        n = model.num_joints
        N = int(horizon)
        self.model = model
        self.horizon = N
        self.dt = float(dt)
        self.cost_mode = cost
        self.solver = solver
        self.max_iter = int(max_iter)
        self._mode = COST_MODES.index(cost)
        self._P = np.array(model.packed, dtype=np.float64)
        self._base = float(model.base_length)
        weights = [q_weight, dq_weight, tau_weight, terminal_weight, limit_weight, dtau_weight]
        self.weights = np.stack(
            [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in weights]
        ).astype(np.float64, order="C")
        if tau_max is None:
            self.tau_max = np.full(n, np.inf)
        else:
            self.tau_max = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
        self._lo = -self.tau_max
        self._hi = self.tau_max.copy()
        self.gravity = np.array(gravity, dtype=float).reshape(2)
        self.friction = np.array(np.broadcast_to(np.asarray(friction, dtype=float), (n,)))
        self._settings = np.array(
            [self._mode, SOLVERS.index(solver), self.dt, self.max_iter, 0.0], dtype=np.float64
        )
        # Every array handed to the compiled solver is owned here: C-contiguous,
        # writable float64, so numba compiles (or loads) exactly one specialisation.
        self._q0 = np.zeros(n)
        self._dq0 = np.zeros(n)
        self._Qr = np.zeros((N + 1, n))
        self._DQr = np.zeros((N + 1, n))
        self._Tr = np.zeros((N, n))
        self._target = np.zeros(2)
        self._prev = np.zeros(n)
        self._U = np.zeros((N, n))
        self._Q = np.zeros((N + 1, n))
        self._DQ = np.zeros((N + 1, n))
        floats, ints = workspace_size(N, n, solver)
        self._work = np.zeros(floats)
        self._iwork = np.zeros(ints, dtype=np.int64)

    @property
    def settings(self) -> FloatArray:
        """The ``settings`` array of `solve_mpc` (mode, solver, dt, max_iter, has_prev = 0)."""
        return self._settings.copy()

    def _load(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        U: ArrayLike,
        q_ref: ArrayLike | None,
        dq_ref: ArrayLike | None,
        tau_ref: ArrayLike | None,
        target: ArrayLike | None,
        tau_prev: ArrayLike | None,
    ) -> None:
        """Copy one call's inputs into the owned arrays (absent ones: zero)."""
        self._q0[:] = q
        self._dq0[:] = dq
        self._U[:] = U
        for buffer, value in (
            (self._Qr, q_ref),
            (self._DQr, dq_ref),
            (self._Tr, tau_ref),
            (self._target, target),
            (self._prev, tau_prev),
        ):
            buffer[...] = 0.0 if value is None else value
        self._settings[4] = 0.0 if tau_prev is None else 1.0

    def solver_arguments(self) -> tuple[Any, ...]:
        """The 20 arguments of `solve_mpc` for this problem — the arrays themselves, not
        copies: fill q0, dq0 (8, 9), Qr, DQr, Tr, target, tau_prev (10–14) and U (15) in
        place, read U, Q, DQ (15–17) after the call. For compiled callers."""
        return (
            self._P, self._base, self.weights, self._lo, self._hi, self.gravity, self.friction,
            self._settings, self._q0, self._dq0, self._Qr, self._DQr, self._Tr, self._target,
            self._prev, self._U, self._Q, self._DQ, self._work, self._iwork,
        )  # fmt: skip

    def solve(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        warm_start: ArrayLike,
        *,
        q_ref: ArrayLike | None = None,
        dq_ref: ArrayLike | None = None,
        tau_ref: ArrayLike | None = None,
        target: ArrayLike | None = None,
        tau_prev: ArrayLike | None = None,
    ) -> SolveResult:
        """Optimal torques from state (q, q̇) starting from ``warm_start`` (N, n).

        ``q_ref``/``dq_ref`` (N+1, n) are the reference at t + k·dt (``joint_reference``);
        ``tau_ref`` (N, n) the torques ``tau_weight`` pulls toward (default zero);
        ``target`` (2,) the tip target (``tip_target``); ``tau_prev`` the torque applied
        at the previous step (for ``dtau_weight``; None: no Δτ term at k = 0).
        """
        self._load(q, dq, warm_start, q_ref, dq_ref, tau_ref, target, tau_prev)
        cost, iterations, status = solver_function(self.solver)(*self.solver_arguments())
        return SolveResult(
            tau=self._U.copy(),
            q=self._Q.copy(),
            dq=self._DQ.copy(),
            cost=float(cost),
            iterations=int(iterations),
            status=STATUS_NAMES[status],
        )

    def gauss_newton_step(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        U: ArrayLike,
        *,
        q_ref: ArrayLike | None = None,
        dq_ref: ArrayLike | None = None,
        tau_ref: ArrayLike | None = None,
        target: ArrayLike | None = None,
        tau_prev: ArrayLike | None = None,
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """The solver's first direction at U: (∇J, projected GN step, free mask), each (N, n).

        The step solves H_FF d_F = −∇J_F with d = 0 on the active set (torques on a
        bound whose gradient pushes outward), H the Gauss–Newton Hessian.
        """
        self._load(q, dq, U, q_ref, dq_ref, tau_ref, target, tau_prev)
        m = self._U.size
        grad, step, free = np.empty(m), np.empty(m), np.empty(m, dtype=np.int64)
        if not _step_at(*self.solver_arguments(), grad, step, free):
            raise FloatingPointError("the Gauss-Newton Hessian could not be factored")
        shape = self._U.shape
        return grad.reshape(shape), step.reshape(shape), free.reshape(shape).astype(bool)

    def rollout(self, q: ArrayLike, dq: ArrayLike, U: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Predicted joint angles and velocities (N+1, n) under torques U (N, n)."""
        Q, DQ, _ = self._predict(q, dq, U)
        return Q, DQ

    def _predict(
        self, q: ArrayLike, dq: ArrayLike, U: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.model.num_joints
        Q = np.empty((self.horizon + 1, n))
        DQ = np.empty((self.horizon + 1, n))
        DDQ = np.empty((self.horizon, n))
        _rollout(
            self._P, np.array(q, dtype=float), np.array(dq, dtype=float),
            np.array(U, dtype=float), self.dt, self.gravity, self.friction, Q, DQ, DDQ,
            np.empty((self.horizon, n, n)),
        )  # fmt: skip
        return Q, DQ, DDQ

    def cost(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        U: ArrayLike,
        *,
        q_ref: ArrayLike | None = None,
        dq_ref: ArrayLike | None = None,
        tau_ref: ArrayLike | None = None,
        target: ArrayLike | None = None,
        tau_prev: ArrayLike | None = None,
    ) -> float:
        """J(U) from state (q, q̇)."""
        self._load(q, dq, U, q_ref, dq_ref, tau_ref, target, tau_prev)
        Q, DQ = self.rollout(q, dq, self._U)
        return float(
            _total_cost(
                self._mode, self._P, self._base, self.weights, Q, DQ, self._Qr, self._DQr,
                self._target, self._U, self._Tr, self._prev, tau_prev is not None,
            )
        )  # fmt: skip

    def cost_and_gradient(
        self,
        q: ArrayLike,
        dq: ArrayLike,
        U: ArrayLike,
        *,
        q_ref: ArrayLike | None = None,
        dq_ref: ArrayLike | None = None,
        tau_ref: ArrayLike | None = None,
        target: ArrayLike | None = None,
        tau_prev: ArrayLike | None = None,
        hessian: bool = False,
    ) -> tuple[float, FloatArray, FloatArray | None]:
        """J(U), its exact gradient (N, n) and, with ``hessian``, the GN Hessian (N·n, N·n).

        The dense (condensed) construction, whatever ``solver`` is: the reference the
        stage-wise solver is tested against.
        """
        cost = self.cost(
            q, dq, U, q_ref=q_ref, dq_ref=dq_ref, tau_ref=tau_ref, target=target, tau_prev=tau_prev
        )
        Q, DQ, DDQ = self._predict(q, dq, self._U)
        m = self._U.size
        n = self.model.num_joints
        grad = np.empty(m)
        H = np.empty((m, m))
        S = np.empty((2 * n, m))
        _gauss_newton_system(
            self._mode, self._P, self._base, self.weights, Q, DQ, DDQ, self._Qr, self._DQr,
            self._target, self._U, self._Tr, self._prev, tau_prev is not None, self.dt,
            self.gravity, self.friction, hessian, S, grad, H, np.empty(_jacobian_scratch(n)),
        )  # fmt: skip
        return cost, grad.reshape(self._U.shape), (H if hessian else None)


def dynamics_jacobians(
    model: ArmModel,
    q: ArrayLike,
    dq: ArrayLike,
    tau: ArrayLike,
    gravity: ArrayLike = (0.0, 0.0),
    friction: ArrayLike = 0.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(∂q̈/∂q, ∂q̈/∂q̇, ∂q̈/∂τ) of forward dynamics at one state, each (n, n)."""
    n = model.num_joints
    JA, JB = np.empty((n, 2 * n)), np.empty((n, n))
    mu = np.array(np.broadcast_to(np.asarray(friction, dtype=float), (n,)))
    ddq = np.asarray(forward_dynamics(model, q, dq, tau, gravity, friction=mu), dtype=float)
    _dynamics_jacobians(
        np.array(model.packed, dtype=float), np.array(q, dtype=float), np.array(dq, dtype=float),
        ddq, np.array(gravity, dtype=float).reshape(2), mu, 1.0, JA, JB,
        _jacobian_views(np.empty(_jacobian_scratch(n)), n),
    )  # fmt: skip
    return JA[:, :n].copy(), JA[:, n:].copy(), JB


def rnea_derivatives(
    model: ArmModel,
    q: ArrayLike,
    dq: ArrayLike,
    ddq: ArrayLike,
    gravity: ArrayLike = (0.0, 0.0),
    friction: ArrayLike = 0.0,
) -> FloatArray:
    """∂τ/∂(q, q̇) of inverse dynamics at fixed q̈, shape (n, 2n) (q columns first)."""
    n = model.num_joints
    out = np.empty((n, 2 * n))
    _rnea_derivatives(
        np.array(model.packed, dtype=float), np.array(q, dtype=float), np.array(dq, dtype=float),
        np.array(ddq, dtype=float), np.array(gravity, dtype=float).reshape(2),
        np.array(np.broadcast_to(np.asarray(friction, dtype=float), (n,))), out,
        _derivative_views(np.empty(_derivative_scratch(n)), n),
    )  # fmt: skip
    return out
