"""Behaviour of the five endpoint reaching laws of SPEC §7."""

from __future__ import annotations

import math

import numpy as np
import pytest

import skelarm_ctrl_reaching.plugin as reaching_plugin
from skelarm import (
    ConfigError,
    Controller,
    Registry,
    Retargetable,
    Simulation,
    Skeleton,
    Task,
    build_controller,
    compare_logs,
    simulate_controlled,
)
from skelarm_ctrl_reaching import (
    AdaptiveReferenceShaping,
    CascadedLags,
    PositionDependentShaping,
    TimeVaryingStiffness,
    endpoint_torque,
    position_dependent_ratio,
    stiffness_ramp,
)
from skelarm_ctrl_reaching.metrics import peak_initial_acceleration

DT = 0.002
NAMES = (
    "virtual_spring_damper",
    "time_varying_stiffness",
    "online_shaping",
    "position_dependent_shaping",
    "adaptive_shaping",
)
SHAPING = ("online_shaping", "position_dependent_shaping", "adaptive_shaping")
# Faster lags than the defaults so that every law completes a reach within a short test run.
BRISK = {
    "virtual_spring_damper": {},
    "time_varying_stiffness": {},
    "online_shaping": {"r": 0.7, "t1": 0.1, "t2": 0.1},
    "position_dependent_shaping": {"a": 0.02, "t1": 0.05, "t2": 0.05},
    "adaptive_shaping": {"epsilon": 0.05, "t1": 0.05, "t2": 0.05},
}
REGISTRY = Registry.from_plugins(reaching_plugin)


def build(name: str, arm: Skeleton, task: Task, **params: object) -> Controller:
    """The controller ``name`` built through the plugin, as a scenario would."""
    return build_controller(
        {"type": name, **params}, skeleton=arm, task=task, dt=DT, registry=REGISTRY
    )


def run(controller: Controller, arm: Skeleton, duration: float = 2.0):
    return simulate_controlled(arm, controller, duration=duration, dt=DT)


# --------------------------------------------------------------------------------------
# The shared law
# --------------------------------------------------------------------------------------
def test_endpoint_torque_is_jacobian_transpose_of_spring_damper_force_minus_joint_damping():
    jac = np.array([[1.0, 0.0], [0.0, 1.0]])
    # F = 2·((1, 2) − 0) − 1·(0.5, 0) = (1.5, 4); τ = F − (1, 1)·(0.5, 0) = (1.0, 4.0)
    tau = endpoint_torque(
        jac, np.zeros(2), np.array([0.5, 0.0]), np.array([1.0, 2.0]), 2.0, 1.0, np.ones(2)
    )
    np.testing.assert_allclose(tau, [1.0, 4.0])


def test_cascaded_lags_advance_z_first_then_p_s_from_the_new_z():
    lags = CascadedLags(0.2, 0.1)
    lags.reset(np.zeros(2))
    lags.advance(np.array([1.0, 0.0]), 0.02)
    # z = 0 + 0.02·(1 − 0)/0.2 = 0.1; p_s = 0 + 0.02·(0.1 − 0)/0.1 = 0.02
    np.testing.assert_allclose(lags.z, [0.1, 0.0])
    np.testing.assert_allclose(lags.p_s, [0.02, 0.0])


def test_every_controller_is_retargetable(arm, reach_task):
    for name in NAMES:
        assert isinstance(build(name, arm, reach_task), Retargetable)


# --------------------------------------------------------------------------------------
# Individual laws
# --------------------------------------------------------------------------------------
def test_virtual_spring_damper_reaches_the_target(arm, reach_task):
    log = run(build("virtual_spring_damper", arm, reach_task), arm)
    assert np.linalg.norm(log["tip"][-1] - reach_task.target) < reach_task.tolerance
    assert np.linalg.norm(log["dq"][-1]) < 0.05  # and has come to rest there
    np.testing.assert_array_equal(
        log["equilibrium"], np.broadcast_to(reach_task.target, (len(log), 2))
    )


