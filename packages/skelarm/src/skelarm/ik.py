"""Inverse kinematics of the planar chain: joint angles q that put the tip on a target.

`inverse_kinematics` iterates q ← clip(q + α Δq) from a start pose ``q0``. The error is
e = target − tip(q) (m), E = ½‖e‖², J the 2×n endpoint Jacobian. The methods differ only
in the direction Δq:

* ``lm_sugihara`` (default) — Levenberg–Marquardt with Sugihara's damping
  λ = E + w̄ (w̄ = ``damping``, m²): Δq = (JᵀJ + λI)⁻¹ Jᵀ e. The damping is large far from
  the target (gradient-like, robust) and shrinks to w̄ near it (Gauss–Newton-like, fast).
  Well-behaved at singular poses and for unreachable targets. Choose it unless you have
  a reason not to.
* ``lm`` — the same with a fixed λ = ``damping``. Slightly cheaper to reason about; a
  small λ is fast but twitchy near singularities, a large one slow; λ = 0 is the
  pseudoinverse.
* ``sr_inverse`` — Nakamura's singularity-robust inverse Δq = Jᵀ(JJᵀ + kI)⁻¹ e with
  k = k0 (1 − w/w0)² when the manipulability w = √det(JJᵀ) is below
  w0 = 0.025 · reach², else k = 0 (k0 = ``damping``, m²). An exact pseudoinverse away
  from singularities and a damped one near them: the classic choice for tracking a
  path that passes close to the workspace boundary.
* ``pseudoinverse`` — Moore–Penrose Δq = J⁺ e (the minimum-norm Gauss–Newton step).
  The textbook reference: quadratic convergence on well-conditioned poses, wild steps
  near singularities, and status ``singular`` when it stops on one.
* ``nr`` — Newton–Raphson Δq = J⁻¹ e; only for a square J, i.e. a 2-joint arm (any
  other joint count is a ValueError). Status ``singular`` when det J ≈ 0. With a joint
  frozen on a limit (below) the 2×1 remainder is solved in the least-squares sense.

Because (JᵀJ + λI)⁻¹Jᵀ = Jᵀ(JJᵀ + λI)⁻¹, every method solves a 2×2 system in closed
form whatever the number of joints, so one iteration costs one forward-kinematics pass.

Safeguards shared by all methods (they shape the step, not the law behind it):

* every trial pose is clipped into the joint limits, and a joint sitting on a limit
  that the step would push further out is frozen for that step (its Jacobian column
  dropped, the direction recomputed), so the other joints do the best they can;
* line search: a step that does not reduce ‖e‖ is shortened to the minimiser of a
  quadratic model of E along it (at least ×0.1, at most ×0.5 per try), and a full step
  that overshot that minimiser badly is refined once. This keeps the undamped methods
  from diverging after a huge near-singular step and the damped ones from oscillating
  around an unreachable target. Near a solution the full step is taken, so the
  warm-started case costs one forward-kinematics pass per iteration;
* a damped method that stops dead on a singular pose with the target not reached (the
  stretched or folded arm, where Jᵀe = 0) bends every joint by `SINGULAR_NUDGE` once
  and carries on, so a straight arm can fold towards a target on its own line; if
  that leads nowhere better the pre-nudge pose is returned.

A target out of reach is a large-residual problem: the Gauss–Newton model behind
every method underestimates the curvature there. ``lm_sugihara`` copes (its λ grows
with E); ``lm`` and ``sr_inverse`` with a small damping get there slowly and may use
up ``max_iterations``.

Statuses: ``converged`` (‖e‖ ≤ ``tolerance``), ``stalled`` (the clipped step, or the
backtracked one, fell below ``step_tolerance`` first: a local minimum, a joint limit
in the way, or an unreachable target — the arm then ends pointing at it, with
‖e‖ = distance − reach), ``singular`` (``nr``/``pseudoinverse`` stopped on a singular J:
the linear solve failed or gave no step), ``max_iterations``. ``iterations`` counts
accepted steps: a start that already meets the tolerance reports 0.

`two_link_ik` is the closed-form solver for 2-link arms with an elbow-up/down choice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import lazyjit
from skelarm.lazyjit import kernel
from skelarm.model import LENGTH, Q_MAX, Q_MIN, ArmModel, Skeleton
from skelarm.threads import share_out

__all__ = [
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_STEP_TOLERANCE",
    "IK_METHODS",
    "IK_STATUSES",
    "SEGMENT_X",
    "SEGMENT_Y",
    "SINGULAR_NUDGE",
    "IKResult",
    "PathIKResult",
    "ik_method_code",
    "inverse_kinematics",
    "inverse_kinematics_along_path",
    "inverse_kinematics_along_paths",
    "path_workspace",
    "solve_path_sample",
    "solve_path_with",
    "two_link_ik",
]

FloatArray = NDArray[np.float64]

IK_METHODS: tuple[str, ...] = ("lm_sugihara", "lm", "sr_inverse", "pseudoinverse", "nr")
IK_STATUSES: tuple[str, ...] = ("converged", "stalled", "max_iterations", "singular")

# Method and status codes as the compiled kernel sees them (indices into the tuples above).
_LM_SUGIHARA, _LM, _SR_INVERSE, _PSEUDOINVERSE, _NR = range(5)
_CONVERGED, _STALLED, _MAX_ITERATIONS, _SINGULAR = range(4)
_METHOD_CODES = {name: code for code, name in enumerate(IK_METHODS)}

SINGULAR_NUDGE = 1e-3
"""Bend (rad) applied to every joint once when a damped method stops on a singular pose."""

DEFAULT_MAX_ITERATIONS = 100
"""The solvers' default ``max_iterations`` (per pose, per path sample)."""
DEFAULT_STEP_TOLERANCE = 1e-9
"""The solvers' default ``step_tolerance`` (rad): a step this short ends the iteration."""

