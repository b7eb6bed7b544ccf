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
