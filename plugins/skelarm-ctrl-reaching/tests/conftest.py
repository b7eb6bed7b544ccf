"""Shared fixtures: a two-link arm like the seed example's, and a reaching task."""

from __future__ import annotations

import numpy as np
import pytest

from skelarm import ArmModel, Skeleton, Task

TARGET = (0.55, 1.21)


@pytest.fixture
def arm() -> Skeleton:
    """The seed example's two-link arm (examples/reach.toml) at rest at q = (34.4°, 57.3°)."""
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0.0], [0.4, 0.0]])
    return Skeleton(model, q=np.deg2rad([34.4, 57.3]))


@pytest.fixture
def reach_task() -> Task:
    """A 2 s reach to (0.55, 1.21) m with a 2 cm tolerance."""
    return Task(type="reaching", target=TARGET, tolerance=0.02, duration=2.0)
