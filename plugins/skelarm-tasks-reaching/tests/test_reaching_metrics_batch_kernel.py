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
