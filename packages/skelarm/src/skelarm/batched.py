"""The dynamics kernels over many arms at once, arms innermost (structure of arrays).

Each kernel here computes, for every arm ``a`` of a batch, exactly what the
single-arm kernel of the same name in `skelarm.kernels` computes — the same
floating-point operations in the same order, so the results are bit-identical —
but with the arm index as the innermost, contiguous axis: ``q[i, a]`` is joint ``i``
of arm ``a``. The inner loops then run over arms, which the compiler vectorises, and
nothing is allocated per call: the caller passes a `Workspace` made once.

For ``numba.njit`` code only (nothing is checked). Shapes, for n joints and B arms:

| argument | shape |
|---|---|
| ``P`` | (n, 7, B): per arm, ``ArmModel.packed`` (length, mass, inertia, com x, com y, q min, q max) |
| ``q``, ``dq``, ``ddq``, ``tau``, ``friction`` | (n, B) |
| ``gravity``, ``f_tip`` | (2, B) |
| ``dt`` | (B,) |
| ``enforce`` | (B,) booleans |

| kernel | arguments (outputs last) |
|---|---|
| `link_angles_soa` | q, cos_out (n, B), sin_out (n, B) — of the absolute link angles |
| `rnea_soa` | P, cos, sin, dq, ddq, gravity, f_tip, friction, work, tau_out |
| `mass_matrix_soa` | P, cos, sin, work, M_out (n, n, B) |
| `forward_dynamics_soa` | P, cos, sin, dq, tau, gravity, f_tip, friction, work, ddq_out |
| `step_soa` | P, q, cos, sin, dq, tau, dt, gravity, f_tip, friction, enforce, work, q_out, dq_out |
| `tip_soa` | P, base_length (B,), cos, sin, tip_out (2, B) |

The kernels take the cosines and sines of the link angles (`link_angles_soa`) rather
than q: within one step the law, the bias forces, the mass matrix and the tip all need
the same angles, which are then computed once — the same values the single-arm
kernels compute each time, so the results stay bit-identical.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Workspace",
    "forward_dynamics_soa",
    "link_angles_soa",
    "mass_matrix_soa",
    "rnea_soa",
    "step_soa",
    "tip_soa",
    "workspace",
]

_jit = numba.njit(cache=True, nogil=True)


class Workspace(NamedTuple):
    """Scratch arrays for a batch of ``B`` arms of ``n`` joints (see `workspace`)."""

    links: NDArray[np.float64]  # (n, 7, B): rnea's per-link accelerations and vectors
    sums: NDArray[np.float64]  # (5, B): running sums of the recursions
    points: NDArray[np.float64]  # (4, n, B): joint and COM positions (mass matrix)
    mass: NDArray[np.float64]  # (n, n, B): M, then its Cholesky factor
    rhs: NDArray[np.float64]  # (n, B): τ − h
    zero: NDArray[np.float64]  # (n, B): zeros (q̈ = 0 for the bias forces)
    ddq: NDArray[np.float64]  # (n, B): q̈
    ok: NDArray[np.bool_]  # (B,): the mass matrix was positive definite
    cos: NDArray[np.float64]  # (n, B): cos of the absolute link angles q1 + … + qi
    sin: NDArray[np.float64]  # (n, B): their sines


@_jit
def workspace(n, B):
    """The scratch arrays for ``B`` arms of ``n`` joints (allocate once per batch)."""
    return Workspace(
        np.empty((n, 7, B)),
        np.empty((5, B)),
        np.empty((4, n, B)),
        np.empty((n, n, B)),
        np.empty((n, B)),
        np.zeros((n, B)),
        np.empty((n, B)),
        np.empty(B, dtype=np.bool_),
        np.empty((n, B)),
        np.empty((n, B)),
    )


@_jit
def link_angles_soa(q, c, s):
    """cos and sin of every arm's absolute link angles θ_i = q_1 + … + q_i, into ``c``, ``s``.

    The kernels below take these instead of q: the law, the bias forces, the mass
    matrix and the tip of one state all need the same angles, so one step computes
    them once (the same θ, summed in the same order, so the same values)."""
    n, B = q.shape
    for a in range(B):
        theta = 0.0
        for i in range(n):
            theta += q[i, a]
            c[i, a] = math.cos(theta)
            s[i, a] = math.sin(theta)


@_jit
def rnea_soa(P, cq, sq, dq, ddq, g, f_tip, friction, work, tau):
    """Inverse dynamics of every arm (as ``kernels.rnea_into``) at the state whose link
    angles have cosines ``cq`` and sines ``sq`` (`link_angles_soa`)."""
    n, B = dq.shape
    w = work.links
    s = work.sums
    omega, acc, apx, apy = s[1], s[2], s[3], s[4]
    for a in range(B):
        omega[a] = 0.0
        acc[a] = 0.0
        apx[a] = -g[0, a]
        apy[a] = -g[1, a]
    for i in range(n):
        for a in range(B):
            omega[a] += dq[i, a]
            acc[a] += ddq[i, a]
            c = cq[i, a]
            sn = sq[i, a]
            rx = P[i, 0, a] * c
            ry = P[i, 0, a] * sn
            sx = P[i, 3, a] * c - P[i, 4, a] * sn
            sy = P[i, 3, a] * sn + P[i, 4, a] * c
            w2 = omega[a] * omega[a]
            w[i, 0, a] = apx[a] - acc[a] * sy - w2 * sx
            w[i, 1, a] = apy[a] + acc[a] * sx - w2 * sy
            apx[a] += -acc[a] * ry - w2 * rx
            apy[a] += acc[a] * rx - w2 * ry
            w[i, 2, a] = rx
            w[i, 3, a] = ry
            w[i, 4, a] = sx
            w[i, 5, a] = sy
            w[i, 6, a] = acc[a]
    fx, fy, m = s[0], s[1], s[2]
    for a in range(B):
        fx[a] = -f_tip[0, a]
        fy[a] = -f_tip[1, a]
        m[a] = 0.0
    for i in range(n - 1, -1, -1):
        for a in range(B):
            fix = P[i, 1, a] * w[i, 0, a] + fx[a]
            fiy = P[i, 1, a] * w[i, 1, a] + fy[a]
            dx = w[i, 2, a] - w[i, 4, a]
            dy = w[i, 3, a] - w[i, 5, a]
            m[a] = (
                P[i, 2, a] * w[i, 6, a]
                + m[a]
                + (w[i, 4, a] * fiy - w[i, 5, a] * fix)
                + (dx * fy[a] - dy * fx[a])
            )
            tau[i, a] = m[a] + friction[i, a] * dq[i, a]
            fx[a] = fix
            fy[a] = fiy


@_jit
def mass_matrix_soa(P, cq, sq, work, M):
    """The mass matrix of every arm (as ``kernels.mass_matrix_into``), from the link
    angles' cosines and sines."""
    n, B = cq.shape
    pos = work.points
    px, py, gx, gy = pos[0], pos[1], pos[2], pos[3]
    s = work.sums
    x, y = s[1], s[2]
    for a in range(B):
        x[a] = 0.0
        y[a] = 0.0
    for i in range(n):
        for a in range(B):
            c = cq[i, a]
            sn = sq[i, a]
            px[i, a] = x[a]
            py[i, a] = y[a]
            gx[i, a] = x[a] + P[i, 3, a] * c - P[i, 4, a] * sn
            gy[i, a] = y[a] + P[i, 3, a] * sn + P[i, 4, a] * c
            x[a] += P[i, 0, a] * c
            y[a] += P[i, 0, a] * sn
    s0, s1x, s1y, s2 = s[0], s[1], s[2], s[3]
    for a in range(B):
        s0[a] = 0.0
        s1x[a] = 0.0
        s1y[a] = 0.0
        s2[a] = 0.0
    for k in range(n - 1, -1, -1):
        for a in range(B):
            mk = P[k, 1, a]
            s0[a] += mk
            s1x[a] += mk * gx[k, a]
            s1y[a] += mk * gy[k, a]
            s2[a] += mk * (gx[k, a] * gx[k, a] + gy[k, a] * gy[k, a]) + P[k, 2, a]
        for i in range(k + 1):
            for a in range(B):
                v = (
                    s2[a]
                    - (px[i, a] + px[k, a]) * s1x[a]
                    - (py[i, a] + py[k, a]) * s1y[a]
                    + (px[i, a] * px[k, a] + py[i, a] * py[k, a]) * s0[a]
                )
                M[i, k, a] = v
                M[k, i, a] = v