def test_time_varying_stiffness_starts_with_zero_stiffness_and_torque_and_approaches_k0(
    arm, reach_task
):
    controller = build("time_varying_stiffness", arm, reach_task)
    assert isinstance(controller, TimeVaryingStiffness)
    assert controller.damping() == pytest.approx(0.15 * 150.0)
    log = run(controller, arm)
    assert log["stiffness"][0] == 0.0
    np.testing.assert_array_equal(log["tau"][0], [0.0, 0.0])
    assert np.all(np.diff(log["stiffness"]) >= 0.0)
    # k(2 s) = 150·(1 − (1 + 12 + 72)·e^−12)
    assert log["stiffness"][-1] == pytest.approx(150.0 * (1.0 - 85.0 * math.exp(-12.0)), rel=1e-12)
    assert log["stiffness"][-1] == pytest.approx(150.0, rel=1e-3)


def test_stiffness_ramp_is_zero_up_to_time_zero_and_rises_toward_k0():
    assert stiffness_ramp(-1.0, 100.0, 6.0) == 0.0
    assert stiffness_ramp(0.0, 100.0, 6.0) == 0.0
    # αt = 1: 1 − (1 + 1 + 0.5)/e
    assert stiffness_ramp(1.0 / 6.0, 100.0, 6.0) == pytest.approx(100.0 * (1.0 - 2.5 / math.e))


@pytest.mark.parametrize("name", SHAPING)
def test_shaping_laws_start_with_a_smaller_initial_acceleration_than_the_plain_spring_damper(
    name, arm, reach_task
):
    plain = run(build("virtual_spring_damper", arm, reach_task), arm, duration=0.2)
    shaped = run(build(name, arm, reach_task), arm, duration=0.2)
    plain_peak = peak_initial_acceleration(plain.time, plain["tip"])
    shaped_peak = peak_initial_acceleration(shaped.time, shaped["tip"])
    assert shaped_peak < 0.1 * plain_peak
    # The equilibrium starts on the tip, so the first torque is (almost) nothing.
    assert np.linalg.norm(shaped["tau"][0]) < 1e-3 * np.linalg.norm(plain["tau"][0])


def test_position_dependent_ratio_is_sqrt_a_at_the_start_and_one_at_the_target():
    for a in (0.0, 0.01, 0.25):
        assert position_dependent_ratio(1.0, a) == pytest.approx(math.sqrt(a))
        assert position_dependent_ratio(0.0, a) == 1.0
    # In between, r is the positive root of r² + (d − 1)·r = a.
    r = position_dependent_ratio(0.6, 0.01)
    assert r * r + (0.6 - 1.0) * r == pytest.approx(0.01)


def test_position_dependent_shaping_logs_its_ratio_at_d_one_and_d_zero(arm, reach_task):
    controller = build("position_dependent_shaping", arm, reach_task, a=0.04)
    assert isinstance(controller, PositionDependentShaping)
    controller.reset(arm)
    controller.update(0.0, arm, DT)  # the tip is p0: d = 1
    assert controller.log_channels()["ratio"] == pytest.approx(0.2)
    at_target = arm.clone()
    at_target.set_pose(_pose_with_tip(arm, reach_task.target))
    controller.update(DT, at_target, DT)  # d = 0
    assert controller.log_channels()["ratio"] == 1.0


def test_adaptive_shaping_adapts_rapidly_when_pushed_away(arm, reach_task):
    controller = build("adaptive_shaping", arm, reach_task)
    assert isinstance(controller, AdaptiveReferenceShaping)
    controller.reset(arm)
    target = reach_task.target
    start = arm.tip.copy()
    pushed = arm.clone()
    pushed.set_pose(_pose_with_tip(arm, start + 0.2 * (start - target)))  # farther than the start
    controller.update(0.0, pushed, DT)
    channels = controller.log_channels()
    # p_a jumps to the tip (the slow step then moves it by dt·0 = 0) and r restarts at ε.
    np.testing.assert_allclose(np.asarray(channels["apparent_initial"]), pushed.tip, atol=1e-15)
    assert channels["ratio"] == pytest.approx(0.01)


def test_adaptive_shaping_adapts_slowly_otherwise(arm, reach_task):
    controller = build("adaptive_shaping", arm, reach_task)
    controller.reset(arm)
    target = reach_task.target
    start = arm.tip.copy()
    closer = arm.clone()
    closer.set_pose(_pose_with_tip(arm, start + 0.5 * (target - start)))
    p = closer.tip
    controller.update(0.0, closer, DT)
    channels = controller.log_channels()
    np.testing.assert_allclose(
        np.asarray(channels["apparent_initial"]), start + DT * (p - start) / 5.0
    )
    rem, span = np.linalg.norm(target - p), np.linalg.norm(target - start)
    assert channels["ratio"] == pytest.approx(1.0 - 0.99 * rem / span)


