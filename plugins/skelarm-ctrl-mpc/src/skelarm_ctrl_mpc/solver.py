"""The MPC optimal-control problem and its box-constrained Gauss–Newton solver (numba).

Decision variables: the torque sequence U = (τ_0 … τ_{N−1}), shape (N, n).
Prediction: the arm's own dynamics integrated by semi-implicit Euler at the
simulator step, exactly as the plant does (without the hard stops)::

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

import attrs
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ArmModel
from skelarm.kernels import cholesky_factor as _cholesky_factor
from skelarm.kernels import cholesky_substitute as _cholesky_substitute
from skelarm.kernels import forward_dynamics_into as _forward_dynamics_kernel
from skelarm.kernels import mass_matrix_into as _mass_matrix_kernel

__all__ = ["COST_MODES", "MPCProblem", "SolveResult", "shift_warm_start"]

FloatArray = NDArray[np.float64]

COST_MODES = ("joint_reference", "tip_target")
"""The values of ``[controller].cost``, in the order of their numeric codes."""

# Rows of the (6, n) weight table handed to the kernels.
W_Q, W_DQ, W_TAU, W_TERMINAL, W_LIMIT, W_DTAU = range(6)

STATUS_CONVERGED, STATUS_MAX_ITER, STATUS_STALLED = 0, 1, 2
_STATUS_NAMES = ("converged", "max_iter", "stalled")

# Stop when the Newton decrement −∇Jᵀd (twice the decrease the quadratic model
# predicts) is below this fraction of the cost: further steps change the torques by
# far less than the plant's own rounding matters.
_DECREMENT_TOL = 1e-9
_ARMIJO = 1e-4
_MAX_BACKTRACKS = 30

_jit = numba.njit(cache=True, nogil=True)


# --------------------------------------------------------------------------------------
# Dynamics derivatives
# --------------------------------------------------------------------------------------
@_jit
def _rnea_derivatives(P, q, dq, ddq, g, friction, dtau):
    """∂τ/∂(q, q̇) of the planar RNEA at fixed q̈ (forward mode), dtau shape (n, 2n).

    Mirrors `skelarm.dynamics._rnea_kernel` line by line (with f_tip = 0); every
    scalar carries a tangent row over the 2n directions (q_1…q_n, q̇_1…q̇_n).
    """
    n = q.shape[0]
    T = 2 * n
    ag = np.empty((n, 2))
    dag = np.zeros((n, 2, T))
    r = np.empty((n, 2))
    dr = np.zeros((n, 2, T))
    s = np.empty((n, 2))
    ds = np.zeros((n, 2, T))
    alpha = np.empty(n)
    dtheta = np.zeros(T)
    domega = np.zeros(T)
    dw2 = np.empty(T)
    dap = np.zeros((2, T))
    theta = 0.0
    omega = 0.0
    acc = 0.0
    apx = -g[0]
    apy = -g[1]
    for i in range(n):
        theta += q[i]
        omega += dq[i]
        acc += ddq[i]
        dtheta[i] = 1.0
        domega[n + i] = 1.0
        c = math.cos(theta)
        sn = math.sin(theta)
        rx = P[i, 0] * c
        ry = P[i, 0] * sn
        sx = P[i, 3] * c - P[i, 4] * sn
        sy = P[i, 3] * sn + P[i, 4] * c
        w2 = omega * omega
        for t in range(T):
            dw2[t] = 2.0 * omega * domega[t]
            dr[i, 0, t] = -ry * dtheta[t]
            dr[i, 1, t] = rx * dtheta[t]
            ds[i, 0, t] = -sy * dtheta[t]
            ds[i, 1, t] = sx * dtheta[t]
            dag[i, 0, t] = dap[0, t] - acc * ds[i, 1, t] - dw2[t] * sx - w2 * ds[i, 0, t]
            dag[i, 1, t] = dap[1, t] + acc * ds[i, 0, t] - dw2[t] * sy - w2 * ds[i, 1, t]
            dap[0, t] += -acc * dr[i, 1, t] - dw2[t] * rx - w2 * dr[i, 0, t]
            dap[1, t] += acc * dr[i, 0, t] - dw2[t] * ry - w2 * dr[i, 1, t]
        ag[i, 0] = apx - acc * sy - w2 * sx
        ag[i, 1] = apy + acc * sx - w2 * sy
        apx += -acc * ry - w2 * rx
        apy += acc * rx - w2 * ry
        r[i, 0] = rx
        r[i, 1] = ry
        s[i, 0] = sx
        s[i, 1] = sy
        alpha[i] = acc
    fx = 0.0
    fy = 0.0
    dfx = np.zeros(T)
    dfy = np.zeros(T)
    dm = np.zeros(T)
    for i in range(n - 1, -1, -1):
        mass = P[i, 1]
        fix = mass * ag[i, 0] + fx
        fiy = mass * ag[i, 1] + fy
        dx = r[i, 0] - s[i, 0]
        dy = r[i, 1] - s[i, 1]
        for t in range(T):
            dfix = mass * dag[i, 0, t] + dfx[t]
            dfiy = mass * dag[i, 1, t] + dfy[t]
            ddx = dr[i, 0, t] - ds[i, 0, t]
            ddy = dr[i, 1, t] - ds[i, 1, t]
            dm[t] += (
                ds[i, 0, t] * fiy
                + s[i, 0] * dfiy
                - ds[i, 1, t] * fix
                - s[i, 1] * dfix
                + ddx * fy
                + dx * dfy[t]
                - ddy * fx
                - dy * dfx[t]
            )
            dfx[t] = dfix
            dfy[t] = dfiy
        for t in range(T):
            dtau[i, t] = dm[t]
        dtau[i, n + i] += friction[i]
        fx = fix
        fy = fiy


@_jit
def _dynamics_jacobians(P, q, dq, tau, g, friction, Aq, Adq, B):
    """∂q̈/∂q (Aq), ∂q̈/∂q̇ (Adq), ∂q̈/∂τ = M⁻¹ (B) of forward dynamics, each (n, n)."""
    n = q.shape[0]
    ddq = np.empty(n)
    _forward_dynamics_kernel(P, q, dq, tau, g, np.zeros(2), friction, ddq)
    # M q̈ + h(q, q̇) = τ holds identically, so ∂q̈/∂x = −M⁻¹ ∂ID/∂x at the current q̈.
    dtau = np.empty((n, 2 * n))
    _rnea_derivatives(P, q, dq, ddq, g, friction, dtau)
    M = np.empty((n, n))
    _mass_matrix_kernel(P, q, M)
    _cholesky_factor(M, n)
    b = np.empty(n)
    x = np.empty(n)
    for j in range(3 * n):
        for i in range(n):
            if j < 2 * n:
                b[i] = -dtau[i, j]
            else:
                b[i] = 1.0 if i == j - 2 * n else 0.0
        _cholesky_substitute(M, n, b, x)
        for i in range(n):
            if j < n:
                Aq[i, j] = x[i]
            elif j < 2 * n:
                Adq[i, j - n] = x[i]
            else:
                B[i, j - 2 * n] = x[i]


# --------------------------------------------------------------------------------------
# Rollout and cost
# --------------------------------------------------------------------------------------
@_jit
def _rollout(P, q0, dq0, U, dt, g, friction, Q, DQ):
    """Predicted states Q, DQ (N+1, n) under U; the same arithmetic as the plant's step."""
    n = q0.shape[0]
    N = U.shape[0]
    zero2 = np.zeros(2)
    ddq = np.empty(n)
    for i in range(n):
        Q[0, i] = q0[i]
        DQ[0, i] = dq0[i]
    for k in range(N):
        _forward_dynamics_kernel(P, Q[k], DQ[k], U[k], g, zero2, friction, ddq)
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
    """State terms of stage k; with ``want`` also their gradient gx (2n) and GN Hessian Wx (2n, 2n)."""
    n = q.shape[0]
    cost = 0.0
    if want:
        for a in range(2 * n):
            gx[a] = 0.0
            for b in range(2 * n):
                Wx[a, b] = 0.0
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
            mode, k, N, P, base, w, Q[k], DQ[k], Qr[k], DQr[k], target, False, gx, Wx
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
):
    """Exact gradient ``grad`` (N·n) of J at U and, if asked, the GN Hessian ``H``.

    S (2n, N·n) holds ∂x_k/∂U stage by stage: S_{k+1} = A_k S_k + B_k E_k, where only
    the first n·k columns of S_k are non-zero (τ_j for j ≥ k cannot affect x_k).
    """
    N, n = U.shape
    m_all = N * n
    gx = np.empty(2 * n)
    Wx = np.empty((2 * n, 2 * n))
    T = np.empty((2 * n, m_all))
    Aq = np.empty((n, n))
    Adq = np.empty((n, n))
    B = np.empty((n, n))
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
            _stage_cost(mode, k, N, P, base, w, Q[k], DQ[k], Qr[k], DQr[k], target, True, gx, Wx)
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
        _dynamics_jacobians(P, Q[k], DQ[k], U[k], g, friction, Aq, Adq, B)
        for a in range(m):
            # Column a of S_{k+1}: q̇' = q̇ + dt (Aq q + Adq q̇);  q' = q + dt q̇'.
            for i in range(n):
                v = 0.0
                for j in range(n):
                    v += Aq[i, j] * S[j, a] + Adq[i, j] * S[n + j, a]
                col[n + i] = S[n + i, a] + dt * v
            for i in range(n):
                S[n + i, a] = col[n + i]
                S[i, a] = S[i, a] + dt * col[n + i]
        for j in range(n):
            a = m + j
            for i in range(n):
                S[n + i, a] = dt * B[i, j]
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
def _solve(
    mode,
    P,
    base,
    w,
    q0,
    dq0,
    Qr,
    DQr,
    Tr,
    target,
    tau_prev,
    has_prev,
    lo,
    hi,
    dt,
    g,
    friction,
    max_iter,
    U,
    Q,
    DQ,
    Ut,
    Qt,
    DQt,
    S,
    grad,
    H,
    L,
    d,
    rhs,
    sol,
    free,
):
    """Minimise J over the box lo ≤ τ ≤ hi from the initial guess U (overwritten with the
    solution; Q, DQ with its prediction). Returns (cost, iterations, status)."""
    N, n = U.shape
    m_all = N * n
    _project(U, lo, hi)
    _rollout(P, q0, dq0, U, dt, g, friction, Q, DQ)
    cost = _total_cost(mode, P, base, w, Q, DQ, Qr, DQr, target, U, Tr, tau_prev, has_prev)
    status = STATUS_MAX_ITER
    iterations = 0
    Uf = U.reshape(m_all)
    Utf = Ut.reshape(m_all)
    while iterations < max_iter:
        iterations += 1
        _gauss_newton_system(
            mode,
            P,
            base,
            w,
            Q,
            DQ,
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
            True,
            S,
            grad,
            H,
        )
        # Variables on a bound whose gradient pushes further out stay fixed this step.
        m = 0
        for a in range(m_all):
            i = a % n
            at_lo = Uf[a] <= lo[i] and grad[a] > 0.0
            at_hi = Uf[a] >= hi[i] and grad[a] < 0.0
            if not (at_lo or at_hi):
                free[m] = a
                m += 1
        if m == 0:
            status = STATUS_CONVERGED
            break
        # Cholesky of H_FF; a tiny Levenberg shift rescues a singular GN Hessian (all
        # torque weights zero and a saturated arm).
        scale = 0.0
        for x in range(m):
            scale = max(scale, H[free[x], free[x]])
        shift = 0.0
        factored = False
        for _attempt in range(12):
            for x in range(m):
                for y in range(m):
                    L[x, y] = H[free[x], free[y]]
                L[x, x] += shift
            if _cholesky_factor(L, m):
                factored = True
                break
            shift = 1e-12 * (scale + 1e-300) if shift == 0.0 else shift * 100.0
        if not factored:
            status = STATUS_STALLED
            break
        for x in range(m):
            rhs[x] = -grad[free[x]]
        _cholesky_substitute(L, m, rhs, sol)
        for a in range(m_all):
            d[a] = 0.0
        decrement = 0.0
        for x in range(m):
            d[free[x]] = sol[x]
            decrement -= grad[free[x]] * sol[x]
        if decrement <= _DECREMENT_TOL * cost:
            status = STATUS_CONVERGED
            break
        # Backtracking along the projected arc clip(U + α d).
        alpha = 1.0
        accepted = False
        for _bt in range(_MAX_BACKTRACKS):
            for a in range(m_all):
                Utf[a] = Uf[a] + alpha * d[a]
            _project(Ut, lo, hi)
            slope = 0.0
            for a in range(m_all):
                slope += grad[a] * (Utf[a] - Uf[a])
            _rollout(P, q0, dq0, Ut, dt, g, friction, Qt, DQt)
            trial = _total_cost(
                mode, P, base, w, Qt, DQt, Qr, DQr, target, Ut, Tr, tau_prev, has_prev
            )
            if trial <= cost + _ARMIJO * slope:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            # No decrease is representable any more: optimal to rounding if the model
            # predicted almost nothing, stalled otherwise.
            status = STATUS_CONVERGED if decrement <= 1e-6 * (1.0 + cost) else STATUS_STALLED
            break
        U[:, :] = Ut
        Q[:, :] = Qt
        DQ[:, :] = DQt
        cost = trial
    return cost, iterations, status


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
    ``tau_max`` (n,) or None (unbounded). The work arrays are allocated once here;
    `solve` is the per-step call.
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
    ):
        if cost not in COST_MODES:
            raise ValueError(f"cost must be one of {COST_MODES}, got {cost!r}")
        if horizon < 1 or max_iter < 1 or not dt > 0:
            raise ValueError("horizon and max_iter must be >= 1 and dt > 0")
        n = model.num_joints
        N = int(horizon)
        self.model = model
        self.horizon = N
        self.dt = float(dt)
        self.cost_mode = cost
        self.max_iter = int(max_iter)
        self._mode = COST_MODES.index(cost)
        self._P = np.ascontiguousarray(model.packed)
        self._base = float(model.base_length)
        weights = [q_weight, dq_weight, tau_weight, terminal_weight, limit_weight, dtau_weight]
        self.weights = np.ascontiguousarray(
            np.stack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in weights])
        )
        if tau_max is None:
            self.tau_max = np.full(n, np.inf)
        else:
            self.tau_max = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
        self._lo = -self.tau_max
        self._hi = self.tau_max.copy()
        self.gravity = np.array(gravity, dtype=float).reshape(2)
        self.friction = np.ascontiguousarray(
            np.broadcast_to(np.asarray(friction, dtype=float), (n,))
        )
        m = N * n
        self._U = np.zeros((N, n))
        self._Ut = np.zeros((N, n))
        self._Q = np.zeros((N + 1, n))
        self._DQ = np.zeros((N + 1, n))
        self._Qt = np.zeros((N + 1, n))
        self._DQt = np.zeros((N + 1, n))
        self._S = np.zeros((2 * n, m))
        self._grad = np.zeros(m)
        self._H = np.zeros((m, m))
        self._L = np.zeros((m, m))
        self._d = np.zeros(m)
        self._rhs = np.zeros(m)
        self._sol = np.zeros(m)
        self._free = np.zeros(m, dtype=np.int64)
        self._zero_ref = np.zeros((N + 1, n))
        self._zero_tau = np.zeros((N, n))
        self._zero_target = np.zeros(2)
        self._no_prev = np.zeros(n)

    # The arguments every kernel call shares, normalised once per call.
    def _inputs(
        self,
        q_ref: ArrayLike | None,
        dq_ref: ArrayLike | None,
        tau_ref: ArrayLike | None,
        target: ArrayLike | None,
        tau_prev: ArrayLike | None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, bool]:
        Qr = self._zero_ref if q_ref is None else np.ascontiguousarray(q_ref, dtype=np.float64)
        DQr = self._zero_ref if dq_ref is None else np.ascontiguousarray(dq_ref, dtype=np.float64)
        Tr = self._zero_tau if tau_ref is None else np.ascontiguousarray(tau_ref, dtype=np.float64)
        tgt = (
            self._zero_target if target is None else np.ascontiguousarray(target, dtype=np.float64)
        )
        prev = (
            self._no_prev if tau_prev is None else np.ascontiguousarray(tau_prev, dtype=np.float64)
        )
        return Qr, DQr, Tr, tgt, prev, tau_prev is not None

    def solve(
        self,
        q: FloatArray,
        dq: FloatArray,
        warm_start: FloatArray,
        *,
        q_ref: FloatArray | None = None,
        dq_ref: FloatArray | None = None,
        tau_ref: FloatArray | None = None,
        target: FloatArray | None = None,
        tau_prev: FloatArray | None = None,
    ) -> SolveResult:
        """Optimal torques from state (q, q̇) starting from ``warm_start`` (N, n).

        ``q_ref``/``dq_ref`` (N+1, n) are the reference at t + k·dt (``joint_reference``);
        ``tau_ref`` (N, n) the torques ``tau_weight`` pulls toward (default zero);
        ``target`` (2,) the tip target (``tip_target``); ``tau_prev`` the torque applied
        at the previous step (for ``dtau_weight``; None: no Δτ term at k = 0).
        """
        Qr, DQr, Tr, tgt, prev, has_prev = self._inputs(q_ref, dq_ref, tau_ref, target, tau_prev)
        self._U[:] = warm_start
        cost, iterations, status = _solve(
            self._mode, self._P, self._base, self.weights,
            np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(dq, dtype=np.float64),
            Qr, DQr, Tr, tgt, prev, has_prev, self._lo, self._hi, self.dt, self.gravity, self.friction,
            self.max_iter, self._U, self._Q, self._DQ, self._Ut, self._Qt, self._DQt, self._S,
            self._grad, self._H, self._L, self._d, self._rhs, self._sol, self._free,
        )  # fmt: skip
        return SolveResult(
            tau=self._U.copy(),
            q=self._Q.copy(),
            dq=self._DQ.copy(),
            cost=float(cost),
            iterations=int(iterations),
            status=_STATUS_NAMES[status],
        )

    def rollout(self, q: ArrayLike, dq: ArrayLike, U: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Predicted joint angles and velocities (N+1, n) under torques U (N, n)."""
        n = self.model.num_joints
        Q = np.empty((self.horizon + 1, n))
        DQ = np.empty((self.horizon + 1, n))
        _rollout(
            self._P, np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
            np.ascontiguousarray(U, dtype=float), self.dt, self.gravity, self.friction, Q, DQ,
        )  # fmt: skip
        return Q, DQ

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
        U = np.ascontiguousarray(U, dtype=float)
        Q, DQ = self.rollout(q, dq, U)
        Qr, DQr, Tr, tgt, prev, has_prev = self._inputs(q_ref, dq_ref, tau_ref, target, tau_prev)
        return float(
            _total_cost(
                self._mode,
                self._P,
                self._base,
                self.weights,
                Q,
                DQ,
                Qr,
                DQr,
                tgt,
                U,
                Tr,
                prev,
                has_prev,
            )
        )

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
        """J(U), its exact gradient (N, n) and, with ``hessian``, the GN Hessian (N·n, N·n)."""
        U = np.ascontiguousarray(U, dtype=float)
        Q, DQ = self.rollout(q, dq, U)
        Qr, DQr, Tr, tgt, prev, has_prev = self._inputs(q_ref, dq_ref, tau_ref, target, tau_prev)
        m = U.size
        grad = np.empty(m)
        H = np.empty((m, m))
        S = np.empty((2 * self.model.num_joints, m))
        _gauss_newton_system(
            self._mode, self._P, self._base, self.weights, Q, DQ, Qr, DQr, tgt, U, Tr, prev, has_prev,
            self.dt, self.gravity, self.friction, hessian, S, grad, H,
        )  # fmt: skip
        cost = _total_cost(
            self._mode,
            self._P,
            self._base,
            self.weights,
            Q,
            DQ,
            Qr,
            DQr,
            tgt,
            U,
            Tr,
            prev,
            has_prev,
        )
        return float(cost), grad.reshape(U.shape), (H if hessian else None)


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
    out = (np.empty((n, n)), np.empty((n, n)), np.empty((n, n)))
    _dynamics_jacobians(
        np.ascontiguousarray(model.packed), np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
        np.asarray(tau, dtype=float), np.array(gravity, dtype=float).reshape(2),
        np.ascontiguousarray(np.broadcast_to(np.asarray(friction, dtype=float), (n,))), *out,
    )  # fmt: skip
    return out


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
        np.ascontiguousarray(model.packed), np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
        np.asarray(ddq, dtype=float), np.array(gravity, dtype=float).reshape(2),
        np.ascontiguousarray(np.broadcast_to(np.asarray(friction, dtype=float), (n,))), out,
    )  # fmt: skip
    return out
