"""The compiled pieces of the batched reach metrics against numpy's own arithmetic."""

from __future__ import annotations

import numpy as np
import pytest

from skelarm_tasks_reaching.metrics import pairwise_sum


@pytest.mark.parametrize("count", [0, 1, 5, 7, 8, 9, 100, 128, 129, 1000, 1001, 4097, 20000])
def test_pairwise_sum_is_numpys_sum_bit_for_bit(count: int) -> None:
    rng = np.random.default_rng(count)
    for _ in range(20):
        x = rng.uniform(0.0, 1e-3, count + 3) * rng.uniform(0.5, 2.0, count + 3)
        got = pairwise_sum(x, 3, count)
        assert got == np.sum(x[3:]), count
        assert str(got) == str(np.sum(x[3:]))  # the sign of a zero too


def test_reach_pass_decides_within_and_the_peak_as_np_hypot_does_near_ties() -> None:
    """Frames a few ulps either side of the tolerance, and speeds that tie or nearly
    tie the peak: the pass (which takes hypot only where a square cannot decide) gives
    np.hypot's answers, frame by frame."""
    from skelarm import ArmModel, jacobian
    from skelarm_tasks_reaching import metrics

    rng = np.random.default_rng(5)
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05])
    K, A, tol = 400, 40, 0.02
    target = rng.uniform(0.4, 1.2, (2, A))
    angle = rng.uniform(0.0, 2 * np.pi, (K, A))
    # Distances to the target: tol nudged by a few ulps, with some frames far either side.
    distance = tol + rng.integers(-4, 5, (K, A)) * np.spacing(tol)
    distance[::9] *= rng.uniform(0.2, 3.0, distance[::9].shape)
    tip = np.empty((K, 2, A))
    tip[:, 0] = target[0] + distance * np.cos(angle)
    tip[:, 1] = target[1] + distance * np.sin(angle)
    q = rng.uniform(-1.0, 1.0, (K, 2, A))
    dq = rng.normal(size=(K, 2, A))
    dq[K // 2 :] = dq[: K - K // 2]  # repeated frames: speeds that tie the first peak
    dq[K // 3] *= 1.0 + 1e-15  # and one that beats it by a rounding
    lengths = np.ascontiguousarray(np.stack([model.lengths] * A, axis=-1))
    tolerance = np.full(A, tol)
    tolerance[::5] = np.nan
    out = np.empty((7, A))
    metrics.over_runs(
        metrics._reach_pass, (tip, q, dq, lengths, np.ascontiguousarray(target), tolerance, out), A
    )
    for a in range(A):
        error = np.hypot(*(tip[:, :, a] - target[:, a]).T)
        within = error <= tolerance[a]
        outside = np.flatnonzero(~within)
        velocity = np.einsum("kij,kj->ki", jacobian(model, q[:, :, a]), dq[:, :, a])
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        assert out[0, a] == error[-1]
        assert out[1, a] == float(within[-1])
        assert out[2, a] == (outside[-1] if outside.size else -1)
        assert out[3, a] == speed.max() and out[4, a] == np.argmax(speed)


def test_reach_pass_peak_with_the_speed_bound_is_np_argmax_of_the_jacobian_speeds() -> None:
    """The pass takes ṗ = J q̇ only at frames whose bound reaches the speed at the frame
    of the largest bound: on bell-shaped reaches (most frames skipped), a plateau of
    equal peak speeds after a frame with a larger bound but a smaller speed, joint rates
    that cancel (a large elbow rate against the shoulder's), runs at rest, a tiny run,
    NaN and infinite frames and a negative link length, the peak speed and its first
    frame are np.hypot/np.argmax of `jacobian`'s speeds."""
    from skelarm import ArmModel, jacobian
    from skelarm_tasks_reaching import metrics

    rng = np.random.default_rng(11)
    K, A = 600, 48
    t = np.linspace(0.0, 1.0, K)
    bell = (30.0 * t**2 - 60.0 * t**3 + 30.0 * t**4)[:, None]  # minimum-jerk speed shape
    dq = np.empty((K, 2, A))
    dq[:, 0] = bell * rng.uniform(-3.0, 3.0, A)
    dq[:, 1] = bell * rng.uniform(-3.0, 3.0, A)
    q = np.cumsum(dq, axis=0) * (t[1] - t[0]) + rng.uniform(-1.0, 1.0, (1, 2, A))
    # Run 1: a plateau of identical frames (equal speeds) after a frame whose bound is
    # larger (the arm folded, the joints opposed) but whose speed is smaller.
    q[:, :, 1] = [0.3, 0.9]
    dq[:, :, 1] = [0.5, 0.2]
    dq[100, :, 1] = [2.0, -2.0]
    q[100, :, 1] = [0.3, np.pi]
    dq[:, :, 2] = 0.0  # at rest: every speed 0, the peak is frame 0
    dq[:, :, 3] *= 1e-160  # below the bound's range: no floor
    dq[200:210, 0, 4] = np.nan  # a NaN bound is never skipped
    q[300:305, 1, 5] = np.inf
    dq[:, 1, 7] = -dq[:, 0, 7] * (1.0 + 1e-12 * rng.normal(size=K))  # ω of link 2 ≈ 0
    dq[:, :, 7] *= 1e6
    lengths = np.ascontiguousarray(np.tile([[0.9], [0.7]], (1, A)))
    lengths[1, 6] = -0.7
    tip = np.zeros((K, 2, A))
    target = np.ascontiguousarray(rng.uniform(0.4, 1.2, (2, A)))
    out = np.empty((7, A))
    metrics.over_runs(metrics._reach_pass, (tip, q, dq, lengths, target, np.full(A, 0.01), out), A)
    for a in range(A):
        model = ArmModel.from_links(lengths[:, a], [1.0, 0.8], [0.1, 0.05])
        with np.errstate(invalid="ignore"):  # the infinite angles
            velocity = np.einsum("kij,kj->ki", jacobian(model, q[:, :, a]), dq[:, :, a])
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        finite = np.where(np.isnan(speed), -np.inf, speed)  # the pass: a NaN never peaks
        assert out[3, a] == finite.max(), a
        assert out[4, a] == np.argmax(finite), a


@pytest.mark.parametrize("joints", [2, 3])
def test_reach_pass_of_2_and_3_joint_reaches_is_numpys_arithmetic(joints: int) -> None:
    """Every number of the compiled pass (its speed bound and tip velocity inlined into
    it) on reaches of 2- and 3-joint arms, over more runs than a gather block: the
    final error, within, the last frame outside, the peak speed and its frame, the
    path length and the chord, each what numpy computes from the frames."""
    from skelarm import ArmModel, jacobian
    from skelarm_tasks_reaching import metrics

    rng = np.random.default_rng(joints)
    K, A = 150, 2 * metrics.GATHER + 3
    t = np.linspace(0.0, 1.0, K)
    bell = (30.0 * t**2 - 60.0 * t**3 + 30.0 * t**4)[:, None, None]
    dq = bell * rng.uniform(-2.0, 2.0, (1, joints, A))
    q = np.cumsum(dq, axis=0) * (t[1] - t[0]) + rng.uniform(-1.0, 1.0, (1, joints, A))
    lengths = np.ascontiguousarray(rng.uniform(0.3, 1.0, (joints, A)))
    angles = np.cumsum(q, axis=1)
    tip = np.stack(
        [np.sum(lengths * np.cos(angles), axis=1), np.sum(lengths * np.sin(angles), axis=1)],
        axis=1,
    )
    target = np.ascontiguousarray(tip[-1] + rng.normal(0.0, 0.01, (2, A)))
    tolerance = np.full(A, 0.01)
    tolerance[::4] = np.nan
    out = np.empty((7, A))
    metrics.over_runs(metrics._reach_pass, (tip, q, dq, lengths, target, tolerance, out), A)
    for a in range(A):
        model = ArmModel.from_links(lengths[:, a], [1.0] * joints, [0.1] * joints)
        error = np.hypot(*(tip[:, :, a] - target[:, a]).T)
        outside = np.flatnonzero(~(error <= tolerance[a]))
        velocity = np.einsum("kij,kj->ki", jacobian(model, q[:, :, a]), dq[:, :, a])
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        steps = np.hypot(*np.diff(tip[:, :, a], axis=0).T)
        assert out[0, a] == error[-1] and out[1, a] == float(error[-1] <= tolerance[a])
        assert out[2, a] == (outside[-1] if outside.size else -1)
        assert out[3, a] == speed.max() and out[4, a] == np.argmax(speed), a
        assert out[5, a] == np.sum(steps)
        assert out[6, a] == np.hypot(*(target[:, a] - tip[0, :, a]))
    assert 0.0 < np.mean(out[1]) < 1.0  # some runs end within the tolerance, some not