@_jit
def _cholesky_solve_soa(M, b, ok, x):
    """Solve M x = b per arm (M overwritten by its factor); NaN where M is not positive definite."""
    n, B = b.shape
    for a in range(B):
        ok[a] = True
    for j in range(n):
        for a in range(B):
            d = M[j, j, a]
            for k in range(j):
                d -= M[j, k, a] * M[j, k, a]
            if not d > 0.0:
                ok[a] = False
            d = math.sqrt(d) if d > 0.0 else 1.0
            M[j, j, a] = d
            for i in range(j + 1, n):
                v = M[i, j, a]
                for k in range(j):
                    v -= M[i, k, a] * M[j, k, a]
                M[i, j, a] = v / d
    for i in range(n):
        for a in range(B):
            v = b[i, a]
            for k in range(i):
                v -= M[i, k, a] * x[k, a]
            x[i, a] = v / M[i, i, a]
    for i in range(n - 1, -1, -1):
        for a in range(B):
            v = x[i, a]
            for k in range(i + 1, n):
                v -= M[k, i, a] * x[k, a]
            x[i, a] = v / M[i, i, a]
    for a in range(B):
        if not ok[a]:
            for i in range(n):
                x[i, a] = np.nan


@_jit
def forward_dynamics_soa(P, cq, sq, dq, tau, g, f_tip, friction, work, ddq):
    """q̈ of every arm (as ``kernels.forward_dynamics_into``), from the link angles'
    cosines and sines."""
    n, B = dq.shape
    rhs = work.rhs
    rnea_soa(P, cq, sq, dq, work.zero, g, f_tip, friction, work, rhs)  # the bias h
    for i in range(n):
        for a in range(B):
            rhs[i, a] = tau[i, a] - rhs[i, a]
    mass_matrix_soa(P, cq, sq, work, work.mass)
    _cholesky_solve_soa(work.mass, rhs, work.ok, ddq)


