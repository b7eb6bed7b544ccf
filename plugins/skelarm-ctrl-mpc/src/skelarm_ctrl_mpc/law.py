"""The MPC control law as compiled functions (the `skelarm.compiled` protocol).

`mpc_law` is one receding-horizon step: look the reference up over the horizon, solve
the horizon problem (`solve_mpc_riccati`; `mpc_law_condensed` calls
`solve_mpc_condensed` — `law_function` picks one in Python, so a run compiles one
solver) from the warm start and the measured state, apply the first torque, log the
channels. `mpc_update` hands the solution to the next step:
τ_{−1} ← τ_0 and the warm start ← the solution shifted by one step. `JointSpaceMPC`'s
Python `control`/`update` and the compiled run loop both call these very functions.

Layouts (n joints, N = horizon; `law_sizes` gives the lengths; `params_views`,
`state_views`, `work_views` carve the arrays, from compiled code or Python):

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

from skelarm.compiled import compiled_function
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


@compiled_function
def params_views(params):
    """(P (n, 7), weights (6, n), lo, hi, gravity, friction, settings, target) of ``params``."""
    n = int(params[0])
    at = int(HEADER)
    P, at = _take(params, at, 7 * n)
    weights, at = _take(params, at, 6 * n)
    lo, at = _take(params, at, n)
    hi, at = _take(params, at, n)
    gravity, at = _take(params, at, int(2))  # noqa: UP018, RUF046
    friction, at = _take(params, at, n)
    settings, at = _take(params, at, int(5))  # noqa: UP018, RUF046
    target, at = _take(params, at, int(2))  # noqa: UP018, RUF046
    if at > params.shape[0]:
        raise ValueError("mpc law: params shorter than law_sizes")
    return P.reshape((n, 7)), weights.reshape((6, n)), lo, hi, gravity, friction, settings, target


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
    at = int(_SLOTS)
    q0, at = _take(work, at, n)
    dq0, at = _take(work, at, n)
    Qr, at = _take(work, at, (N + 1) * n)
    DQr, at = _take(work, at, (N + 1) * n)
    Tr, at = _take(work, at, N * n)
    U, at = _take(work, at, N * n)
    Q, at = _take(work, at, (N + 1) * n)
    DQ, at = _take(work, at, (N + 1) * n)
    tip, at = _take(work, at, int(2))  # noqa: UP018, RUF046
    jac, at = _take(work, at, 2 * n)
    zero, at = _take(work, at, n)
    zero2, at = _take(work, at, int(2))  # noqa: UP018, RUF046
    solver_work, at = _take(work, at, int(params[5]))
    solver_iwork, at = _take(work, at, int(params[6]))
    if at > work.shape[0]:
        raise ValueError("mpc law: work shorter than law_sizes")
    return (
        q0, dq0, Qr.reshape((N + 1, n)), DQr.reshape((N + 1, n)), Tr.reshape((N, n)),
        U.reshape((N, n)), Q.reshape((N + 1, n)), DQ.reshape((N + 1, n)), tip,
        jac.reshape((2, n)), zero, zero2, solver_work, solver_iwork.view(np.int64),
    )  # fmt: skip


@compiled_function
def _window(t, t0, dt, ref, Qr, DQr, Tr):
    """q_r, q̇_r at t + k·dt (k = 0..N) and τ_r (k < N) from the reference table.

    On the table's grid (the loops' own times): its rows, the last one held. Off the
    grid (a caller's own times): linear interpolation between rows.
    """
    N1, n = Qr.shape
    last = ref.shape[0] - 1
    local = t - t0
    k0 = math.floor(local / dt + 0.5)
    aligned = k0 >= 0 and abs(k0 * dt - local) <= 1e-9 * max(1.0, abs(local))
    for k in range(N1):
        if aligned:
            row = min(k0 + k, last)
            for i in range(n):
                Qr[k, i] = ref[row, i]
                DQr[k, i] = ref[row, n + i]
                if k < N1 - 1:
                    Tr[k, i] = ref[row, 2 * n + i]
            continue
        s = local / dt + k
        row = 0 if s <= 0.0 else (last if s >= last else math.floor(s))
        w = s - row if 0.0 < s < last else 0.0
        nxt = min(row + 1, last)
        for i in range(n):
            Qr[k, i] = (1.0 - w) * ref[row, i] + w * ref[nxt, i]
            DQr[k, i] = (1.0 - w) * ref[row, n + i] + w * ref[nxt, n + i]
            if k < N1 - 1:
                Tr[k, i] = (1.0 - w) * ref[row, 2 * n + i] + w * ref[nxt, 2 * n + i]


@compiled_function
def mpc_prepare(t, q, dq, params, state, ref, work):
    """Load one step's problem: the measured state, the horizon's references, the warm
    start (into the solution array U, which the solver improves in place)."""
    P, _, _, _, gravity, friction, settings, _ = params_views(params)
    t0, _, warm = state_views(params, state)
    q0, dq0, Qr, DQr, Tr, U, _, _, _, _, zero, zero2, _, _ = work_views(params, work)
    n = q0.shape[0]
    for i in range(n):
        q0[i] = q[i]
        dq0[i] = dq[i]
    if params[2] == 0.0:  # joint_reference
        _window(t, t0[0], settings[2], ref, Qr, DQr, Tr)
    elif params[3] != 0.0:  # tip_target with feed-forward: hold the current pose
        rnea_into(P, q0, zero, zero, gravity, zero2, friction, Tr[0])
        for k in range(1, Tr.shape[0]):
            for i in range(n):
                Tr[k, i] = Tr[0, i]
    U[:, :] = warm


@compiled_function
def mpc_finish(solve_time, params, state, work, tau, chan):
    """Apply and log the solve in ``work``: τ = U[0]; the channels (joint_reference:
    q_ref, error; tip_target: tip_ref, tip_error; then ``solve_time``, iterations,
    cost, converged); mark the solution pending for `mpc_update`."""
    P, _, _, _, _, _, _, target = params_views(params)
    q0, _, Qr, _, _, U, _, _, tip, jac, _, _, _, _ = work_views(params, work)
    n = q0.shape[0]
    for i in range(n):
        tau[i] = U[0, i]
    if params[2] == 0.0:
        for i in range(n):
            chan[i] = Qr[0, i]
            chan[n + i] = Qr[0, i] - q0[i]
        at = 2 * n
    else:
        _tip(P, params[4], q0, tip, jac)
        for c in range(2):
            chan[c] = target[c]
            chan[2 + c] = target[c] - tip[c]
        at = 4
    work[PENDING] = 1.0
    work[SOLVED] = 1.0
    chan[at] = solve_time
    chan[at + 1] = work[ITERATIONS]
    chan[at + 2] = work[COST]
    chan[at + 3] = 1.0 if work[STATUS] == 0.0 else 0.0


@compiled_function
def _solver_arguments(params, state, work):
    """The 20 arguments of the solver (`solve_mpc`), views of the law's arrays."""
    P, weights, lo, hi, gravity, friction, settings, target = params_views(params)
    _, tau_prev, _ = state_views(params, state)
    q0, dq0, Qr, DQr, Tr, U, Q, DQ, _, _, _, _, swork, siwork = work_views(params, work)
    return (
        P, params[4], weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr,
        target, tau_prev, U, Q, DQ, swork, siwork,
    )  # fmt: skip


@compiled_function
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
    _, tau_prev, warm = state_views(params, state)
    U = work_views(params, work)[5]
    N, n = U.shape
    for i in range(n):
        tau_prev[i] = U[0, i]
    for k in range(N):
        src = min(k + 1, N - 1)
        for i in range(n):
            warm[k, i] = U[src, i]
    work[PENDING] = 0.0