def _pose_with_tip(arm: Skeleton, tip: np.ndarray) -> np.ndarray:
    """Joint angles of ``arm``'s two-link chain that put the tip at ``tip`` (closed-form IK)."""
    l1, l2 = arm.model.lengths
    x, y = tip
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = math.acos(c2)
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * c2)
    return np.array([q1, q2])


# --------------------------------------------------------------------------------------
# Retargeting, reproducibility, channels
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_a_live_retarget_moves_the_reach_to_the_new_target(name, arm, reach_task):
    controller = build(name, arm, reach_task, **BRISK[name])
    sim = Simulation(arm, controller, dt=DT)
    for _ in range(500):
        sim.step()
    new_target = np.array([1.2, 0.6])
    controller.set_target(new_target)
    for _ in range(1000):
        sim.step()
    log = sim.finish()
    assert np.linalg.norm(log["tip"][-1] - new_target) < 0.02


def test_a_retarget_restarts_the_stiffness_ramp_and_the_apparent_initial_point(arm, reach_task):
    stiffening = build("time_varying_stiffness", arm, reach_task)
    adaptive = build("adaptive_shaping", arm, reach_task, **BRISK["adaptive_shaping"])
    for controller in (stiffening, adaptive):
        sim = Simulation(arm, controller, dt=DT)
        for _ in range(300):
            sim.step()
        controller.set_target([1.2, 0.6])
        tip_at_retarget = sim.skeleton.tip.copy()
        sim.step()
        log = sim.log
        if controller is stiffening:
            assert log["stiffness"][299] > 0.0
            assert log["stiffness"][300] == 0.0
        else:
            np.testing.assert_array_equal(log["apparent_initial"][300], tip_at_retarget)
            assert log["ratio"][300] == pytest.approx(0.05)


def test_set_target_rejects_a_malformed_point(arm, reach_task):
    controller = build("online_shaping", arm, reach_task)
    with pytest.raises(ValueError, match="two finite numbers"):
        controller.set_target([1.0, float("nan")])


@pytest.mark.parametrize("name", NAMES)
def test_reruns_are_bit_identical(name, arm, reach_task):
    first = run(build(name, arm, reach_task), arm, duration=0.5)
    second = run(build(name, arm, reach_task), arm, duration=0.5)
    assert compare_logs(first, second) == []
    # The same controller object, reset by the loop, reproduces the run too.
    controller = build(name, arm, reach_task)
    assert (
        compare_logs(run(controller, arm, duration=0.5), run(controller, arm, duration=0.5)) == []
    )


EXPECTED_CHANNELS: dict[str, dict[str, tuple[int, ...]]] = {
    "virtual_spring_damper": {"endpoint": (2,), "equilibrium": (2,)},
    "time_varying_stiffness": {"endpoint": (2,), "equilibrium": (2,), "stiffness": ()},
    "online_shaping": {"endpoint": (2,), "equilibrium": (2,), "ratio": ()},
    "position_dependent_shaping": {"endpoint": (2,), "equilibrium": (2,), "ratio": ()},
    "adaptive_shaping": {
        "endpoint": (2,),
        "equilibrium": (2,),
        "ratio": (),
        "apparent_initial": (2,),
    },
}
UNITS = {
    "endpoint": "m",
    "equilibrium": "m",
    "stiffness": "N/m",
    "ratio": "",
    "apparent_initial": "m",
}


@pytest.mark.parametrize("name", NAMES)
def test_each_controller_logs_its_documented_channels(name, arm, reach_task):
    log = run(build(name, arm, reach_task), arm, duration=0.1)
    expected = EXPECTED_CHANNELS[name]
    extra = set(log.channels) - {"time", "q", "dq", "tau", "tip"}
    assert extra == set(expected)
    for channel, shape in expected.items():
        assert log[channel].shape == (len(log), *shape)
        assert log.info(channel).unit == UNITS[channel]
        assert log.info(channel).columns == (("x", "y") if shape else ())
    np.testing.assert_array_equal(log["endpoint"], log["tip"])


def test_shaping_equilibrium_starts_on_the_tip(arm, reach_task):
    log = run(build("online_shaping", arm, reach_task), arm, duration=0.1)
    # After the first update: z = p + dt·r(T − p)/t1, p_s = p + dt·(z − p)/t2.
    p, target = arm.tip, reach_task.target
    z = p + DT * 0.5 * (target - p) / 0.2
    np.testing.assert_allclose(log["equilibrium"][0], p + DT * (z - p) / 0.2, rtol=0, atol=1e-15)
    assert log["ratio"][0] == 0.5


