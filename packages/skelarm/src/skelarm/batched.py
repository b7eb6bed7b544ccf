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
| `step2` | one two-joint arm in registers: arm (14 floats), q0, q1, dq0, dq1, τ0, τ1, cos/sin of the link angles, dt, gravity, f_tip, friction (scalars), enforce; returns (q0, q1, dq0, dq1) |
| `tip_soa` | P, base_length (B,), cos, sin, tip_out (2, B) |

The kernels take the cosines and sines of the link angles (`link_angles_soa`) rather
than q: within one step the law, the bias forces, the mass matrix and the tip all need
the same angles, which are then computed once — the same values the single-arm
kernels compute each time, so the results stay bit-identical.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, cast

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.core.extending import intrinsic
from numpy.typing import NDArray

from skelarm.kernelcache import guard

__all__ = [
    "Workspace",
    "forward_dynamics_soa",
    "link_angles_soa",
    "mass_matrix_soa",
    "rnea_soa",
    "sqrt",
    "step2",
    "step_soa",
    "tip_soa",
    "workspace",
]

guard()  # these kernels are numba's from the start: cache stamps with the callees' files

# error_model="numpy": a float division by zero gives inf/NaN instead of raising, which
# drops the check per division that keeps the loops over arms from vectorising (the
# kernels divide only by positive pivots; `step2` discards what a zero pivot gives).
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@intrinsic
def _sqrt(typingctx, x):
    """``math.sqrt`` of a float64 as the instruction (``llvm.sqrt``): correctly rounded
    like libm's ``sqrt`` (so the same bits; NaN below zero) but, unlike that call,
    vectorisable (it sets no errno). For compiled code only."""
    if x is not types.float64:
        return None

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(fn, args)

    return types.float64(types.float64), codegen