# J is treated as rank-deficient when its smaller singular value squared is below this
# fraction of the larger one (σ_min/σ_max < 1e-5): the truncation threshold of the
# pseudoinverse and the test behind the ``singular`` status.
_RCOND = 1e-10
# Nakamura's threshold w0 as a fraction of reach²: for two equal links w/w0 < 1 means
# |sin q2| < 0.1, the last ~6° before the arm is straight or folded.
_SR_W0_FRACTION = 0.025
_MAX_HALVINGS = 60
# Rows of the solver's float workspace (`_solver_workspace`): J, J_try, J_alt (2 rows
# each), then the direction, the trial pose, the alternative trial, the saved pose.
_DIRECTION, _Q_TRY, _Q_ALT, _Q_SAVED = range(6, 10)
_WORK_ROWS = 10
# CPU seconds per sample and joint of `_path_kernel` run interpreted (measured on the
# reaching paths: a prediction and an IK polish of one or two iterations).
_PATH_SAMPLE_COST = 40e-6
# CPU seconds per iteration and joint of `_solve_kernel` run interpreted, at most (an
# iteration is about a path sample's polish).
_SOLVE_ITERATION_COST = 40e-6


@attrs.frozen(eq=False)
class IKResult:
    """Outcome of `inverse_kinematics`.

    Attributes:
        q: joint angles (rad), shape (n,), within the joint limits (read-only).
        residual_norm: ‖target − tip(q)‖ (m).
        iterations: accepted steps taken (0 when the start already met the tolerance).
        status: ``"converged"``, ``"stalled"``, ``"max_iterations"`` or ``"singular"``.
        joint_limits_hit: 0-based indices of the joints that ended exactly on a limit.
    """

    q: FloatArray
    residual_norm: float
    iterations: int
    status: str
    joint_limits_hit: tuple[int, ...]

    @property
    def success(self) -> bool:
        """True when the tip reached the target within the tolerance."""
        return self.status == "converged"


# --------------------------------------------------------------------------------------
# Compiled kernel. P is ArmModel.packed: [l, m, I, cx, cy, qmin, qmax] per link.
# --------------------------------------------------------------------------------------
_jit = kernel  # numba.njit(cache=True, nogil=True), compiled on first use


@_jit
def _tip_and_jacobian(P, base, q, J):
    """Tip (x, y) of pose q; writes the 2×n Jacobian into J. One pass, no allocation."""
    n = q.shape[0]
    theta = 0.0
    for i in range(n):
        theta += q[i]
        J[0, i] = P[i, LENGTH] * math.cos(theta)  # segment vectors, for now
        J[1, i] = P[i, LENGTH] * math.sin(theta)
    # Column i is the tip relative to joint i, turned +90°: a suffix sum of segments.
    rx = 0.0
    ry = 0.0
    for i in range(n - 1, -1, -1):
        rx += J[0, i]
        ry += J[1, i]
        J[0, i] = -ry
        J[1, i] = rx
    return base + rx, ry


@_jit
def _clip_step(P, q, direction, alpha, out):
    """out = clip(q + α·direction) into the limits; returns ‖out − q‖."""
    norm2 = 0.0
    for i in range(q.shape[0]):
        v = q[i] + alpha * direction[i]
        v = min(max(v, P[i, Q_MIN]), P[i, Q_MAX])
        out[i] = v
        d = v - q[i]
        norm2 += d * d
    return math.sqrt(norm2)


@_jit
def _direction(P, q, J, ex, ey, res, method, damping, w0, free, direction):
    """Write the method's Δq into direction; returns (solve_failed, rank_deficient).

    Active set: a joint sitting on a limit that the step would push further out is
    frozen (its Jacobian column dropped) and the direction recomputed, so the other
    joints make the best of it instead of the clip silently spoiling the step.
    """
    n = q.shape[0]
    for i in range(n):
        free[i] = True
    solve_failed = False
    rank_deficient = False
    for _ in range(n + 1):
        # JJᵀ = [[a, b], [b, c]] over the free columns; every law is y = A⁻¹ e, Δq = Jᵀ y.
        a = 0.0
        b = 0.0
        c = 0.0
        n_free = 0
        for i in range(n):
            if free[i]:
                n_free += 1
                a += J[0, i] * J[0, i]
                b += J[0, i] * J[1, i]
                c += J[1, i] * J[1, i]
        half_trace = 0.5 * (a + c)
        radius = math.sqrt(0.25 * (a - c) * (a - c) + b * b)
        mu_max = half_trace + radius
        mu_min = max(half_trace - radius, 0.0)
        # One free column (2×1) has full column rank whenever its link is > 0 long.
        rank_deficient = n_free >= 2 and mu_min <= _RCOND * mu_max
        y0 = 0.0
        y1 = 0.0
        solve_failed = False
        if n_free == 0:
            pass
        elif method == _NR and n_free == 2:
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            if abs(det) <= math.sqrt(_RCOND) * (a + c):
                solve_failed = True
            else:  # Δq = J⁻¹ e by Cramer's rule
                direction[0] = (J[1, 1] * ex - J[0, 1] * ey) / det
                direction[1] = (-J[1, 0] * ex + J[0, 0] * ey) / det
        else:
            # Damping λ of the law; λ = 0 means the Moore–Penrose inverse.
            lam = 0.0
            if method == _LM_SUGIHARA:
                lam = 0.5 * res * res + damping
            elif method == _LM:
                lam = damping
            elif method == _SR_INVERSE and n_free >= 2:  # one free column is never singular
                w = math.sqrt(max(a * c - b * b, 0.0))
                lam = damping * (1.0 - w / w0) ** 2 if w < w0 else 0.0
            if lam > 0.0:
                a_l = a + lam
                c_l = c + lam
                det = a_l * c_l - b * b
                y0 = (c_l * ex - b * ey) / det
                y1 = (-b * ex + a_l * ey) / det
            else:
                # Moore–Penrose through the eigenpairs of JJᵀ, dropping the null one (also
                # nr with a joint frozen on a limit: a 2×1 system, solved least squares).
                for k in range(2):
                    mu = mu_max if k == 0 else mu_min
                    if mu <= _RCOND * mu_max or mu <= 0.0:
                        continue
                    # Eigenvector of [[a, b], [b, c]] for mu; take the better-conditioned form.
                    vx, vy = b, mu - a
                    ux, uy = mu - c, b
                    if ux * ux + uy * uy > vx * vx + vy * vy:
                        vx, vy = ux, uy
                    norm = math.sqrt(vx * vx + vy * vy)
                    if norm == 0.0:  # JJᵀ = mu·I: any basis works
                        vx, vy = (1.0, 0.0) if k == 0 else (0.0, 1.0)
                    else:
                        vx /= norm
                        vy /= norm
                    proj = (vx * ex + vy * ey) / mu
                    y0 += proj * vx
                    y1 += proj * vy
        if not (method == _NR and n_free == 2):
            for i in range(n):
                direction[i] = J[0, i] * y0 + J[1, i] * y1 if free[i] else 0.0
        if solve_failed:
            return True, rank_deficient
        pinned = False
        for i in range(n):
            if free[i] and (
                (q[i] <= P[i, Q_MIN] and direction[i] < 0.0)
                or (q[i] >= P[i, Q_MAX] and direction[i] > 0.0)
            ):
                free[i] = False
                pinned = True
        if not pinned:
            break
    return False, rank_deficient


