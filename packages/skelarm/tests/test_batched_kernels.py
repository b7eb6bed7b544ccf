"""The structure-of-arrays kernels give, arm by arm, the single-arm kernels' results bit for bit."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skelarm import batched, kernels
from skelarm.kinematics import tip_position
from skelarm.model import ArmModel


def _arms(rng: np.random.Generator, n: int, count: int) -> list[ArmModel]:
    arms = []
    for _ in range(count):
        lengths = rng.uniform(0.3, 1.2, n)
        arms.append(
            ArmModel.from_links(
                lengths,
                rng.uniform(0.2, 2.0, n),
                rng.uniform(0.01, 0.2, n),
                com=np.stack([lengths * rng.uniform(0.2, 0.8, n), rng.uniform(-0.05, 0.05, n)], 1),
                base_length=float(rng.uniform(0.0, 0.3)),
            )
        )
    return arms


def _soa(rows: list[np.ndarray]) -> np.ndarray:
    """Per-arm arrays (…) stacked with the arm axis last."""
    return np.ascontiguousarray(np.moveaxis(np.stack(rows), 0, -1))


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_every_kernel_matches_the_single_arm_kernel_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    count = 7
    arms = _arms(rng, n, count)
    P = _soa([arm.packed for arm in arms])
    q = rng.uniform(-2.5, 2.5, (count, n))
    dq = rng.normal(0.0, 2.0, (count, n))
    ddq = rng.normal(0.0, 5.0, (count, n))
    tau = rng.normal(0.0, 3.0, (count, n))
    g = rng.normal(0.0, 5.0, (count, 2))
    f = rng.normal(0.0, 1.0, (count, 2))
    mu = rng.uniform(0.0, 0.5, (count, n))
    dt = rng.uniform(0.0005, 0.01, count)
    enforce = rng.integers(0, 2, count).astype(bool)
    work = batched.workspace(n, count)
    c, s = np.empty((n, count)), np.empty((n, count))
    batched.link_angles_soa(_soa(q), c, s)

    out = np.empty((n, count))
    batched.rnea_soa(P, c, s, _soa(dq), _soa(ddq), _soa(g), _soa(f), _soa(mu), work, out)
    M = np.empty((n, n, count))
    batched.mass_matrix_soa(P, c, s, work, M)
    acc = np.empty((n, count))
    batched.forward_dynamics_soa(
        P, c, s, _soa(dq), _soa(tau), _soa(g), _soa(f), _soa(mu), work, acc
    )
    q_next, dq_next = np.empty((n, count)), np.empty((n, count))
    batched.step_soa(
        P,
        _soa(q),
        c,
        s,
        _soa(dq),
        _soa(tau),
        dt,
        _soa(g),
        _soa(f),
        _soa(mu),
        enforce,
        work,
        q_next,
        dq_next,
    )
    tip = np.empty((2, count))
    batched.tip_soa(P, np.array([arm.base_length for arm in arms]), c, s, tip)

    for a, arm in enumerate(arms):
        one = np.empty(n)
        kernels.rnea_into(arm.packed, q[a], dq[a], ddq[a], g[a], f[a], mu[a], one)
        np.testing.assert_array_equal(out[:, a], one)
        scratch = np.full(7 * n, np.nan)  # whatever the caller's scratch holds
        kernels.rnea_work_into(arm.packed, q[a], dq[a], ddq[a], g[a], f[a], mu[a], scratch, one)
        np.testing.assert_array_equal(out[:, a], one)
        mass = np.empty((n, n))
        kernels.mass_matrix_into(arm.packed, q[a], mass)
        np.testing.assert_array_equal(M[:, :, a], mass)
        kernels.forward_dynamics_into(arm.packed, q[a], dq[a], tau[a], g[a], f[a], mu[a], one)
        np.testing.assert_array_equal(acc[:, a], one)
        q1, dq1 = np.empty(n), np.empty(n)
        kernels.step_into(
            arm.packed, q[a], dq[a], tau[a], dt[a], g[a], f[a], mu[a], enforce[a], q1, dq1
        )
        np.testing.assert_array_equal(q_next[:, a], q1)
        np.testing.assert_array_equal(dq_next[:, a], dq1)
        np.testing.assert_array_equal(tip[:, a], tip_position(arm, q[a]))


def test_a_singular_arm_gives_nan_and_leaves_the_others_alone() -> None:
    good, bad = _arms(np.random.default_rng(0), 2, 2)
    bad = ArmModel.from_links(bad.lengths, [1.0, 0.0], [0.1, 0.0], com=[[0.5, 0.0], [0.0, 0.0]])
    P = _soa([good.packed, bad.packed])
    q = np.array([[0.3, 0.3], [0.4, 0.4]])
    zeros = np.zeros((2, 2))
    acc = np.empty((2, 2))
    work = batched.workspace(2, 2)
    batched.link_angles_soa(q, work.cos, work.sin)
    batched.forward_dynamics_soa(
        P, work.cos, work.sin, zeros, np.ones((2, 2)), zeros, zeros, zeros, work, acc
    )
    assert np.all(np.isnan(acc[:, 1]))
    one = np.empty(2)
    kernels.forward_dynamics_into(
        good.packed,
        q[:, 0].copy(),
        np.zeros(2),
        np.ones(2),
        np.zeros(2),
        np.zeros(2),
        np.zeros(2),
        one,
    )
    np.testing.assert_array_equal(acc[:, 0], one)


@numba.njit(error_model="numpy")  # as step2's callers must be
def _step2_each(P, q, dq, tau, c, s, dt, g, f, mu, enforce, out):
    """`batched.step2` on every arm a: P (B, 2, 7), states (B, 2), out (B, 4)."""
    for a in range(q.shape[0]):
        p = P[a]
        arm = (
            p[0, 0], p[0, 1], p[0, 2], p[0, 3], p[0, 4], p[0, 5], p[0, 6],
            p[1, 0], p[1, 1], p[1, 2], p[1, 3], p[1, 4], p[1, 5], p[1, 6],
        )  # fmt: skip
        out[a, 0], out[a, 1], out[a, 2], out[a, 3] = batched.step2(
            arm, q[a, 0], q[a, 1], dq[a, 0], dq[a, 1], tau[a, 0], tau[a, 1],
            c[a, 0], s[a, 0], c[a, 1], s[a, 1], dt[a], g[a, 0], g[a, 1], f[a, 0], f[a, 1],
            mu[a, 0], mu[a, 1], enforce[a],
        )  # fmt: skip


def _same_bits(actual: np.ndarray, expected: np.ndarray) -> None:
    """Equal to the bit: the sign of zeros included, NaN where NaN."""
    assert actual.shape == expected.shape
    nan = np.isnan(expected)
    np.testing.assert_array_equal(np.isnan(actual), nan)
    np.testing.assert_array_equal(actual[~nan].view(np.uint64), expected[~nan].view(np.uint64))


def _check_step2(arms: list[ArmModel], q, dq, tau, dt, g, f, mu, enforce) -> None:
    count = len(arms)
    P = np.stack([arm.packed for arm in arms])
    c, s = np.empty((2, count)), np.empty((2, count))
    batched.link_angles_soa(np.ascontiguousarray(q.T), c, s)
    out = np.empty((count, 4))
    _step2_each(P, q, dq, tau, c.T.copy(), s.T.copy(), dt, g, f, mu, enforce, out)
    for a, arm in enumerate(arms):
        q1, dq1 = np.empty(2), np.empty(2)
        kernels.step_into(
            arm.packed, q[a], dq[a], tau[a], dt[a], g[a], f[a], mu[a], enforce[a], q1, dq1
        )
        _same_bits(out[a], np.concatenate([q1, dq1]))


def test_step2_is_the_single_arm_step_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    count = 400
    arms = _arms(rng, 2, count)
    arms = [
        ArmModel.from_links(
            arm.lengths, arm.masses, arm.inertias, com=arm.com, limits=np.array([[-1.0, 1.0]] * 2)
        )
        for arm in arms
    ]
    q = rng.uniform(-1.0, 1.0, (count, 2))
    q[:10] = 0.0  # zero angles and velocities: the signs of zero results
    dq = rng.normal(0.0, 3.0, (count, 2))
    dq[:5] = 0.0
    dq[5:10] = -0.0
    tau = rng.normal(0.0, 10.0, (count, 2))
    g = rng.normal(0.0, 5.0, (count, 2))
    g[:10] = 0.0
    f = rng.normal(0.0, 1.0, (count, 2))
    f[:10] = 0.0
    mu = rng.uniform(0.0, 0.5, (count, 2))
    dt = rng.uniform(0.0005, 0.05, count)  # large steps reach the stops
    enforce = rng.integers(0, 2, count).astype(bool)
    _check_step2(arms, q, dq, tau, dt, g, f, mu, enforce)


def test_step2_gives_nan_for_a_singular_arm() -> None:
    arm = ArmModel.from_links([1.0, 0.8], [1.0, 0.0], [0.1, 0.0], com=[[0.5, 0.0], [0.0, 0.0]])
    zeros = np.zeros((1, 2))
    _check_step2(
        [arm], np.full((1, 2), 0.3), zeros, np.ones((1, 2)), np.array([0.01]), zeros, zeros,
        zeros, np.array([False]),
    )  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0.05, 3.0), min_size=2, max_size=2),
    st.lists(st.floats(0.01, 5.0), min_size=2, max_size=2),
    st.lists(st.floats(-1e3, 1e3), min_size=14, max_size=14),
    st.floats(1e-5, 0.1),
    st.booleans(),
)
def test_step2_matches_the_single_arm_step_for_any_arm_and_state(
    lengths: list[float], masses: list[float], values: list[float], dt: float, enforce: bool
) -> None:
    v = np.array(values)
    arm = ArmModel.from_links(
        lengths,
        masses,
        np.abs(v[12:14]) / 1e3 + 1e-3,
        com=np.stack([np.array(lengths) * 0.5, v[10:12] / 1e4], 1),
    )
    rows = (v[0:2] / 100, v[2:4] / 10, v[4:6], v[6:8] / 100, v[8:10] / 1e3)
    q, dq, tau, g, f = (np.array([r]) for r in rows)
    _check_step2([arm], q, dq, tau, np.array([dt]), g, f, np.full((1, 2), 0.1), np.array([enforce]))
