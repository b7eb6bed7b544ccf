"""The MPC control law as compiled functions (the `skelarm.compiled` protocol).

`mpc_law` is one receding-horizon step: look the reference up over the horizon, solve
the horizon problem (`solve_mpc_riccati`; `mpc_law_condensed` calls
`solve_mpc_condensed` — `law_function` picks one in Python, so a run compiles one
solver) from the warm start and the measured state, apply the first torque, log the
channels. `mpc_update` hands the solution to the next step:
τ_{−1} ← τ_0 and the warm start ← the solution shifted by one step. `JointSpaceMPC`'s
Python `control`/`update` and the compiled run loop both call these very functions.

Layouts (n joints, N = horizon; `law_sizes` gives the lengths; `params_views`,
`state_views`, `work_views` carve the arrays, from compiled code or Python; the
per-step functions index the flat arrays at the same offsets, `_params_layout` and
`_work_layout`, and are inlined into the law, so that a step makes no views but the
solver's arguments):

* ``params`` = [n, N, cost mode, feed-forward (1/0), base length, solver floats,
  solver ints, 0] then P (n×7, a writable copy of ``model.packed``), weights (6×n), lo,
  hi (n), gravity (2), friction (n), the solver's settings (5), the tip target (2).
* ``state`` = [t0 of the reference table, τ_{−1} (n), the warm start (N×n)].
* ``work`` = [a solution is pending (1/0), its cost, iterations, status, solved] then q0, q̇0
  (n), the horizon's q_r, q̇_r ((N+1)×n), τ_r (N×n), the solution U (N×n), its
  predicted Q, Q̇ ((N+1)×n), the tip (2) and its Jacobian (2×n), zeros (n + 2), the
  solver's work floats, then its int64 work (stored in float64 slots).
* ``ref`` = the joint reference on the control grid t0 + k·dt, one row [q_r (n),
  q̇_r (n), τ_r (n)] per k; its last row is the final pose at rest. One zero row for
  ``tip_target``.

The solution reaches `mpc_update` through ``work`` (the protocol's scratch array
persists between calls in every loop): the law leaves ``state`` alone, so calling it
twice without an update gives the same torque twice.

Every array handed to the solver is a C-contiguous writable float64 view (int64 for
its integer work) — the types `MPCProblem.solve` passes — so the solver is compiled
(or loaded from numba's cache) once, whichever path calls it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from skelarm.compiled import compiled_function, inline_function
from skelarm.kernels import rnea_into
from skelarm_ctrl_mpc.clock import monotonic
from skelarm_ctrl_mpc.solver import (
    SOLVER_CONDENSED,
    SOLVERS,
    _tip,
    solve_mpc_condensed,
    solve_mpc_riccati,
)

__all__ = [
    "COST",
    "HEADER",
    "ITERATIONS",
    "PENDING",
    "SOLVED",
    "STATUS",
    "law_function",
    "law_sizes",
    "mpc_finish",
    "mpc_law",
    "mpc_law_condensed",
    "mpc_prepare",
    "mpc_update",
    "params_views",
    "state_views",
    "work_views",
]

HEADER = 8
"""Leading entries of ``params``: n, N, cost mode, feed-forward, base, solver sizes, 0."""
PENDING, COST, ITERATIONS, STATUS, SOLVED = range(5)
"""The first entries of ``work``: the last solve (pending until `mpc_update` takes it;
solved: there was a solve since the last reset)."""
_SLOTS = 5


def law_sizes(
    num_joints: int, horizon: int, solver_floats: int, solver_ints: int
) -> tuple[int, int, int]:
    """(params, state, work) lengths of a law of n joints and horizon N (see the module)."""
    n, N = num_joints, horizon
    params = HEADER + 7 * n + 6 * n + 2 * n + 2 + n + 5 + 2
    state = 1 + n + N * n
    work = _SLOTS + 2 * n + 2 * (N + 1) * n + 2 * N * n + 2 * (N + 1) * n + 2 + 2 * n
    work += n + 2 + solver_floats + solver_ints
    return params, state, work


@compiled_function
def _take(array, at, size):
    # Callers pass int(...) for constants: a literal argument (0, 2) would make numba
    # compile one more specialisation of this per constant.
    return array[at : at + size], at + size


# The layouts, in one place. The views below serve set-up code and the solver call;
# the per-step functions (`mpc_prepare`, `mpc_finish`, `mpc_update`) index the flat
# arrays at these offsets instead: every view a compiled function makes or passes
# costs reference counting (runtime calls), more than a two-link step's own copying.
@inline_function
def _params_layout(n):
    """Offsets into ``params`` of P, weights, lo, hi, gravity, friction, settings, the
    tip target, and its end."""
    P = int(HEADER)
    weights = P + 7 * n
    lo = weights + 6 * n
    hi = lo + n
    gravity = hi + n
    friction = gravity + 2
    settings = friction + n
    target = settings + 5
    return P, weights, lo, hi, gravity, friction, settings, target, target + 2


_TAU_PREV = 1
"""Offset into ``state`` of τ_{−1} (n); the warm start (N×n) follows it."""


@inline_function
def _work_layout(n, N):
    """Offsets into ``work`` of q0, q̇0, Q_r, Q̇_r, T_r, U, Q, Q̇, the tip, its Jacobian,
    zero (n), zero2 and the solver's work floats."""
    q0 = int(_SLOTS)
    dq0 = q0 + n
    Qr = dq0 + n
    DQr = Qr + (N + 1) * n
    Tr = DQr + (N + 1) * n
    U = Tr + N * n
    Q = U + N * n
    DQ = Q + (N + 1) * n
    tip = DQ + (N + 1) * n
    jac = tip + 2
    zero = jac + 2 * n
    zero2 = zero + n
    return q0, dq0, Qr, DQr, Tr, U, Q, DQ, tip, jac, zero, zero2, zero2 + 2