@_jit
def _trial(P, base, target, q, direction, alpha, q_try, J_try):
    """Clip q + α·Δq into q_try, evaluate it; returns (step norm, ex, ey, residual)."""
    step = _clip_step(P, q, direction, alpha, q_try)
    tx, ty = _tip_and_jacobian(P, base, q_try, J_try)
    ex = target[0] - tx
    ey = target[1] - ty
    return step, ex, ey, math.sqrt(ex * ex + ey * ey)


@_jit
def _solver_workspace(n):
    """The scratch arrays of `_solve_with` for an n-joint arm: (floats (_WORK_ROWS, n), free)."""
    return np.empty((_WORK_ROWS, n)), np.empty(n, dtype=np.bool_)


@_jit
def _iterate(P, base, target, q, method, max_iterations, tol, step_tol, damping, work, free):
    """Iterate in place on q (already clipped); returns (residual, iterations, r_saved, status).

    On return ``work[0:2]`` holds the Jacobian at the returned q (a path's next
    prediction starts from it instead of recomputing it). Before a singular nudge the
    pose is saved in ``work[_Q_SAVED]`` with its residual r_saved (inf when there was no
    nudge), so that the caller can restore it if the nudge did not help. ``work``, ``free``: `_solver_workspace` (no allocation here: a path's
    samples each call this, and allocating cost more than a polish's arithmetic).
    """
    n = q.shape[0]
    J = work[0:2]
    J_try = work[2:4]
    J_alt = work[4:6]
    direction = work[_DIRECTION]
    q_try = work[_Q_TRY]
    q_alt = work[_Q_ALT]
    q_saved = work[_Q_SAVED]
    reach = 0.0
    for i in range(n):
        reach += P[i, LENGTH]
    w0 = _SR_W0_FRACTION * reach * reach
    damped = method != _PSEUDOINVERSE and method != _NR
    nudges_left = 1
    res_saved = math.inf

    tx, ty = _tip_and_jacobian(P, base, q, J)
    ex = target[0] - tx
    ey = target[1] - ty
    res = math.sqrt(ex * ex + ey * ey)
    iterations = 0
    status = _CONVERGED
    while True:
        if res <= tol:
            status = _CONVERGED
            break
        if iterations >= max_iterations:
            status = _MAX_ITERATIONS
            break

        solve_failed, rank_deficient = _direction(
            P, q, J, ex, ey, res, method, damping, w0, free, direction
        )
        if solve_failed:
            status = _SINGULAR
            break

        # Line search on E(α) = ½‖e(q + αΔq)‖², modelled as E0 + g0 α + κ α² from the
        # slope g0 = ∇E·Δq = −(Jᵀe)·Δq and the last trial. A trial that does not reduce
        # E is replaced by the model's minimiser (kept within [0.1, 0.5]·α); an accepted
        # full step that overshot the minimiser by more than 4/3 (a damped step on a
        # large-residual problem, e.g. an unreachable target) is refined once.
        e0 = 0.5 * res * res
        g0 = 0.0
        for i in range(n):
            g0 -= (J[0, i] * ex + J[1, i] * ey) * direction[i]
        alpha = 1.0
        accepted = False
        ex_try = ey_try = res_try = 0.0
        for _ in range(_MAX_HALVINGS):
            step, ex_try, ey_try, res_try = _trial(
                P, base, target, q, direction, alpha, q_try, J_try
            )
            if step < step_tol:
                break
            e_try = 0.5 * res_try * res_try
            kappa = (e_try - e0 - g0 * alpha) / (alpha * alpha)
            alpha_min = -g0 / (2.0 * kappa) if kappa > 0.0 and g0 < 0.0 else alpha
            if res_try < res:
                accepted = True
                if alpha_min < 0.75 * alpha:
                    _, ex_alt, ey_alt, res_alt = _trial(
                        P, base, target, q, direction, alpha_min, q_alt, J_alt
                    )
                    if res_alt < res_try:
                        q_try, q_alt = q_alt, q_try
                        J_try, J_alt = J_alt, J_try
                        ex_try, ey_try, res_try = ex_alt, ey_alt, res_alt
                break
            alpha = min(max(alpha_min, 0.1 * alpha), 0.5 * alpha)

        if not accepted:
            if rank_deficient and not damped:
                status = _SINGULAR
                break
            if not (rank_deficient and nudges_left > 0):
                status = _STALLED
                break
            # Jᵀe = 0 on a singular pose (straight or folded arm): a saddle for a
            # reachable target. Bend every joint a little and try again.
            nudges_left -= 1
            for i in range(n):
                q_saved[i] = q[i]
            res_saved = res
            for i in range(n):
                direction[i] = SINGULAR_NUDGE
            step, ex_try, ey_try, res_try = _trial(P, base, target, q, direction, 1.0, q_try, J_try)
            if step < step_tol:
                status = _STALLED
                break

        for i in range(n):
            q[i] = q_try[i]
        J, J_try = J_try, J
        ex = ex_try
        ey = ey_try
        res = res_try
        iterations += 1
    for i in range(n):  # J(q) where the caller finds it (J may be any of the three pairs)
        work[0, i] = J[0, i]
        work[1, i] = J[1, i]
    return res, iterations, res_saved, status