# The intrinsic itself, typed for the checker as the float function it is in compiled code.
sqrt = cast("Callable[[float], float]", _sqrt)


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


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def step2(arm, q0, q1, dq0, dq1, t0, t1, c0, s0, c1, s1, dt, gx, gy, fx, fy, mu0, mu1, enforce):
    """One semi-implicit Euler step with hard stops of one two-joint arm, as
    ``kernels.step_into`` computes it, in registers: returns (q0, q1, dq0, dq1) next.

    ``arm`` is the arm's packed model as a tuple of 14 floats (rows 0 and 1 of
    ``ArmModel.packed``); c0, s0, c1, s1 the cosines and sines of its link angles q0 and
    q0 + q1 (`link_angles_soa`); t0, t1 the torques, (gx, gy) gravity, (fx, fy) the tip
    force, mu0, mu1 the friction. Every line below is the single-arm kernels'
    arithmetic for n = 2, unrolled, in their order (rnea with q̈ = 0, then the mass
    matrix, the Cholesky solve, the integration), so the result is the same to the bit,
    including the operations with zeros that a simplification would drop (they decide
    the signs of zero results).

    It is inlined into the caller, whose loop over arms can then vectorise: it takes no
    arrays (an array argument is reference-counted per call), and the caller must be
    compiled with ``error_model="numpy"`` (with numba's default a division by a zero
    pivot would raise instead of giving the NaN result; the checks also stop the
    vectoriser). Vectorising also needs few arrays in the loop, each read at constant
    offsets (see `skelarm_gym.kernels.vector_step2`).
    """
    l0, m0, i0, x0, y0, lo0, hi0, l1, m1, i1, x1, y1, lo1, hi1 = arm
    # rnea_work_kernel, forward pass (q̈ = 0): link 0, then link 1.
    omega = 0.0 + dq0
    acc0 = 0.0 + 0.0
    rx0 = l0 * c0
    ry0 = l0 * s0
    sx0 = x0 * c0 - y0 * s0
    sy0 = x0 * s0 + y0 * c0
    w2 = omega * omega
    apx = -gx
    apy = -gy
    ax0 = apx - acc0 * sy0 - w2 * sx0
    ay0 = apy + acc0 * sx0 - w2 * sy0
    apx += -acc0 * ry0 - w2 * rx0
    apy += acc0 * rx0 - w2 * ry0
    omega += dq1
    acc1 = acc0 + 0.0
    rx1 = l1 * c1
    ry1 = l1 * s1
    sx1 = x1 * c1 - y1 * s1
    sy1 = x1 * s1 + y1 * c1
    w2 = omega * omega
    ax1 = apx - acc1 * sy1 - w2 * sx1
    ay1 = apy + acc1 * sx1 - w2 * sy1
    # Backward pass: link 1, then link 0; the bias h = τ(q̈ = 0).
    fx = -fx
    fy = -fy
    fix = m1 * ax1 + fx
    fiy = m1 * ay1 + fy
    m = i1 * acc1 + 0.0 + (sx1 * fiy - sy1 * fix) + ((rx1 - sx1) * fy - (ry1 - sy1) * fx)
    h1 = m + mu1 * dq1
    fx, fy = fix, fiy
    fix = m0 * ax0 + fx
    fiy = m0 * ay0 + fy
    m = i0 * acc0 + m + (sx0 * fiy - sy0 * fix) + ((rx0 - sx0) * fy - (ry0 - sy0) * fx)
    h0 = m + mu0 * dq0
    b0 = t0 - h0
    b1 = t1 - h1
    # mass_matrix_kernel: joint and COM positions relative to joint 0, then suffix sums.
    gx0 = 0.0 + x0 * c0 - y0 * s0
    gy0 = 0.0 + x0 * s0 + y0 * c0
    px1 = 0.0 + l0 * c0
    py1 = 0.0 + l0 * s0
    gx1 = px1 + x1 * c1 - y1 * s1
    gy1 = py1 + x1 * s1 + y1 * c1
    sm = 0.0 + m1
    sx = 0.0 + m1 * gx1
    sy = 0.0 + m1 * gy1
    s2 = 0.0 + (m1 * (gx1 * gx1 + gy1 * gy1) + i1)
    M10 = s2 - (0.0 + px1) * sx - (0.0 + py1) * sy + (0.0 * px1 + 0.0 * py1) * sm
    M11 = s2 - (px1 + px1) * sx - (py1 + py1) * sy + (px1 * px1 + py1 * py1) * sm
    sm += m0
    sx += m0 * gx0
    sy += m0 * gy0
    s2 += m0 * (gx0 * gx0 + gy0 * gy0) + i0
    M00 = s2 - (0.0 + 0.0) * sx - (0.0 + 0.0) * sy + (0.0 * 0.0 + 0.0 * 0.0) * sm
    # cholesky_solve: factor, then forward and back substitution.
    # Computed whatever the signs (no branches, so the loop over arms vectorises), then
    # NaN where a pivot is not positive: M is not positive definite.
    L00 = sqrt(M00)
    L10 = M10 / L00
    d1 = M11 - L10 * L10
    L11 = sqrt(d1)
    z0 = b0 / L00
    z1 = (b1 - L10 * z0) / L11
    dd1 = z1 / L11
    dd0 = (z0 - L10 * dd1) / L00
    if not (M00 > 0.0 and d1 > 0.0):
        dd0 = dd1 = math.nan
    # step_kernel: semi-implicit Euler with hard stops.
    v0 = dq0 + dd0 * dt
    v1 = dq1 + dd1 * dt
    q0 = q0 + v0 * dt
    q1 = q1 + v1 * dt
    if enforce:
        if q0 < lo0:
            q0 = lo0
            v0 = 0.0
        elif q0 > hi0:
            q0 = hi0
            v0 = 0.0
        if q1 < lo1:
            q1 = lo1
            v1 = 0.0
        elif q1 > hi1:
            q1 = hi1
            v1 = 0.0
    return q0, q1, v0, v1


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