@_jit
def step_soa(P, q, cq, sq, dq, tau, dt, g, f_tip, friction, enforce, work, q_out, dq_out):
    """One semi-implicit Euler step with hard stops for every arm (as ``kernels.step_into``);
    ``cq``, ``sq`` are the link angles' cosines and sines at ``q``."""
    n, B = q.shape
    ddq = work.ddq
    forward_dynamics_soa(P, cq, sq, dq, tau, g, f_tip, friction, work, ddq)
    for i in range(n):
        for a in range(B):
            v = dq[i, a] + ddq[i, a] * dt[a]
            x = q[i, a] + v * dt[a]
            if enforce[a]:
                if x < P[i, 5, a]:
                    x = P[i, 5, a]
                    v = 0.0
                elif x > P[i, 6, a]:
                    x = P[i, 6, a]
                    v = 0.0
            q_out[i, a] = x
            dq_out[i, a] = v


@_jit
def tip_soa(P, base_length, cq, sq, tip):
    """The tip position of every arm (as `skelarm.kinematics.tip_position` on one state),
    from the link angles' cosines and sines."""
    n, B = cq.shape
    for a in range(B):
        tip[0, a] = base_length[a]
        tip[1, a] = 0.0
    for i in range(n):
        for a in range(B):
            tip[0, a] += P[i, 0, a] * cq[i, a]
            tip[1, a] += P[i, 0, a] * sq[i, a]