@_jit
def _solve_kernel(P, base, target, q, method, max_iterations, tol, step_tol, damping):
    """`_solve_with` on a workspace of its own (one solve from Python)."""
    work, free = _solver_workspace(q.shape[0])
    return _solve_with(
        P, base, target, q, method, max_iterations, tol, step_tol, damping, work, free
    )


@_jit
def _solve_with(P, base, target, q, method, max_iterations, tol, step_tol, damping, work, free):
    """Clip q into the limits, solve in place; (residual, iterations, status, joints on a limit).

    Status −1: q or the target is not finite (checked here, where it costs nothing).
    ``work``, ``free``: `_solver_workspace` of the arm's joint count; on a return with
    status ≥ 0, ``work[0:2]`` holds the Jacobian at the returned q.
    """
    n = q.shape[0]
    if not (math.isfinite(target[0]) and math.isfinite(target[1])):
        return math.nan, 0, -1, 0
    for i in range(n):
        if not math.isfinite(q[i]):
            return math.nan, 0, -1, 0
        q[i] = min(max(q[i], P[i, Q_MIN]), P[i, Q_MAX])
    # A start that meets the tolerance (a path's predicted sample, nearly always) is
    # the answer: `_iterate`'s first test, without carving its eight workspace views.
    tx, ty = _tip_and_jacobian(P, base, q, work[0:2])
    ex = target[0] - tx
    ey = target[1] - ty
    res = math.sqrt(ex * ex + ey * ey)
    iterations = 0
    status = _CONVERGED
    if not res <= tol:
        res, iterations, res_saved, status = _iterate(
            P, base, target, q, method, max_iterations, tol, step_tol, damping, work, free
        )
        if res_saved < res:
            # The nudge off a singular pose led nowhere better (e.g. the arm stretched
            # towards an unreachable target is a true minimum): report the earlier pose.
            for i in range(n):
                q[i] = work[_Q_SAVED, i]
            res = res_saved
            _tip_and_jacobian(P, base, q, work[0:2])
    on_limit = 0
    for i in range(n):
        if q[i] == P[i, Q_MIN] or q[i] == P[i, Q_MAX]:
            on_limit += 1
    return res, iterations, status, on_limit


# --------------------------------------------------------------------------------------
# IK along a tip path: one compiled call for every sample
# --------------------------------------------------------------------------------------
# Regularisation of JJᵀ (m²) in the pseudoinverse flow, so that a pose exactly on a
# singularity gives a finite rate; far below JJᵀ of any pose a path can be followed through.
_FLOW_EPSILON = 1e-12


@lazyjit.inline_kernel
def _stage_slope(P, S, vx, vy, row, n):
    """S[row] = J⁺(q) v at the pose q = S[_QS] of n joints, J's rows left in S[_JX],
    S[_JY] (`_tip_and_jacobian`'s arithmetic). Rows of one workspace, not views of it: a
    view costs a pair of reference-count updates, more than this arithmetic's share."""
    theta = 0.0
    for i in range(n):
        theta += S[_QS, i]
        S[_JX, i] = P[i, LENGTH] * math.cos(theta)
        S[_JY, i] = P[i, LENGTH] * math.sin(theta)
    # Column i of J is the tip relative to joint i turned +90°: a suffix sum of segments.
    rx = 0.0
    ry = 0.0
    for i in range(n - 1, -1, -1):
        rx += S[_JX, i]
        ry += S[_JY, i]
        S[_JX, i] = -ry
        S[_JY, i] = rx
    _pinv_apply(S, _JX, _JY, vx, vy, S, row, n)


@lazyjit.inline_kernel
def _pinv_apply(Jm, jx, jy, vx, vy, out, row, n):
    """out[row] = Jᵀ (JJᵀ + εI)⁻¹ v for J's rows Jm[jx], Jm[jy] (their first n columns)."""
    a = _FLOW_EPSILON
    b = 0.0
    c = _FLOW_EPSILON
    for i in range(n):
        a += Jm[jx, i] * Jm[jx, i]
        b += Jm[jx, i] * Jm[jy, i]
        c += Jm[jy, i] * Jm[jy, i]
    det = a * c - b * b
    w0 = (c * vx - b * vy) / det
    w1 = (a * vy - b * vx) / det
    for i in range(n):
        out[row, i] = Jm[jx, i] * w0 + Jm[jy, i] * w1


# Rows of the path's float workspace (`path_workspace`): the four RK4 slopes, the
# stage pose, the Jacobian's two rows, then the solved sample's link segments
# (`SEGMENT_X`, `SEGMENT_Y`); the solver's workspace follows.
_QS, _JX, _JY = range(4, 7)
SEGMENT_X = 7
"""Row of `path_workspace`'s first array holding l_i cos θ_i of the pose
`solve_path_sample` just solved (θ_i = q_1 + … + q_i), when asked to keep it."""
SEGMENT_Y = 8
"""Row of that array holding l_i sin θ_i of that pose."""
_PATH_ROWS = 9


@_jit
def path_workspace(n):
    """The scratch arrays `solve_path_with` needs for an n-joint arm: (predict, solve, free).

    A compiled building block (as `solve_path_with`): a kernel solving many paths
    allocates one workspace and reuses it for each. After `solve_path_sample`, rows 0
    and 1 of ``solve`` hold the Jacobian at the solved pose, and (when it was asked to
    keep them) rows `SEGMENT_X`, `SEGMENT_Y` of ``predict`` its link segments."""
    work, free = _solver_workspace(n)
    return np.empty((_PATH_ROWS, n)), work, free


