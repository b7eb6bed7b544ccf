"""The joint trackers: their laws, parameters, channels and determinism."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from skelarm import (
    ArmModel,
    ConfigError,
    Registry,
    SampledJointReference,
    Skeleton,
    bias_forces,
    build_controller,
    mass_matrix,
)
from skelarm.task import Task
from skelarm_ctrl_classic import plugin
from skelarm_ctrl_classic.controllers import ComputedTorque, InverseDynamicsFeedforwardPD, JointPD
from skelarm_tasks_reaching import plugin as reaching_plugin

GRAVITY = np.array([0.0, -9.81])


class FixedReference:
    """A reference that returns the same (q_r, q̇_r, q̈_r) at every time."""

    duration = 1.0

    def __init__(self, q: list[float], dq: list[float], ddq: list[float]) -> None:
        self.values = (np.array(q), np.array(dq), np.array(ddq))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.values


def arm() -> Skeleton:
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], [[0.5, 0.0], [0.4, 0.0]])
    return Skeleton(model, [0.3, 0.9], [0.2, -0.4])


REFERENCE = FixedReference([0.5, 0.7], [0.1, 0.3], [1.5, -2.0])


def test_joint_pd_is_stiffness_times_error_plus_damping_times_rate_error() -> None:
    controller = JointPD(REFERENCE, [300.0, 100.0], [40.0, 10.0], num_joints=2)
    tau = controller.control(0.0, arm())
    expected = [300.0 * (0.5 - 0.3) + 40.0 * (0.1 - 0.2), 100.0 * (0.7 - 0.9) + 10.0 * (0.3 + 0.4)]
    np.testing.assert_allclose(tau, expected, rtol=1e-14)


def test_inverse_dynamics_pd_adds_the_reference_torque_to_pd() -> None:
    sk = arm()
    controller = InverseDynamicsFeedforwardPD(
        REFERENCE,
        100.0 * np.ones(2),
        20.0 * np.ones(2),
        gravity=GRAVITY,
        friction=0.3,
        num_joints=2,
    )
    q_r, dq_r, ddq_r = REFERENCE.values
    feedforward = mass_matrix(sk.model, q_r) @ ddq_r + bias_forces(
        sk.model, q_r, dq_r, GRAVITY, 0.3
    )
    pd = 100.0 * (q_r - sk.q) + 20.0 * (dq_r - sk.dq)
    np.testing.assert_allclose(controller.control(0.0, sk), feedforward + pd, rtol=1e-12)


def test_computed_torque_is_mass_matrix_times_command_plus_bias() -> None:
    sk = arm()
    kp, kd = np.array([200.0, 150.0]), np.array([30.0, 25.0])
    controller = ComputedTorque(
        REFERENCE, kp, kd, gravity=GRAVITY, friction=[0.1, 0.2], num_joints=2
    )
    q_r, dq_r, ddq_r = REFERENCE.values
    command = ddq_r + kd * (dq_r - sk.dq) + kp * (q_r - sk.q)
    expected = mass_matrix(sk.model, sk.q) @ command + bias_forces(
        sk.model, sk.q, sk.dq, GRAVITY, [0.1, 0.2]
    )
    np.testing.assert_allclose(controller.control(0.0, sk), expected, rtol=1e-12)


def test_trackers_log_reference_and_error_in_radians_per_joint() -> None:
    controller = JointPD(REFERENCE, np.ones(2), np.ones(2), num_joints=2)
    controller.control(0.0, arm())
    info = controller.channel_info()
    assert set(info) == {"q_ref", "error"}
    assert all(i.unit == "rad" and i.columns == ("q1", "q2") for i in info.values())
    channels = controller.log_channels()
    np.testing.assert_array_equal(np.asarray(channels["q_ref"]), [0.5, 0.7])
    np.testing.assert_allclose(np.asarray(channels["error"]), np.array([0.5 - 0.3, 0.7 - 0.9]))


# --------------------------------------------------------------------------------------
# Builders: parameters through the registry
# --------------------------------------------------------------------------------------
@pytest.fixture
def registry() -> Registry:
    return Registry.from_plugins(reaching_plugin, plugin)


def reach_task() -> Task:
    from skelarm_tasks_reaching.tasks import build_reaching_reference

    return Task(type="reaching", target=[0.55, 1.21], reference_builder=build_reaching_reference)


def build(registry: Registry, table: dict[str, Any]) -> Any:
    return build_controller(table, skeleton=arm(), task=reach_task(), registry=registry)


@pytest.mark.parametrize(
    ("kind", "kp", "kd"),
    [
        ("joint_pd", 300.0, 40.0),
        ("inverse_dynamics_pd", 100.0, 20.0),
        ("computed_torque", 200.0, 30.0),
    ],
)
def test_builders_apply_the_spec_defaults(
    registry: Registry, kind: str, kp: float, kd: float
) -> None:
    controller = build(registry, {"type": kind})
    np.testing.assert_array_equal(controller.kp, [kp, kp])
    np.testing.assert_array_equal(controller.kd, [kd, kd])


def test_builder_accepts_per_joint_gains(registry: Registry) -> None:
    controller = build(registry, {"type": "computed_torque", "kp": [100, 50], "kd": 7})
    np.testing.assert_array_equal(controller.kp, [100.0, 50.0])
    np.testing.assert_array_equal(controller.kd, [7.0, 7.0])


def test_builder_rejects_a_gain_list_of_the_wrong_length(registry: Registry) -> None:
    with pytest.raises(ConfigError, match=r"\[controller\]\.kp needs one value or 2"):
        build(registry, {"type": "joint_pd", "kp": [1.0, 2.0, 3.0]})


def test_builder_rejects_unknown_keys_and_negative_gains(registry: Registry) -> None:
    with pytest.raises(ConfigError) as info:
        build(registry, {"type": "joint_pd", "kd": -1.0, "horizon": 5})
    message = str(info.value)
    assert "[controller].kd must be >= 0" in message
    assert "[controller] has unknown key 'horizon'" in message


def test_builder_models_the_simulators_gravity_and_friction(registry: Registry) -> None:
    controller = build_controller(
        {"type": "computed_torque"},
        skeleton=arm(),
        task=reach_task(),
        gravity=(0.0, -9.81),
        friction=[0.1, 0.2],
        registry=registry,
    )
    assert isinstance(controller, ComputedTorque)
    np.testing.assert_array_equal(controller.gravity, [0.0, -9.81])
    np.testing.assert_array_equal(controller.friction, [0.1, 0.2])


def test_builder_tracks_the_tasks_joint_reference_on_the_step_grid(registry: Registry) -> None:
    controller = build(registry, {"type": "joint_pd"})
    assert isinstance(controller.reference, SampledJointReference)
    times = controller.reference.times
    assert times.shape == (1001,) and times[1] == 0.002
