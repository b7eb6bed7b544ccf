"""The compiled laws of the joint trackers (the `skelarm.compiled` protocol).

One law per tracker, each ``law(t, P, q, dq, params, state, ref, work, tau, chan)``:

* ``params`` = [Kp (n), Kd (n), gravity (2), friction (n)];
* ``ref`` = the reference table [t, q_r, q̇_r, q̈_r] (`skelarm.compiled.joint_reference_table`);
* ``work`` = `work_size` (15n + 1) values, laid out as:

  ===============  ======================================================================
  offset           holds
  ===============  ======================================================================
  0, n, 2n         the sample q_r, q̇_r, q̈_r at t
  3n               the reference cursor (`skelarm.compiled.sample_joint_reference_into`)
  3n + 1, 4n + 1   the errors e = q_r − q, ė = q̇_r − q̇
  5n + 1           the computed-torque command q̈_r + Kd ė + Kp e
  6n + 1           RNEA's scratch (7n, `skelarm.kernels.rnea_at`)
  13n + 1, 14n + 1 cos and sin of the link angles (computed torque, single run)
  ===============  ======================================================================

  so a call allocates nothing;
* ``chan`` = [q_r (n), e = q_r − q (n)], the ``q_ref`` and ``error`` channels.

The laws are written flat: scalar loops over index offsets into these arrays, never a
slice, and their helpers (the sampler, RNEA, `_errors`) are inlined into them
(`skelarm.compiled.inline_function`). A batched study calls a law once per arm and
step, and every view made and every array passed to a helper costs more than the few
multiplications of a two-link law (reference counting: runtime calls, each way). The
floating-point operations are those of the textbook forms, in the same order, so every
tracker gives the torques it always gave, bit for bit.

The trackers have no internal state: their update is `skelarm.compiled.no_update`.
The Python `control` of each tracker, the compiled single run and the batched loop
all call these same functions: the first two call the law as a compiled function,
the batched loop calls its ``_arms`` form (`skelarm.compiled.CompiledLaw.arms`), the
law over a block of arms, into which the law itself is inlined (each law is an
`inline_function`, compiled alone too): a call per arm and step of a law taking ten
arrays costs as much as the two-link law's own arithmetic. Computed torque is split
for it: `_computed_torque` is the law at given cosines and sines of the link angles,
which the single-run law computes (`_link_angles`, as RNEA would) and the block form
takes from the batched loop's plant (the same values: its torques are the same bits).
"""

from __future__ import annotations

import math

from skelarm import compiled
from skelarm.compiled import compiled_function, inline_function, sample_joint_reference_into
from skelarm.kernels import rnea_at, rnea_cs_at

__all__ = [
    "WORK_PER_JOINT",
    "computed_torque_arms",
    "computed_torque_law",
    "inverse_dynamics_pd_arms",
    "inverse_dynamics_pd_law",
    "joint_pd_arms",
    "joint_pd_law",
    "work_size",
]

WORK_PER_JOINT = 15
"""``work`` holds 15 values per joint plus 1 (the reference cursor)."""


def work_size(n: int) -> int:
    """Length of a tracker law's ``work`` for ``n`` joints."""
    return WORK_PER_JOINT * n + 1


@inline_function
def _errors(t, q, dq, ref, work, chan):
    """Sample the reference into work[0:3n] (cursor at 3n), the errors into
    work[3n + 1 : 5n + 1]; log q_r and e."""
    n = q.shape[0]
    sample_joint_reference_into(ref, t, work, 0)
    at = 3 * n + 1
    for i in range(n):
        e = work[i] - q[i]
        work[at + i] = e
        work[at + n + i] = work[n + i] - dq[i]
        chan[i] = work[i]
        chan[n + i] = e


@inline_function
def joint_pd_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = Kp e + Kd ė."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    at = 3 * n + 1
    for i in range(n):
        tau[i] = params[i] * work[at + i] + params[n + i] * work[at + n + i]


@inline_function
def inverse_dynamics_pd_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė, ID by RNEA with the plant's gravity and friction."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    g = 2 * n
    rnea_at(
        P,
        work,
        0,
        work,
        n,
        work,
        2 * n,
        params[g],
        params[g + 1],
        0.0,
        0.0,
        params,
        g + 2,
        work,
        6 * n + 1,
        tau,
    )
    at = 3 * n + 1
    for i in range(n):
        tau[i] = tau[i] + params[i] * work[at + i] + params[n + i] * work[at + n + i]