@_jit
def _predict(P, q, h, v0, a0, v1, a1, out):
    """`_predict_with` of the one step from q (velocities v0 → v1, accelerations a0 → a1)
    on arrays of its own, into ``out``."""
    n = q.shape[0]
    Q = np.empty((2, n))
    V = np.empty((2, 2))
    A = np.empty((2, 2))
    for i in range(n):
        Q[0, i] = q[i]
    for j in range(2):
        V[0, j] = v0[j]
        V[1, j] = v1[j]
        A[0, j] = a0[j]
        A[1, j] = a1[j]
    J = np.empty((2, n))
    _tip_and_jacobian(P, 0.0, q, J)
    _predict_with(P, Q, 1, J, h, V, A, np.empty((_PATH_ROWS, n)), n, Q, False)
    for i in range(n):
        out[i] = Q[1, i]


@lazyjit.inline_kernel
def _predict_with(P, Q, k, J, h, V, A, S, n, R, rates_known):
    """One RK4 step of q̇ = J⁺(q) ṗ(t) over [t_{k−1}, t_{k−1} + h] from Q[k − 1] into Q[k]
    (n joints: a caller that passes a constant has the loops over the joints unrolled).

    Inlined (with `_stage_slope` and `_pinv_apply`) into the path solves that call it
    once per sample: as calls, they cost a path's samples ~20 % more time than their
    arithmetic does inlined (measured on the study's reaches), the floats the same.

    ``V``, ``A``: ṗ and p̈ per sample (K, 2). ``J`` holds the Jacobian at Q[k − 1] in
    its rows 0 and 1: the polish of that sample has just computed it, with the
    arithmetic of `_stage_slope`, so the first slope reuses it (the same floats, one
    Jacobian fewer per sample). With ``rates_known``, R[k − 1] already holds that first
    slope, J⁺(Q[k − 1]) V[k − 1] computed with `_pinv_apply`'s arithmetic from the same
    J (the reaching references' rates, skelarm-tasks-reaching): it is copied, not
    computed again. ṗ at the midpoint comes from the cubic Hermite
    interpolant of ṗ through its end values and slopes (p̈): accurate to O(h⁴), like
    the RK4 step itself. ``S``: (_PATH_ROWS, n) floats (no allocation here: it runs
    once per sample of a path), indexed by row (`_stage_slope`).
    """
    # Element loops, not array expressions: the same arithmetic in the same order, and
    # array expressions (with their shape checks) cost seconds to compile.
    vmx = 0.5 * (V[k - 1, 0] + V[k, 0]) + 0.125 * h * (A[k - 1, 0] - A[k, 0])
    vmy = 0.5 * (V[k - 1, 1] + V[k, 1]) + 0.125 * h * (A[k - 1, 1] - A[k, 1])
    for stage in range(4):
        if stage == 0:
            if rates_known:
                for i in range(n):
                    S[0, i] = R[k - 1, i]
            else:
                _pinv_apply(J, 0, 1, V[k - 1, 0], V[k - 1, 1], S, 0, n)
            continue
        w = 0.5 * h if stage < 3 else h
        for i in range(n):
            S[_QS, i] = Q[k - 1, i] + w * S[stage - 1, i]
        if stage < 3:
            _stage_slope(P, S, vmx, vmy, stage, n)
        else:
            _stage_slope(P, S, V[k, 0], V[k, 1], stage, n)
    for i in range(n):
        Q[k, i] = Q[k - 1, i] + (h / 6.0) * (S[0, i] + 2.0 * S[1, i] + 2.0 * S[2, i] + S[3, i])


@_jit
def _path_kernel(
    P,
    base,
    times,
    p,
    dp,
    ddp,
    method,
    max_iterations,
    tol,
    step_tol,
    damping,
    path_tol,
    q,
    residual,
):
    """IK of every sample of a tip path into q (K, n), q[0] holding the start pose.

    Sample k > 0 starts from sample k − 1 advanced along the pseudoinverse flow
    (`_predict_with`). Returns (k, status) of the first sample whose residual exceeds
    ``path_tol`` or whose IK failed on non-finite input (status −1), else (−1, 0).
    """
    scratch, work, free = path_workspace(q.shape[1])
    return solve_path_with(
        P,
        base,
        times,
        p,
        dp,
        ddp,
        method,
        max_iterations,
        tol,
        step_tol,
        damping,
        path_tol,
        q,
        residual,
        scratch,
        work,
        free,
    )


@_jit
def solve_path_with(
    P,
    base,
    times,
    p,
    dp,
    ddp,
    method,
    max_iterations,
    tol,
    step_tol,
    damping,
    path_tol,
    q,
    residual,
    scratch,
    work,
    free,
):
    """`_path_kernel` on a workspace (`path_workspace`) allocated once by the caller.

    A compiled building block for kernels that make their paths themselves (the
    straight reaches of skelarm-tasks-reaching): called from compiled code, each path
    is solved as `inverse_kinematics_along_path` solves it, bit for bit. ``method``
    is an `ik_method_code`; the other arguments are `_path_kernel`'s."""
    for k in range(times.shape[0]):
        res, status = solve_path_sample(
            P, base, times, p, dp, ddp, k, method, max_iterations, tol, step_tol, damping,
            q, scratch, work, free, False, q.shape[1], q, False,
        )  # fmt: skip
        residual[k] = res
        if status < 0 or not res <= path_tol:
            return k, status
    return -1, 0


