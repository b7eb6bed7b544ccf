"""The structure-of-arrays kernels give, arm by arm, the single-arm kernels' results bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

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