@inline_function
def computed_torque_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = rnea(q, q̇, q̈_r + Kd ė + Kp e) = M(q)(q̈_r + Kd ė + Kp e) + h(q, q̇)."""
    n = q.shape[0]
    at = 13 * n + 1
    _link_angles(q, work, at)
    _computed_torque(t, P, work, at, q, dq, params, ref, work, tau, chan)


@inline_function
def _link_angles(q, out, at):
    """cos and sin of the absolute link angles q1 + … + qi into out[at + i], out[at + n + i]
    (summed and evaluated as RNEA does: `skelarm.kernels.rnea_cs_at` on them is
    `skelarm.kernels.rnea_at` on q)."""
    n = q.shape[0]
    theta = 0.0
    for i in range(n):
        theta += q[i]
        out[at + i] = math.cos(theta)
        out[at + n + i] = math.sin(theta)


@inline_function
def _computed_torque(t, P, cs, ic, q, dq, params, ref, work, tau, chan):
    """`computed_torque_law` at the state whose link angles have the cosines cs[ic + i]
    and sines cs[ic + n + i]: the single run computes them (`_link_angles`), the
    batched loop passes the ones its plant computes (the same values)."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    at = 3 * n + 1
    command = 5 * n + 1
    for i in range(n):
        work[command + i] = (
            work[2 * n + i] + params[n + i] * work[at + n + i] + params[i] * work[at + i]
        )
    g = 2 * n
    rnea_cs_at(
        P,
        cs,
        ic,
        dq,
        0,
        work,
        command,
        params[g],
        params[g + 1],
        0.0,
        0.0,
        params,
        g + 2,
        work,
        6 * n + 1,
        tau,
    )


# The laws over a block of arms (`skelarm.compiled.CompiledLaw.arms`), each law inlined:
# the block's state, link angles, torques and channels have the arms innermost (rows
# of length W), the law sees one arm's column of each (a strided view). The views are
# of borrowed arrays (`skelarm.compiled.borrowed`): a view of an owned one costs a
# reference count each way, per view, arm and step (the caller owns them all).
@inline_function
def _borrow(dt, P, cs, x, params, state, ref, work, tau, chan):
    b = compiled.borrowed
    return (b(dt), b(P), b(cs), b(x), b(params), b(state), b(ref), b(work), b(tau), b(chan))


@inline_function
def _two_joints(P, cs, x, ref, tau, chan):
    """Whether a block's arrays are a two-joint tracker's. Tested as a branch around
    the loop over the arms: inside it the compiler knows every array length the law
    reads, so it unrolls the law's loops over the joints (the same code, unrolled)."""
    return (
        P.shape[0] == 2
        and cs.shape[0] == 4
        and x.shape[0] == 4
        and ref.shape[2] == 7
        and tau.shape[0] == 2
        and chan.shape[0] == 4
    )


@inline_function
def _joint_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count):
    n = tau.shape[0]
    for a in range(count):
        i = a0 + a
        joint_pd_law(
            k * dt[i], P[:, :, a], x[:n, a], x[n:, a], params[i], state[i], ref[i], work[i],
            tau[:, a], chan[:, a],
        )  # fmt: skip


@compiled_function
def joint_pd_arms(k, dt, P, cs, x, params, state, ref, work, tau, chan, a0, count):
    """`joint_pd_law` for arms a0 … a0 + count − 1 (block columns 0 … count − 1) at k·dt."""
    dt, P, cs, x, params, state, ref, work, tau, chan = _borrow(
        dt, P, cs, x, params, state, ref, work, tau, chan
    )
    if _two_joints(P, cs, x, ref, tau, chan):
        _joint_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count)
    else:
        _joint_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count)


@inline_function
def _inverse_dynamics_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count):
    n = tau.shape[0]
    for a in range(count):
        i = a0 + a
        inverse_dynamics_pd_law(
            k * dt[i], P[:, :, a], x[:n, a], x[n:, a], params[i], state[i], ref[i], work[i],
            tau[:, a], chan[:, a],
        )  # fmt: skip


@compiled_function
def inverse_dynamics_pd_arms(k, dt, P, cs, x, params, state, ref, work, tau, chan, a0, count):
    """`inverse_dynamics_pd_law` for arms a0 … a0 + count − 1 (block columns 0 … count − 1)."""
    dt, P, cs, x, params, state, ref, work, tau, chan = _borrow(
        dt, P, cs, x, params, state, ref, work, tau, chan
    )
    if _two_joints(P, cs, x, ref, tau, chan):
        _inverse_dynamics_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count)
    else:
        _inverse_dynamics_pd_columns(k, dt, P, x, params, state, ref, work, tau, chan, a0, count)


@inline_function
def _computed_torque_columns(k, dt, P, cs, x, params, ref, work, tau, chan, a0, count):
    n = tau.shape[0]
    for a in range(count):
        i = a0 + a
        _computed_torque(
            k * dt[i], P[:, :, a], cs[:, a], 0, x[:n, a], x[n:, a], params[i], ref[i],
            work[i], tau[:, a], chan[:, a],
        )  # fmt: skip


@compiled_function
def computed_torque_arms(k, dt, P, cs, x, params, state, ref, work, tau, chan, a0, count):
    """`computed_torque_law` for arms a0 … a0 + count − 1 (block columns 0 … count − 1),
    on the link angles' cosines and sines ``cs`` the block loop computed for its plant."""
    dt, P, cs, x, params, state, ref, work, tau, chan = _borrow(
        dt, P, cs, x, params, state, ref, work, tau, chan
    )
    if _two_joints(P, cs, x, ref, tau, chan):
        _computed_torque_columns(k, dt, P, cs, x, params, ref, work, tau, chan, a0, count)
    else:
        _computed_torque_columns(k, dt, P, cs, x, params, ref, work, tau, chan, a0, count)