@compiled_function
def params_views(params):
    """(P (n, 7), weights (6, n), lo, hi, gravity, friction, settings, target) of ``params``."""
    n = int(params[0])
    P, weights, lo, hi, gravity, friction, settings, target, end = _params_layout(n)
    if end > params.shape[0]:
        raise ValueError("mpc law: params shorter than law_sizes")
    return (
        params[P:weights].reshape((n, 7)), params[weights:lo].reshape((6, n)), params[lo:hi],
        params[hi:gravity], params[gravity:friction], params[friction:settings],
        params[settings:target], params[target:end],
    )  # fmt: skip


@compiled_function
def state_views(params, state):
    """(t0 (1,), τ_{−1} (n,), the warm start (N, n)) of ``state``."""
    n = int(params[0])
    N = int(params[1])
    t0, at = _take(state, int(0), int(1))  # noqa: UP018, RUF046
    tau_prev, at = _take(state, at, n)
    warm, at = _take(state, at, N * n)
    if at > state.shape[0]:
        raise ValueError("mpc law: state shorter than law_sizes")
    return t0, tau_prev, warm.reshape((N, n))


@compiled_function
def work_views(params, work):
    """(q0, dq0, Qr, DQr, Tr, U, Q, DQ, tip, jac, zero (n), zero2, solver work, solver
    iwork (int64)) of ``work``."""
    n = int(params[0])
    N = int(params[1])
    q0, dq0, Qr, DQr, Tr, U, Q, DQ, tip, jac, zero, zero2, floats = _work_layout(n, N)
    ints = floats + int(params[5])
    end = ints + int(params[6])
    if end > work.shape[0]:
        raise ValueError("mpc law: work shorter than law_sizes")
    return (
        work[q0:dq0], work[dq0:Qr], work[Qr:DQr].reshape((N + 1, n)),
        work[DQr:Tr].reshape((N + 1, n)), work[Tr:U].reshape((N, n)),
        work[U:Q].reshape((N, n)), work[Q:DQ].reshape((N + 1, n)),
        work[DQ:tip].reshape((N + 1, n)), work[tip:jac], work[jac:zero].reshape((2, n)),
        work[zero:zero2], work[zero2:floats], work[floats:ints], work[ints:end].view(np.int64),
    )  # fmt: skip


