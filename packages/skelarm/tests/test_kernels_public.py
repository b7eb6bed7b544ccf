"""The public compiled kernels can be called from user numba code and match the wrappers."""

import numba
import numpy as np

from skelarm import ArmModel, forward_dynamics, kernels
from skelarm.dynamics import semi_implicit_euler_step


@numba.njit
def _settle(P, q, dq, steps, dt):
    zero2, mu, tau = np.zeros(2), np.zeros(q.size), np.zeros(q.size)
    q_next, dq_next = np.empty(q.size), np.empty(q.size)
    for _ in range(steps):
        kernels.step_into(P, q, dq, tau, dt, zero2, zero2, mu, True, q_next, dq_next)
        q, q_next = q_next, q
        dq, dq_next = dq_next, dq
    return q, dq


def test_compiled_loop_matches_python_steps():
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0], [0.4, 0]])
    q0, dq0 = np.array([0.3, 1.0]), np.array([0.5, -1.0])
    q_fast, dq_fast = _settle(model.packed, q0.copy(), dq0.copy(), 50, 0.002)
    q, dq = q0, dq0
    for _ in range(50):
        q, dq = semi_implicit_euler_step(model, q, dq, np.zeros(2), 0.002)
    assert np.array_equal(q_fast, q) and np.array_equal(dq_fast, dq)


def test_forward_dynamics_into_matches_wrapper():
    model = ArmModel.from_links([1.0, 0.5, 0.7], [1.0, 2.0, 0.5], [0.1, 0.2, 0.05])
    q, dq, tau = np.array([0.1, 0.2, -0.4]), np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.0, -1.0])
    out = np.empty(3)
    g = np.array([0.0, -9.81])
    kernels.forward_dynamics_into(model.packed, q, dq, tau, g, np.zeros(2), np.zeros(3), out)
    assert np.array_equal(out, forward_dynamics(model, q, dq, tau, gravity=g))
