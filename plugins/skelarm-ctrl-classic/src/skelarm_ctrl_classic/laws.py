"""The compiled laws of the joint trackers (the `skelarm.compiled` protocol).

One law per tracker, each ``law(t, P, q, dq, params, state, ref, work, tau, chan)``:

* ``params`` = [Kp (n), Kd (n), gravity (2), friction (n)];
* ``ref`` = the reference table [t, q_r, q̇_r, q̈_r] (`skelarm.compiled.joint_reference_table`);
* ``work`` = `work_size` (13n + 3) values: the sample, the errors, the command, a zero
  tip force, RNEA's scratch (7n) and the reference cursor (the row found last step,
  `skelarm.compiled.sample_joint_reference_from`), so a call allocates nothing;
* ``chan`` = [q_r (n), e = q_r − q (n)], the ``q_ref`` and ``error`` channels.

The trackers have no internal state: their update is `skelarm.compiled.no_update`.
The Python `control` of each tracker calls these same functions.
"""

from __future__ import annotations

from skelarm.compiled import compiled_function, sample_joint_reference_from
from skelarm.kernels import rnea_work_into

__all__ = [
    "WORK_PER_JOINT",
    "computed_torque_law",
    "inverse_dynamics_pd_law",
    "joint_pd_law",
    "work_size",
]

WORK_PER_JOINT = 13
"""``work`` holds 13 values per joint plus 3 (the zero tip force, the cursor)."""


def work_size(n: int) -> int:
    """Length of a tracker law's ``work`` for ``n`` joints."""
    return WORK_PER_JOINT * n + 3


@compiled_function
def _errors(t, q, dq, ref, work, chan):
    """Sample the reference into work[0:3n], the errors into work[3n:5n]; log q_r and e."""
    n = q.shape[0]
    q_r = work[0:n]
    dq_r = work[n : 2 * n]
    ddq_r = work[2 * n : 3 * n]
    sample_joint_reference_from(ref, t, work[13 * n + 2 : 13 * n + 3], q_r, dq_r, ddq_r)
    for i in range(n):
        e = q_r[i] - q[i]
        work[3 * n + i] = e
        work[4 * n + i] = dq_r[i] - dq[i]
        chan[i] = q_r[i]
        chan[n + i] = e


@compiled_function
def joint_pd_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = Kp e + Kd ė."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    for i in range(n):
        tau[i] = params[i] * work[3 * n + i] + params[n + i] * work[4 * n + i]


@compiled_function
def inverse_dynamics_pd_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė, ID by RNEA with the plant's gravity and friction."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    zero = work[6 * n : 6 * n + 2]
    zero[:] = 0.0
    rnea_work_into(
        P,
        work[0:n],
        work[n : 2 * n],
        work[2 * n : 3 * n],
        params[2 * n : 2 * n + 2],
        zero,
        params[2 * n + 2 : 3 * n + 2],
        work[6 * n + 2 : 13 * n + 2],
        tau,
    )
    for i in range(n):
        tau[i] = tau[i] + params[i] * work[3 * n + i] + params[n + i] * work[4 * n + i]


@compiled_function
def computed_torque_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = rnea(q, q̇, q̈_r + Kd ė + Kp e) = M(q)(q̈_r + Kd ė + Kp e) + h(q, q̇)."""
    n = q.shape[0]
    _errors(t, q, dq, ref, work, chan)
    command = work[5 * n : 6 * n]
    for i in range(n):
        command[i] = work[2 * n + i] + params[n + i] * work[4 * n + i] + params[i] * work[3 * n + i]
    zero = work[6 * n : 6 * n + 2]
    zero[:] = 0.0
    rnea_work_into(
        P,
        q,
        dq,
        command,
        params[2 * n : 2 * n + 2],
        zero,
        params[2 * n + 2 : 3 * n + 2],
        work[6 * n + 2 : 13 * n + 2],
        tau,
    )
