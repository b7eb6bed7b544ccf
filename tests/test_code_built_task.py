"""A `Task` built in code is tracked like one parsed from a ``[task]`` table.

SEED_API.md: ``Task(type, target=None, …)`` is a plain data class, and a scenario built
in code runs with `run_scenario`. A tracking controller (``computed_torque``, ``mpc``…)
asks the task for its joint reference; a `Task` built by its constructor must get the
builder registered for its type (the built-in ``reaching`` one, or one registered with
`register_reference_builder`), not "provides no joint reference to track".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skelarm.scenario import (
    Scenario,
    Task,
    build_controller,
    load_scenario,
    register_reference_builder,
    register_task_type,
    run_scenario,
)
from skelarm.testing import RegistryFactory

REACH = Path(__file__).resolve().parents[1] / "examples" / "reach.toml"
GAINS = {"kp": 200.0, "kd": 30.0}


@pytest.fixture
def builtins(skelarm_registry: RegistryFactory) -> None:
    skelarm_registry("tasks_reaching", "ctrl_classic")


def _run(task: Task) -> np.ndarray:
    skeleton = load_scenario(REACH).skeleton
    controller = build_controller(
        {"type": "computed_torque", **GAINS}, skeleton=skeleton, task=task
    )
    log = run_scenario(Scenario(skeleton=skeleton, task=task, controller=controller))
    return np.asarray(log["tip"])


def test_a_reaching_task_built_in_code_is_tracked_like_a_parsed_one(builtins: None) -> None:
    built = Task("reaching", target=[0.55, 1.21], tolerance=0.02, duration=0.5)
    parsed = Task.from_dict(
        {"type": "reaching", "target": {"pos": [0.55, 1.21], "tolerance": 0.02}, "duration": 0.5}
    )
    tip = _run(built)
    np.testing.assert_array_equal(tip, _run(parsed))
    assert np.linalg.norm(tip[-1] - [0.55, 1.21]) < 0.02


class _Hold:
    """A joint reference holding one pose."""

    def __init__(self, q: np.ndarray, duration: float) -> None:
        self.q, self._duration = q, duration

    def duration(self) -> float:
        return self._duration

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zero = np.zeros_like(self.q)
        return self.q, zero, zero


def test_a_custom_task_type_built_in_code_uses_its_registered_builder(builtins: None) -> None:
    calls = []

    def hold(skeleton: object, task: Task) -> _Hold:
        calls.append((skeleton, task))
        return _Hold(np.radians(task.params["q_deg"]), task.duration)

    register_task_type("hold_pose")
    register_reference_builder("hold_pose", hold)
    skeleton = load_scenario(REACH).skeleton
    task = Task("hold_pose", duration=1.0, params={"q_deg": [30.0, 60.0]})
    controller = build_controller(
        {"type": "computed_torque", **GAINS}, skeleton=skeleton, task=task
    )
    log = run_scenario(Scenario(skeleton=skeleton, task=task, controller=controller))
    assert len(calls) == 1 and calls[0][1] is task
    np.testing.assert_allclose(np.degrees(log["q"][-1]), [30.0, 60.0], atol=0.5)


def test_a_task_type_without_a_builder_still_says_so(builtins: None) -> None:
    register_task_type("no_reference")
    task = Task("no_reference")
    with pytest.raises(ValueError, match="provides no joint reference to track"):
        build_controller("computed_torque", skeleton=load_scenario(REACH).skeleton, task=task)


@pytest.mark.parametrize("target", [[1.0, 2.0, 3.0], [1.0], "ab", [[1.0, 2.0], [3.0]]])
def test_a_target_that_is_not_two_numbers_is_a_value_error_naming_the_target(
    target: object,
) -> None:
    with pytest.raises(ValueError, match=r"\[task\]\.target must be two numbers \[x, y\]"):
        Task("reaching", target=target)  # type: ignore[arg-type]


def test_a_target_is_a_float64_array_of_shape_2() -> None:
    target = Task("reaching", target=(1, 2)).target
    assert target is not None and target.dtype == np.float64 and target.shape == (2,)
    assert target.tolist() == [1.0, 2.0]
