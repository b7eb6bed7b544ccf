"""The reaching and multi_target_reaching task types: validation, targets, overlay, metrics."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from skelarm import ConfigError, Registry, StateLog, scenario_from_config
from skelarm.task import Task
from skelarm_tasks_reaching import plugin
from skelarm_tasks_reaching.metrics import reach_metrics

ARM: dict[str, Any] = {
    "skeleton": {
        "link": [
            {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0]},
            {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.0]},
        ]
    },
    "initial": {"q": [34.4, 57.3]},
}
TARGETS = [{"pos": [0.55, 1.21], "tolerance": 0.02, "label": "A"}, [1.3, 0.6], {"pos": [-0.2, 1.4]}]


@pytest.fixture
def registry() -> Registry:
    return Registry.from_plugins(plugin)


def _task_scenario(config: dict[str, Any], **kwargs: Any) -> Any:
    """A scenario without a controller: these tests look at the task only."""
    return scenario_from_config(config, controlled=False, **kwargs)


def with_task(**task: Any) -> dict[str, Any]:
    config = copy.deepcopy(ARM)
    config["task"] = task
    return config


def test_multi_target_task_aims_at_the_active_target(registry: Registry) -> None:
    scenario = _task_scenario(
        with_task(type="multi_target_reaching", targets=TARGETS, active=1), registry=registry
    )
    assert scenario.task is not None and scenario.task.target is not None
    np.testing.assert_array_equal(scenario.task.target, [1.3, 0.6])


def test_multi_target_task_defaults_to_the_first_target_with_its_table(registry: Registry) -> None:
    scenario = _task_scenario(
        with_task(type="multi_target_reaching", targets=TARGETS), registry=registry
    )
    assert scenario.task is not None and scenario.task.target is not None
    assert scenario.task.label == "A"
    assert scenario.task.tolerance == 0.02


def test_multi_target_reference_ends_on_the_active_target(registry: Registry) -> None:
    scenario = _task_scenario(
        with_task(type="multi_target_reaching", targets=TARGETS, active=2), registry=registry
    )
    assert scenario.task is not None
    reference = scenario.task.joint_reference(scenario.skeleton, 0.002)
    q_end, _, _ = reference.sample(2.0)
    sk = scenario.skeleton.clone()
    sk.set_state(np.array(q_end), np.zeros(2))
    np.testing.assert_allclose(sk.tip, [-0.2, 1.4], atol=1e-9)


@pytest.mark.parametrize("active", [3, -1])
def test_multi_target_rejects_an_active_index_out_of_range(registry: Registry, active: int) -> None:
    with pytest.raises(ConfigError, match=r"\[task\]\.active is -?\d, out of range for 3 targets"):
        _task_scenario(
            with_task(type="multi_target_reaching", targets=TARGETS, active=active),
            registry=registry,
        )


def test_multi_target_rejects_a_single_target_key(registry: Registry) -> None:
    with pytest.raises(
        ConfigError, match=r"\[task\]\.target is not used by 'multi_target_reaching'"
    ):
        _task_scenario(
            with_task(type="multi_target_reaching", targets=TARGETS, target=[1.0, 1.0]),
            registry=registry,
        )


def test_multi_target_rejects_a_bad_target_naming_its_index(registry: Registry) -> None:
    with pytest.raises(ConfigError, match=r"\[task\.targets\]\[1\]"):
        _task_scenario(
            with_task(type="multi_target_reaching", targets=[[1.0, 1.0], [1.0]]), registry=registry
        )


def test_reaching_requires_a_target(registry: Registry) -> None:
    with pytest.raises(ConfigError, match=r"\[task\]\.target is required"):
        _task_scenario(with_task(type="reaching"), registry=registry)


def test_reaching_rejects_an_unknown_schedule_listing_the_valid_ones(registry: Registry) -> None:
    with pytest.raises(
        ConfigError, match=r"\[task\]\.schedule is 'trapezoid'.*valid: linear, cubic"
    ):
        _task_scenario(
            with_task(type="reaching", target=[1.0, 1.0], schedule="trapezoid"), registry=registry
        )


def test_reaching_rejects_unknown_keys_and_ik_methods(registry: Registry) -> None:
    with pytest.raises(ConfigError) as info:
        _task_scenario(
            with_task(type="reaching", target=[1.0, 1.0], targets=[], ik_method="magic"),
            registry=registry,
        )
    message = str(info.value)
    assert "[task] has unknown key 'targets'" in message
    assert "[task].ik_method is 'magic'" in message


def test_reaching_overlay_has_the_target_ring_and_the_planned_path(registry: Registry) -> None:
    scenario = _task_scenario(
        with_task(type="reaching", target={"pos": [0.55, 1.21], "tolerance": 0.02, "color": "red"}),
        registry=registry,
    )
    assert scenario.task is not None
    overlay = registry.task_type("reaching").overlay(scenario.task, scenario.skeleton)  # type: ignore[misc]
    (marker,) = overlay.targets
    assert (
        marker.pos == (0.55, 1.21)
        and marker.tolerance == 0.02
        and marker.color == "red"
        and marker.active
    )
    (path,) = overlay.paths
    np.testing.assert_allclose(path.points, np.array([scenario.skeleton.tip, [0.55, 1.21]]))
    assert path.style == "dashed"


def test_multi_target_overlay_marks_only_the_active_target(registry: Registry) -> None:
    scenario = _task_scenario(
        with_task(type="multi_target_reaching", targets=TARGETS, active=1), registry=registry
    )
    assert scenario.task is not None
    overlay = registry.task_type("multi_target_reaching").overlay(  # type: ignore[misc]
        scenario.task, scenario.skeleton
    )
    assert [marker.active for marker in overlay.targets] == [False, True, False]
    np.testing.assert_allclose(overlay.paths[0].points[-1], [1.3, 0.6])


# --------------------------------------------------------------------------------------
# Metrics on hand-made logs
# --------------------------------------------------------------------------------------
def tip_log(tip: list[list[float]], dt: float = 0.5) -> StateLog:
    tip_array = np.array(tip, dtype=float)
    time = np.arange(len(tip_array)) * dt
    return StateLog.from_channels({"time": time, "tip": tip_array})


def reach_task(pos: list[float], tolerance: float | None) -> Task:
    return Task(type="reaching", target=pos, tolerance=tolerance)


def test_metrics_of_a_path_that_leaves_the_tolerance_and_comes_back() -> None:
    # From (0, 0) to the target (3, 0): within 0.5 m at t = 1.0, out at 1.5, in for good from 2.0.
    log = tip_log([[0, 0], [2, 0], [2.7, 0], [2, 0], [2.8, 0], [2.9, 0]])
    metrics = reach_metrics(log, reach_task([3.0, 0.0], 0.5))
    assert metrics["final_tip_error"] == pytest.approx(0.1)
    assert metrics["reached"] is True
    assert metrics["time_to_reach"] == 2.0
    # Path 2 + 0.7 + 0.7 + 0.8 + 0.1 = 4.3 m against a straight 3 m.
    assert metrics["path_length"] == pytest.approx(4.3)
    assert metrics["path_length_ratio"] == pytest.approx(4.3 / 3.0)


def test_metrics_of_a_run_that_never_reaches() -> None:
    log = tip_log([[0, 0], [1, 0], [2, 0]])
    metrics = reach_metrics(log, reach_task([3.0, 0.0], 0.5))
    assert metrics["reached"] is False
    assert metrics["time_to_reach"] is None


def test_metrics_peak_tip_speed_without_geometry_uses_the_tip_path() -> None:
    # np.gradient speeds: 2 (one-sided), 1.5, 0.75, 0.5 (one-sided): the peak is at the start.
    log = tip_log([[0, 0], [1, 0], [1.5, 0], [1.75, 0]])
    metrics = reach_metrics(log, reach_task([2.0, 0.0], 0.3))
    assert metrics["peak_tip_speed"] == pytest.approx(2.0)
    assert metrics["peak_tip_speed_time"] == 0.0


def test_without_a_tolerance_nothing_claims_reached_or_failed() -> None:
    for tip in ([[0, 0], [1.0, 0]], [[0, 0], [0.5, 0]]):  # on the target, and far from it
        metrics = reach_metrics(tip_log(tip), reach_task([1.0, 0.0], None))
        assert metrics["tolerance"] is None
        assert metrics["reached"] is None
        assert metrics["time_to_reach"] is None
        assert metrics["final_tip_error"] == pytest.approx(1.0 - tip[-1][0])


def test_metrics_values_are_plain_python_types() -> None:
    log = tip_log([[0, 0], [1, 0], [2.9, 0]])
    metrics = reach_metrics(log, reach_task([3.0, 0.0], 0.5))
    for value in metrics.values():
        assert value is None or type(value) in (float, bool)


def _reference(registry: Registry, **task: Any) -> Any:
    scenario = scenario_from_config(
        with_task(type="reaching", target=[0.55, 1.21], **task),
        registry=registry,
        controlled=False,
    )
    assert scenario.task is not None
    return registry.task_type("reaching").reference_builder(
        scenario.task, scenario.skeleton, 0.002
    ), scenario


def test_a_plan_with_start_velocity_and_acceleration_starts_with_them_and_still_arrives(
    registry: Registry,
) -> None:
    from skelarm import jacobian, jdot_qdot, tip_position

    v0, a0 = [0.2, -0.15], [0.5, 0.3]
    ref, scenario = _reference(registry, start_velocity=v0, start_acceleration=a0)
    model = scenario.skeleton.model
    q, dq, ddq = ref.value, ref.rate, ref.accel
    np.testing.assert_allclose(jacobian(model, q[0]) @ dq[0], v0, atol=1e-9)
    tip_acc = jacobian(model, q[0]) @ ddq[0] + jdot_qdot(model, q[0], dq[0])
    np.testing.assert_allclose(tip_acc, a0, atol=1e-7)
    np.testing.assert_allclose(tip_position(model, q[-1]), [0.55, 1.21], atol=1e-9)
    assert np.allclose(dq[-1], 0.0, atol=1e-12)
    # Consistent derivatives through the blend: finite differences of q match q̇.
    np.testing.assert_allclose(np.gradient(q, 0.002, axis=0)[1:-1], dq[1:-1], atol=2e-5)


def test_without_start_keys_the_plan_is_bit_identical_to_a_plan_from_rest(
    registry: Registry,
) -> None:
    from skelarm_tasks_reaching.tasks import blended_path

    plain, _ = _reference(registry)
    zero, _ = _reference(registry, start_velocity=[0.0, 0.0], start_acceleration=[0.0, 0.0])
    np.testing.assert_allclose(zero.value, plain.value, atol=1e-12)  # zero start: from rest
    times = np.linspace(0.0, 1.0, 5)
    p = np.ones((5, 2))
    same = blended_path(p, 0 * p, 0 * p, times, 0.5, None, None)
    assert all(np.array_equal(a, b) for a, b in zip(same, (p, 0 * p, 0 * p), strict=True))


def test_start_keys_must_be_two_finite_numbers(registry: Registry) -> None:
    with pytest.raises(ConfigError, match=r"\[task\]\.start_velocity.*two finite numbers"):
        scenario_from_config(
            with_task(type="reaching", target=[0.55, 1.21], start_velocity=[1.0, "x"]),
            registry=registry,
        )