@inline_function
def _window(t, t0, dt, ref, work, iQr, iDQr, iTr, N, n):
    """q_r, q̇_r at t + k·dt (k = 0..N) and τ_r (k < N) from the reference table into
    ``work`` at the offsets iQr, iDQr, iTr (row-major (N+1)×n, N×n).

    On the table's grid (the loops' own times): its rows, the last one held. Off the
    grid (a caller's own times): linear interpolation between rows.
    """
    last = ref.shape[0] - 1
    local = t - t0
    k0 = math.floor(local / dt + 0.5)
    aligned = k0 >= 0 and abs(k0 * dt - local) <= 1e-9 * max(1.0, abs(local))
    for k in range(N + 1):
        at = k * n
        if aligned:
            row = min(k0 + k, last)
            for i in range(n):
                work[iQr + at + i] = ref[row, i]
                work[iDQr + at + i] = ref[row, n + i]
                if k < N:
                    work[iTr + at + i] = ref[row, 2 * n + i]
            continue
        s = local / dt + k
        row = 0 if s <= 0.0 else (last if s >= last else math.floor(s))
        w = s - row if 0.0 < s < last else 0.0
        nxt = min(row + 1, last)
        for i in range(n):
            work[iQr + at + i] = (1.0 - w) * ref[row, i] + w * ref[nxt, i]
            work[iDQr + at + i] = (1.0 - w) * ref[row, n + i] + w * ref[nxt, n + i]
            if k < N:
                work[iTr + at + i] = (1.0 - w) * ref[row, 2 * n + i] + w * ref[nxt, 2 * n + i]


@inline_function
def mpc_prepare(t, q, dq, params, state, ref, work):
    """Load one step's problem: the measured state, the horizon's references, the warm
    start (into the solution array U, which the solver improves in place)."""
    n = int(params[0])
    N = int(params[1])
    q0, dq0, Qr, DQr, Tr, U = _work_layout(n, N)[:6]
    for i in range(n):
        work[q0 + i] = q[i]
        work[dq0 + i] = dq[i]
    if params[2] == 0.0:  # joint_reference
        dt = params[_params_layout(n)[6] + 2]  # settings[2]
        _window(t, state[0], dt, ref, work, Qr, DQr, Tr, N, n)
    elif params[3] != 0.0:  # tip_target with feed-forward: hold the current pose
        _hold_pose(params, work)
    warm = _TAU_PREV + n
    for j in range(N * n):
        work[U + j] = state[warm + j]


@compiled_function
def _hold_pose(params, work):
    """τ_r of every stage ← the torque holding the pose q0 (tip_target, feed-forward)."""
    P, _, _, _, gravity, friction, _, _ = params_views(params)
    q0, _, _, _, Tr, _, _, _, _, _, zero, zero2, _, _ = work_views(params, work)
    rnea_into(P, q0, zero, zero, gravity, zero2, friction, Tr[0])
    for k in range(1, Tr.shape[0]):
        for i in range(q0.shape[0]):
            Tr[k, i] = Tr[0, i]


@inline_function
def mpc_finish(solve_time, params, state, work, tau, chan):
    """Apply and log the solve in ``work``: τ = U[0]; the channels (joint_reference:
    q_ref, error; tip_target: tip_ref, tip_error; then ``solve_time``, iterations,
    cost, converged); mark the solution pending for `mpc_update`."""
    n = int(params[0])
    N = int(params[1])
    q0, _, Qr, _, _, U = _work_layout(n, N)[:6]
    for i in range(n):
        tau[i] = work[U + i]
    if params[2] == 0.0:
        for i in range(n):
            chan[i] = work[Qr + i]
            chan[n + i] = work[Qr + i] - work[q0 + i]
        at = 2 * n
    else:
        _tip_channels(params, work, chan)
        at = 4
    work[PENDING] = 1.0
    work[SOLVED] = 1.0
    chan[at] = solve_time
    chan[at + 1] = work[ITERATIONS]
    chan[at + 2] = work[COST]
    chan[at + 3] = 1.0 if work[STATUS] == 0.0 else 0.0


