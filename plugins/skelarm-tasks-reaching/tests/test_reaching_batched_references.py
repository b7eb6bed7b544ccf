"""`build_reaching_references`: many references at once, each bit for bit the single builder's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import attrs
import numpy as np
import pytest

from skelarm import Skeleton
from skelarm.config import load_toml
from skelarm.scenario import scenario_from_config
from skelarm_tasks_reaching.tasks import build_reaching_reference, build_reaching_references

REACH = Path(__file__).resolve().parents[3] / "examples" / "reach.toml"


@pytest.fixture(autouse=True)
def _reaching(skelarm_registry: Any) -> None:
    skelarm_registry("tasks_reaching")


def _reach() -> tuple[object, Skeleton]:
    config = load_toml(REACH)
    del config["controller"]
    scenario = scenario_from_config(config, controlled=False)
    assert scenario.task is not None
    return scenario.task, scenario.skeleton


def test_every_batched_reference_is_the_single_one_bit_for_bit() -> None:
    task, skeleton = _reach()
    other = skeleton.clone()
    other.set_pose(np.radians([20.0, 70.0]))
    requests = []
    for i, target in enumerate([[0.55, 1.21], [0.5, 1.0], [0.9, 0.9], [0.2, 1.3]]):
        aimed = task.with_target(target)  # type: ignore[attr-defined]
        requests.append((aimed, skeleton if i % 2 else other, 0.002))
    requests.append((attrs.evolve(requests[0][0], schedule="cubic"), skeleton, 0.004))
    requests.append((attrs.evolve(requests[1][0], duration=1.0), other, 0.001))
    built = build_reaching_references(requests)
    assert len(built) == len(requests)
    for request, reference in zip(requests, built, strict=True):
        assert reference is not None
        alone = build_reaching_reference(*request)  # type: ignore[arg-type]
        for name in ("times", "value", "rate", "accel"):
            assert np.array_equal(getattr(reference, name), getattr(alone, name)), name


def test_what_it_cannot_batch_is_left_to_the_single_builder() -> None:
    task, skeleton = _reach()
    unreachable = task.with_target([3.0, 3.0])  # type: ignore[attr-defined]
    blended = attrs.evolve(task, params={**task.params, "start_velocity": [0.1, 0.0]})  # type: ignore[attr-defined]
    built = build_reaching_references(
        [(unreachable, skeleton, 0.002), (blended, skeleton, 0.002), (task, skeleton, 0.002)]
    )
    assert built[0] is None and built[1] is None and built[2] is not None
    with pytest.raises(ValueError, match="cannot follow"):
        build_reaching_reference(unreachable, skeleton, 0.002)  # type: ignore[arg-type]
