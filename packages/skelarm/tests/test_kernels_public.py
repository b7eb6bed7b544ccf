"""The public compiled kernels can be called from user numba code and match the wrappers."""

import math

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


def test_rnea_at_is_rnea_work_into_at_offsets_bit_for_bit():
    # Every input read at its offset into one flat array (as a law keeps them in its
    # work and params), gravity and tip force as scalars: the same torques, bit for bit.
    rng = np.random.default_rng(5)
    model = ArmModel.from_links([1.0, 0.5, 0.7], [1.0, 2.0, 0.5], [0.1, 0.2, 0.05])
    n = 3
    for _ in range(20):
        q, dq, ddq, mu = (rng.normal(size=n) for _ in range(4))
        g, f_tip = rng.normal(size=2), rng.normal(size=2)
        expected = np.empty(n)
        kernels.rnea_work_into(model.packed, q, dq, ddq, g, f_tip, mu, np.empty(7 * n), expected)
        flat = np.concatenate([[9.0], q, [9.0], dq, ddq, mu, np.full(7 * n + 2, 9.0)])
        iq, idq, iddq, imu, iw = 1, 2 + n, 2 + 2 * n, 2 + 3 * n, 3 + 4 * n
        got = np.empty(n)
        kernels.rnea_at(
            model.packed, flat, iq, flat, idq, flat, iddq, g[0], g[1], f_tip[0], f_tip[1],
            flat, imu, flat, iw, got,
        )  # fmt: skip
        assert np.array_equal(got, expected)
        assert np.array_equal(flat[: 4 * n + 2], np.concatenate([[9.0], q, [9.0], dq, ddq, mu]))
        assert flat[iw - 1] == 9.0 and flat[iw + 7 * n] == 9.0  # scratch stays in its place


def test_rnea_cs_at_on_the_link_angles_is_rnea_at_bit_for_bit():
    # The cosines and sines of the absolute link angles, summed as RNEA sums them, at an
    # offset into one flat array: the torques rnea_at computes from q, bit for bit.
    rng = np.random.default_rng(6)
    model = ArmModel.from_links([1.0, 0.5, 0.7], [1.0, 2.0, 0.5], [0.1, 0.2, 0.05])
    n = 3
    for _ in range(20):
        q, dq, ddq, mu = (rng.normal(size=n) for _ in range(4))
        g, f_tip = rng.normal(size=2), rng.normal(size=2)
        expected = np.empty(n)
        kernels.rnea_at(
            model.packed, q, 0, dq, 0, ddq, 0, g[0], g[1], f_tip[0], f_tip[1], mu, 0,
            np.empty(7 * n), 0, expected,
        )  # fmt: skip
        theta = np.cumsum(q)  # 0.0 + q1, then + q2, …: the same sums in the same order
        cs = np.concatenate([[9.0], [math.cos(v) for v in theta], [math.sin(v) for v in theta]])
        got = np.empty(n)
        kernels.rnea_cs_at(
            model.packed, cs, 1, dq, 0, ddq, 0, g[0], g[1], f_tip[0], f_tip[1], mu, 0,
            np.empty(7 * n), 0, got,
        )  # fmt: skip
        assert np.array_equal(got, expected)