@compiled_function
def _tip_channels(params, work, chan):
    """tip_ref, tip_error (tip_target): the target and its distance from the tip at q0."""
    P, _, _, _, _, _, _, target = params_views(params)
    q0, _, _, _, _, _, _, _, tip, jac, _, _, _, _ = work_views(params, work)
    _tip(P, params[4], q0, tip, jac)
    for c in range(2):
        chan[c] = target[c]
        chan[2 + c] = target[c] - tip[c]


@inline_function
def _solver_arguments(params, state, work):
    """The 20 arguments of the solver (`solve_mpc`), views of the law's arrays."""
    n = int(params[0])
    N = int(params[1])
    P, weights, lo, hi, gravity, friction, settings, target, pend = _params_layout(n)
    q0, dq0, Qr, DQr, Tr, U, Q, DQ, tip, _, _, _, floats = _work_layout(n, N)
    ints = floats + int(params[5])
    end = ints + int(params[6])
    if pend > params.shape[0] or end > work.shape[0] or _TAU_PREV + n > state.shape[0]:
        raise ValueError("mpc law: arrays shorter than law_sizes")
    return (
        params[P:weights].reshape((n, 7)), params[4], params[weights:lo].reshape((6, n)),
        params[lo:hi], params[hi:gravity], params[gravity:friction],
        params[friction:settings], params[settings:target], work[q0:dq0], work[dq0:Qr],
        work[Qr:DQr].reshape((N + 1, n)), work[DQr:Tr].reshape((N + 1, n)),
        work[Tr:U].reshape((N, n)), params[target:pend], state[_TAU_PREV : _TAU_PREV + n],
        work[U:Q].reshape((N, n)), work[Q:DQ].reshape((N + 1, n)),
        work[DQ:tip].reshape((N + 1, n)), work[floats:ints], work[ints:end].view(np.int64),
    )  # fmt: skip


@inline_function
def _record(result, elapsed, params, state, work, tau, chan):
    """The solver's (cost, iterations, status) into ``work``, then `mpc_finish`."""
    work[COST] = result[0]
    work[ITERATIONS] = result[1]
    work[STATUS] = result[2]
    mpc_finish(elapsed, params, state, work, tau, chan)


# The two laws differ in the solver they call only (`law_function` picks one in Python,
# so a run compiles one solver). ``solve_time`` is the wall-clock time of that call.
@compiled_function
def mpc_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """One receding-horizon step with the Riccati solver: `mpc_prepare`,
    `solve_mpc_riccati`, `mpc_finish` (the protocol's ``law``)."""
    mpc_prepare(t, q, dq, params, state, ref, work)
    arguments = _solver_arguments(params, state, work)
    start = monotonic()
    result = solve_mpc_riccati(*arguments)
    _record(result, monotonic() - start, params, state, work, tau, chan)


@compiled_function
def mpc_law_condensed(t, P, q, dq, params, state, ref, work, tau, chan):
    """`mpc_law` with the condensed solver (`solve_mpc_condensed`)."""
    mpc_prepare(t, q, dq, params, state, ref, work)
    arguments = _solver_arguments(params, state, work)
    start = monotonic()
    result = solve_mpc_condensed(*arguments)
    _record(result, monotonic() - start, params, state, work, tau, chan)


def law_function(solver: str) -> Any:
    """The law of one solver (``"riccati"``: `mpc_law`, ``"condensed"``:
    `mpc_law_condensed`): chosen here, in Python, so a run compiles only its solver."""
    return mpc_law_condensed if SOLVERS.index(solver) == SOLVER_CONDENSED else mpc_law


@compiled_function
def mpc_update(t, dt, P, q, dq, params, state, ref, work):
    """Take the pending solution: τ_{−1} ← τ_0, warm start ← the solution shifted one
    step earlier with its last torque repeated (the protocol's ``update``)."""
    if work[PENDING] == 0.0:
        return
    n = int(params[0])
    N = int(params[1])
    U = _work_layout(n, N)[5]
    warm = _TAU_PREV + n
    for i in range(n):
        state[_TAU_PREV + i] = work[U + i]
    for k in range(N):
        src = U + min(k + 1, N - 1) * n
        for i in range(n):
            state[warm + k * n + i] = work[src + i]
    work[PENDING] = 0.0