# --------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------
def test_unknown_keys_are_rejected_with_their_key_path(arm, reach_task):
    with pytest.raises(ConfigError, match=r"\[controller\] has unknown key 'kp'"):
        build("virtual_spring_damper", arm, reach_task, kp=1.0)


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("online_shaping", {"r": 1.5}, r"\[controller\]\.r must be in \[0, 1\], got 1\.5"),
        ("online_shaping", {"t1": 0.001}, r"\[controller\]\.t1 must be >= the simulator step"),
        ("adaptive_shaping", {"epsilon": -0.1}, r"\[controller\]\.epsilon must be in \[0, 1\]"),
        ("time_varying_stiffness", {"alpha": 0}, r"\[controller\]\.alpha must be > 0"),
        ("virtual_spring_damper", {"k_task": -1}, r"\[controller\]\.k_task must be >= 0"),
        (
            "position_dependent_shaping",
            {"c_joint": [1, 2, 3]},
            r"\[controller\]\.c_joint needs one value or 2",
        ),
    ],
)
def test_bad_values_are_reported_at_their_key(name, params, message, arm, reach_task):
    with pytest.raises(ConfigError, match=message):
        build(name, arm, reach_task, **params)


def test_a_task_without_target_is_rejected(arm):
    # (The kernel's build_controller currently nests every builder problem under
    # [controller], so the key path is not asserted here, only the message.)
    with pytest.raises(
        ConfigError,
        match=r"target is required: task type 'reaching' has no target, but the controller needs one",
    ):
        build("adaptive_shaping", arm, Task(type="reaching"))


def test_per_joint_joint_damping_acts_on_each_joint(arm, reach_task):
    controller = build(
        "virtual_spring_damper", arm, reach_task, k_task=0.0, d_task=0.0, c_joint=[2.0, 3.0]
    )
    moving = Skeleton(arm.model, q=arm.q, dq=[1.0, -1.0])
    controller.reset(moving)
    controller.update(0.0, moving, DT)
    np.testing.assert_allclose(controller.control(0.0, moving), [-2.0, 3.0])


def test_the_plugin_lists_each_controller_with_its_documented_defaults():
    defaults = {name: dict(REGISTRY.controller(name).defaults) for name in NAMES}
    assert defaults["virtual_spring_damper"] == {"k_task": 150.0, "d_task": 25.0, "c_joint": 0.0}
    assert defaults["time_varying_stiffness"] == {
        "k0": 150.0,
        "alpha": 6.0,
        "zeta1": 0.15,
        "c_joint": 0.0,
    }
    assert defaults["online_shaping"] == {
        "k_task": 150.0,
        "d_task": 25.0,
        "c_joint": 0.0,
        "r": 0.5,
        "t1": 0.2,
        "t2": 0.2,
    }
    assert defaults["position_dependent_shaping"] == {
        "a": 0.01,
        "t1": 0.2,
        "t2": 0.2,
        "k_task": 150.0,
        "d_task": 25.0,
        "c_joint": 0.0,
    }
    assert defaults["adaptive_shaping"] == {
        "epsilon": 0.01,
        "t_adapt": 5.0,
        "t1": 0.2,
        "t2": 0.2,
        "k_task": 150.0,
        "d_task": 25.0,
        "c_joint": 0.0,
    }


def test_reset_keeps_a_retargeted_goal_and_restarts_the_rest(arm, reach_task):
    controller = build("position_dependent_shaping", arm, reach_task)
    new_target = np.array([1.2, 0.6])
    controller.set_target(new_target)
    controller.reset(arm)
    controller.update(0.0, arm, DT)
    controller.control(0.0, arm)
    # Still aiming at the new goal, from the tip at reset: d = 1, r = √a; lags on the tip.
    np.testing.assert_array_equal(controller.target, new_target)
    assert controller.log_channels()["ratio"] == pytest.approx(0.1)
    r, p = 0.1, arm.tip
    z = p + DT * (r * new_target + (1 - r) * p - p) / 0.2
    np.testing.assert_allclose(
        controller.log_channels()["equilibrium"], p + DT * (z - p) / 0.2, atol=1e-15
    )