@lazyjit.inline_kernel
def solve_path_sample(
    P, base, times, p, dp, ddp, k, method, max_iterations, tol, step_tol, damping, q,
    scratch, work, free, keep_segments, n, rates, rates_known,
):  # fmt: skip
    """Sample k of `solve_path_with` (samples before it solved): q[k] predicted from
    q[k − 1] (k > 0; q[0] holds the start pose) and polished; returns (residual, status).
    ``n`` is the joint count (q.shape[1]; a caller passing a constant gets the loops
    over the joints unrolled); with ``rates_known``, ``rates[k − 1]`` holds
    J⁺(q[k − 1]) ṗ[k − 1] (`_predict_with`), else ``rates`` is not read.

    For a kernel that computes more per sample from the solved pose (the reaching
    references' rates): ``work``'s rows 0, 1 hold the Jacobian at q[k] on return, and
    with ``keep_segments`` ``scratch``'s rows `SEGMENT_X`, `SEGMENT_Y` its link
    segments — the floats a forward-kinematics pass at q[k] would give, so the caller
    need not compute them again.

    A prediction that already meets ``tol`` (nearly every sample of a fine grid) is
    checked here, on q's and p's rows, with `_solve_with`'s arithmetic (its clip, its
    forward kinematics): the same floats, without the views and calls a sample would
    otherwise cost, more than the check's own arithmetic. Any other sample is
    `_solve_with`'s to polish (or to refuse, status −1, when it is not finite).
    """
    if k > 0:
        # From q[k − 1] into q[k]; work's rows 0, 1: J(q[k − 1]), left by its polish.
        _predict_with(
            P, q, k, work, times[k] - times[k - 1], dp, ddp, scratch, n, rates, rates_known
        )
    finite = math.isfinite(p[k, 0]) and math.isfinite(p[k, 1])
    for i in range(n):
        finite = finite and math.isfinite(q[k, i])
    if finite:
        theta = 0.0
        for i in range(n):
            q[k, i] = min(max(q[k, i], P[i, Q_MIN]), P[i, Q_MAX])
            theta += q[k, i]
            scratch[SEGMENT_X, i] = P[i, LENGTH] * math.cos(theta)
            scratch[SEGMENT_Y, i] = P[i, LENGTH] * math.sin(theta)
        # `_tip_and_jacobian`: column i is the tip relative to joint i turned +90°.
        rx = 0.0
        ry = 0.0
        for i in range(n - 1, -1, -1):
            rx += scratch[SEGMENT_X, i]
            ry += scratch[SEGMENT_Y, i]
            work[0, i] = -ry
            work[1, i] = rx
        ex = p[k, 0] - (base + rx)
        ey = p[k, 1] - ry
        res = math.sqrt(ex * ex + ey * ey)
        if res <= tol:
            return res, _CONVERGED
    res, _, status, _ = _solve_with(
        P, base, p[k], q[k], method, max_iterations, tol, step_tol, damping, work, free
    )
    if keep_segments and status >= 0:
        theta = 0.0
        for i in range(n):
            theta += q[k, i]
            scratch[SEGMENT_X, i] = P[i, LENGTH] * math.cos(theta)
            scratch[SEGMENT_Y, i] = P[i, LENGTH] * math.sin(theta)
    return res, status


@_jit
def _paths_kernel(
    P,
    base,
    times,
    p,
    dp,
    ddp,
    method,
    max_iterations,
    tol,
    step_tol,
    damping,
    path_tol,
    q,
    residual,
    failed,
    status,
    v0,
    v1,
):
    """`_path_kernel` of paths v0 ≤ v < v1 of a batch (the arm ``P[v]``, ``base[v]``, the
    path ``p[v]``…, into ``q[v]``, ``residual[v]``, ``failed[v]``, ``status[v]``) on one
    workspace: every path's samples as its own call would solve them."""
    scratch, work, free = path_workspace(q.shape[2])
    for v in range(v0, v1):
        failed[v], status[v] = solve_path_with(
            P[v],
            base[v],
            times,
            p[v],
            dp[v],
            ddp[v],
            method[v],
            max_iterations,
            tol,
            step_tol,
            damping,
            path_tol,
            q[v],
            residual[v],
            scratch,
            work,
            free,
        )


@attrs.frozen(eq=False)
class PathIKResult:
    """Outcome of `inverse_kinematics_along_path`.

    Attributes:
        q: joint angles (rad) per sample, shape (K, n); rows after ``failed`` are unset.
        residual_norm: ‖p_k − tip(q_k)‖ (m) per sample, shape (K,), likewise.
        failed: the first sample missed by more than ``path_tolerance`` (None: none was).
    """

    q: FloatArray
    residual_norm: FloatArray
    failed: int | None


def inverse_kinematics_along_path(
    model: ArmModel,
    times: ArrayLike,
    p: ArrayLike,
    dp: ArrayLike,
    ddp: ArrayLike,
    q0: ArrayLike,
    *,
    method: str = "lm_sugihara",
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    tolerance: float = 1e-6,
    step_tolerance: float = DEFAULT_STEP_TOLERANCE,
    damping: float = 1e-3,
    path_tolerance: float = math.inf,
) -> PathIKResult:
    """`inverse_kinematics` at every sample of a tip path p(t), in one compiled call.

    Sample 0 starts from ``q0``; sample k from sample k − 1 advanced one RK4 step along
    the pseudoinverse flow q̇ = J⁺(q) ṗ(t) (ṗ = ``dp``, p̈ = ``ddp`` give its Hermite
    midpoint), so IK only polishes a pose already on the path and the samples stay on
    one smooth branch of solutions. Stops at the first sample missed by more than
    ``path_tolerance`` (m). ``times`` (K,), ``p``/``dp``/``ddp`` (K, 2); the other
    keywords are those of `inverse_kinematics`.

    Raises:
        ValueError: as `inverse_kinematics` (including a prediction that is not finite,
            reported as a bad start pose).
    """
    n = model.num_joints
    code = ik_method_code(method, n)
    # Fresh writable C-contiguous float64 arrays: one compiled specialisation for all callers.
    t = np.array(times, dtype=np.float64).reshape(-1)
    count = t.shape[0]
    tips, rates, accels = (np.array(v, dtype=np.float64).reshape(count, 2) for v in (p, dp, ddp))
    q = np.empty((count, n))
    start = np.array(q0, dtype=np.float64).reshape(-1)
    if start.shape[0] != n:
        _raise_bad_input(tips[0] if count else (0.0, 0.0), q0, n)
    if max_iterations < 0 or tolerance < 0 or step_tolerance < 0 or damping < 0:
        raise ValueError(
            "IK max_iterations, tolerance, step_tolerance and damping must be >= 0, got "
            f"{max_iterations}, {tolerance}, {step_tolerance}, {damping}"
        )
    residual = np.empty(count)
    if count:
        q[0] = start
    # A short path is solved sooner interpreted than numba compiles (or loads) the kernel.
    if lazyjit.prefer_python(count * n * _PATH_SAMPLE_COST, _path_kernel):
        solve = lazyjit.python_function(_path_kernel)
    else:
        lazyjit.materialize()
        solve = _path_kernel
    failed, status = solve(
        model.packed,
        model.base_length,
        t,
        tips,
        rates,
        accels,
        code,
        int(max_iterations),
        float(tolerance),
        float(step_tolerance),
        float(damping),
        float(path_tolerance),
        q,
        residual,
    )
    if status < 0:
        _raise_bad_input(tips[failed], q[failed], n)
    q.flags.writeable = False
    residual.flags.writeable = False
    return PathIKResult(q, residual, None if failed < 0 else int(failed))


def inverse_kinematics_along_paths(
    models: Sequence[ArmModel],
    times: ArrayLike,
    p: ArrayLike,
    dp: ArrayLike,
    ddp: ArrayLike,
    q0: ArrayLike,
    *,
    methods: Sequence[str] | str = "lm_sugihara",
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    tolerance: float = 1e-6,
    step_tolerance: float = DEFAULT_STEP_TOLERANCE,
    damping: float = 1e-3,
    path_tolerance: float = math.inf,
    threads: int | None = None,
) -> list[PathIKResult]:
    """`inverse_kinematics_along_path` of V paths on one time grid, in compiled calls.

    Path v is followed by ``models[v]`` (every model with the same joint count n) from
    ``q0[v]``: ``times`` (K,), ``p``/``dp``/``ddp`` (V, K, 2), ``q0`` (V, n); ``methods``
    one per path or one for all. Each result is bit for bit what
    ``inverse_kinematics_along_path`` gives for that path alone (the same compiled
    per-path solve, on a workspace allocated once per call instead of per sample). The
    paths are shared out over ``threads`` threads (default: numba's thread count); a path
    does not depend on which thread solved it.

    Raises:
        ValueError: as `inverse_kinematics_along_path`, for the first path at fault.
    """
    count = len(models)
    t = np.array(times, dtype=np.float64).reshape(-1)
    K = t.shape[0]
    tips, rates, accels = (np.array(v, dtype=np.float64).reshape(count, K, 2) for v in (p, dp, ddp))
    names = [methods] * count if isinstance(methods, str) else list(methods)
    n = models[0].num_joints if count else 0
    codes = np.empty(count, dtype=np.int64)
    for v, (model, name) in enumerate(zip(models, names, strict=True)):
        if model.num_joints != n:
            raise ValueError(
                f"every path's arm needs {n} joints, path {v}'s has {model.num_joints}"
            )
        codes[v] = ik_method_code(name, n)
    starts = np.array(q0, dtype=np.float64)
    if starts.shape != (count, n):
        raise ValueError(
            f"q0 needs shape ({count}, {n}) (one start pose per path), got {starts.shape}"
        )
    if max_iterations < 0 or tolerance < 0 or step_tolerance < 0 or damping < 0:
        raise ValueError(
            "IK max_iterations, tolerance, step_tolerance and damping must be >= 0, got "
            f"{max_iterations}, {tolerance}, {step_tolerance}, {damping}"
        )
    if count == 0 or K == 0:
        return [
            inverse_kinematics_along_path(m, t, tips[v], rates[v], accels[v], starts[v])
            for v, m in enumerate(models)
        ]
    P = np.ascontiguousarray(np.stack([m.packed for m in models]))
    base = np.array([m.base_length for m in models], dtype=np.float64)
    q = np.empty((count, K, n))
    q[:, 0] = starts
    residual = np.empty((count, K))
    failed = np.empty(count, dtype=np.int64)
    status = np.empty(count, dtype=np.int64)
    lazyjit.materialize()
    arguments = (
        P,
        base,
        t,
        tips,
        rates,
        accels,
        codes,
        int(max_iterations),
        float(tolerance),
        float(step_tolerance),
        float(damping),
        float(path_tolerance),
        q,
        residual,
        failed,
        status,
    )
    workers = max(1, min(count, threads or _thread_count()))
    share_out(  # the kernel releases the GIL
        lambda v0, v1: _paths_kernel(*arguments, v0, v1),
        [count * w // workers for w in range(workers + 1)],
    )
    results = []
    for v in range(count):
        if status[v] < 0:
            _raise_bad_input(tips[v, failed[v]], q[v, failed[v]], n)
        qv, rv = q[v], residual[v]
        qv.flags.writeable = False
        rv.flags.writeable = False
        results.append(PathIKResult(qv, rv, None if failed[v] < 0 else int(failed[v])))
    return results


def ik_method_code(method: str, num_joints: int) -> int:
    """The code the compiled solvers (`solve_path_with`) take for IK method ``method``
    on an arm of ``num_joints`` joints.

    Raises:
        ValueError: an unknown method, or ``nr`` on an arm without exactly 2 joints.
    """
    code = _METHOD_CODES.get(method)
    if code is None:
        raise ValueError(f"unknown IK method {method!r}; valid methods: {', '.join(IK_METHODS)}")
    if code == _NR and num_joints != 2:
        raise ValueError(
            f"IK method 'nr' (Newton–Raphson) needs a square Jacobian, i.e. 2 joints; "
            f"this arm has {num_joints} joints (use 'lm_sugihara', 'sr_inverse' or 'pseudoinverse')"
        )
    return code


def _thread_count() -> int:
    import numba

    return int(numba.get_num_threads())


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------
def inverse_kinematics(
    skeleton_or_model: Skeleton | ArmModel,
    target: ArrayLike,
    *,
    method: str = "lm_sugihara",
    q0: ArrayLike | None = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    tolerance: float = 1e-6,
    step_tolerance: float = DEFAULT_STEP_TOLERANCE,
    damping: float = 1e-3,
) -> IKResult:
    """Joint angles that put the tip on ``target`` (m), iterating from ``q0``.

    ``q0`` defaults to the skeleton's pose (zeros for a bare `ArmModel`) and is clipped
    into the limits; the skeleton itself is not modified. ``method`` is one of
    `IK_METHODS` (see the module docstring for the laws and when to choose each);
    ``damping`` is w̄ for ``lm_sugihara``, λ for ``lm`` and k0 for ``sr_inverse`` (m²).
    The returned pose is always within the joint limits; check ``result.success``.

    Raises:
        ValueError: unknown method, ``nr`` on an arm without exactly 2 joints, a target
            that is not 2 finite numbers, a ``q0`` of the wrong length, or a negative
            iteration count, tolerance or damping.
    """
    if isinstance(skeleton_or_model, ArmModel):
        model = skeleton_or_model
        start: Any = np.zeros(model.num_joints) if q0 is None else q0
    else:
        model = skeleton_or_model.model
        start = skeleton_or_model.q if q0 is None else q0
    n = model.num_joints
    code = ik_method_code(method, n)
    # Fresh writable C-contiguous copies: one compiled specialisation serves every caller
    # (a read-only or strided target such as `Skeleton.tip` would otherwise compile another).
    goal = np.array(target, dtype=np.float64)
    q = np.array(start, dtype=np.float64).reshape(-1)
    if goal.shape != (2,) or q.shape[0] != n:
        _raise_bad_input(target, start, n)
    if max_iterations < 0 or tolerance < 0 or step_tolerance < 0 or damping < 0:
        raise ValueError(
            "IK max_iterations, tolerance, step_tolerance and damping must be >= 0, got "
            f"{max_iterations}, {tolerance}, {step_tolerance}, {damping}"
        )
    # One solve is done sooner interpreted than numba compiles (or loads) the kernel: a
    # scenario rebuilt after numba was loaded (the GUI's reset) must not compile it.
    if lazyjit.prefer_python(max_iterations * n * _SOLVE_ITERATION_COST, _solve_kernel):
        solve = lazyjit.python_function(_solve_kernel)
    else:
        solve = _solve_kernel
    residual, iterations, status, on_limit = solve(
        model.packed,
        model.base_length,
        goal,
        q,
        code,
        int(max_iterations),
        float(tolerance),
        float(step_tolerance),
        float(damping),
    )
    if status < 0:
        _raise_bad_input(target, start, n)
    q.flags.writeable = False
    hits: tuple[int, ...] = ()
    if on_limit:
        limits = model.limits
        hits = tuple(int(i) for i in np.flatnonzero((q == limits[:, 0]) | (q == limits[:, 1])))
    return IKResult(q, float(residual), int(iterations), IK_STATUSES[status], hits)


def _raise_bad_input(target: Any, q0: Any, n: int) -> None:
    goal = np.asarray(target, dtype=np.float64)
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"IK target must be 2 finite numbers (x, y) in m, got {target!r}")
    raise ValueError(f"IK q0 needs {n} finite values (one per joint, rad), got {q0!r}")


def two_link_ik(model: ArmModel, target: ArrayLike, *, elbow: str = "up") -> FloatArray:
    """Closed-form joint angles (q1, q2) (rad) putting a 2-link arm's tip on ``target``.

    Convention: ``elbow="up"`` gives q2 ≤ 0, which puts the elbow on the left of
    (counter-clockwise from) the line from joint 1 to the target — above it when the arm
    points right along +x; ``elbow="down"`` gives q2 ≥ 0, the mirror image. On the
    boundary of the workspace both coincide. ``base_length`` is accounted for (joint 1
    sits at (base_length, 0)).

    The raw solution is returned even when it violates the joint limits (q1 in (−π, π],
    q2 in [−π, π]): check it with ``model.clip(q)`` or against ``model.limits`` if that
    matters, or try the other elbow.

    Raises:
        ValueError: the model does not have exactly 2 links, ``elbow`` is not "up" or
            "down", or the target lies outside the reachable annulus
            |l1 − l2| ≤ r ≤ l1 + l2 around joint 1 (the message gives r and the annulus).
    """
    if model.num_joints != 2:
        raise ValueError(f"two_link_ik needs a 2-link arm, this one has {model.num_joints} links")
    if elbow not in ("up", "down"):
        raise ValueError(f"two_link_ik elbow must be 'up' or 'down', got {elbow!r}")
    goal = np.asarray(target, dtype=np.float64)
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"two_link_ik target must be 2 finite numbers (x, y) in m, got {target!r}")
    l1, l2 = float(model.lengths[0]), float(model.lengths[1])
    dx = float(goal[0]) - model.base_length
    dy = float(goal[1])
    r = math.hypot(dx, dy)
    inner, outer = abs(l1 - l2), l1 + l2
    # Targets on the boundary come out of FK with rounding error; accept them.
    slack = 1e-12 * outer
    if r > outer + slack or r < inner - slack:
        raise ValueError(
            f"two_link_ik target ({goal[0]:.6g}, {goal[1]:.6g}) is {r:.6g} m from joint 1, "
            f"outside the reachable annulus [{inner:.6g}, {outer:.6g}] m"
        )
    cos_q2 = (r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = math.acos(min(1.0, max(-1.0, cos_q2)))
    if elbow == "up":
        q2 = -q2
    q1 = math.atan2(dy, dx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    q1 = math.remainder(q1, 2.0 * math.pi)  # into [−π, π]
    return np.array([q1, q2])
