"""The single env against Gymnasium's checker, skelarm's own runs, and its spec."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import skelarm
import skelarm_gym
from skelarm import Controller, load_scenario, rerun_log, run_scenario
from skelarm.examples import example_path
from skelarm_gym import SkelarmEnv
from skelarm_gym.problem import default_tau_max

IDS = [i for i in skelarm_gym.ENV_IDS if i != "skelarm/Scenario-v0"]


class ZeroTorque(Controller):
    """τ = 0: the passive arm."""

    def control(self, t, skeleton):
        return np.zeros(skeleton.num_joints)


def make(env_id: str, **kwargs):
    if env_id == "skelarm/Scenario-v0":
        kwargs.setdefault("scenario", str(example_path("multi_target.toml")))
    return gym.make(env_id, **kwargs)


@pytest.mark.parametrize("env_id", skelarm_gym.ENV_IDS)
def test_gymnasium_env_checker_passes_for_every_registered_id(env_id):
    env = make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize(
    "example", ["reach.toml", "reach_four_joint.toml", "ellipse.toml", "multi_target.toml"]
)
def test_zero_torque_episode_is_bit_identical_to_run_scenario_with_a_zero_torque_controller(
    example,
):
    path = example_path(example)
    env = gym.make("skelarm/Scenario-v0", scenario=str(path), pose_noise=0.0, target_radius=0.0)
    env.reset(seed=0)
    env = env.unwrapped
    truncated = False
    zero = np.zeros(env.problem.num_joints)
    while not truncated:
        _, _, terminated, truncated, _ = env.step(zero)
        assert not terminated  # the passive arm does not reach these targets
    passive = run_scenario(load_scenario(path), controller=ZeroTorque(), python_loop=True)
    log = env.log
    assert len(log) == len(passive) == env.problem.steps + 1
    for channel in ("time", "q", "dq", "tau", "tip"):
        np.testing.assert_array_equal(log[channel], passive[channel], err_msg=channel)


def test_log_reruns_bit_for_bit_and_exports_a_scenario_that_loads(tmp_path: Path):
    env = gym.make("skelarm/Reach-v0").unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(40):
        env.step(rng.uniform(-2.0, 2.0, 2))
    log = env.log
    assert log.extra["run"]["controller_type"] == "torque_sequence"
    saved = log.save(tmp_path / "episode.sklog.npz")
    again = rerun_log(skelarm.StateLog.load(saved))
    for channel in ("time", "q", "dq", "tau", "tip"):
        np.testing.assert_array_equal(again[channel], log[channel], err_msg=channel)
    scenario_file = skelarm.export_scenario_toml(log, tmp_path / "episode.toml")
    scenario = load_scenario(scenario_file)
    np.testing.assert_array_equal(scenario.skeleton.q, log["q"][0])
    np.testing.assert_array_equal(scenario.task.target, env.target)


def test_log_of_a_drawn_track_start_reruns_from_that_start():
    env = gym.make("skelarm/Track-v0").unwrapped
    env.reset(seed=5)
    for _ in range(10):
        env.step(np.full(2, 0.5))
    log = env.log
    assert log.extra["source_config"]["task"]["start"] == "initial"
    again = rerun_log(log)
    np.testing.assert_array_equal(again["q"], log["q"])


def test_reset_with_a_seed_is_reproducible_and_draws_from_the_documented_ranges():
    env = gym.make("skelarm/Reach-v0").unwrapped
    first = [env.reset(seed=11)[0] for _ in range(2)]
    np.testing.assert_array_equal(first[0], first[1])
    scenario = load_scenario(example_path("reach.toml"))
    q0 = scenario.skeleton.q
    starts = []
    for seed in range(40):
        env.reset(seed=seed)
        starts.append((env.q, env.target))
    for q, target in starts:
        assert np.all(np.abs(np.rad2deg(q - q0)) <= 5.0 + 1e-9)
        assert np.hypot(*(target - scenario.task.target)) <= 0.1 + 1e-12
    assert len({tuple(t) for _, t in starts}) == 40  # every seed its own target
    env.reset(seed=11)
    trajectory = [env.step(np.array([0.3, -0.2]))[0] for _ in range(5)]
    env.reset(seed=11)
    again = [env.step(np.array([0.3, -0.2]))[0] for _ in range(5)]
    np.testing.assert_array_equal(trajectory, again)


def test_observation_is_cos_sin_velocity_and_target_vector():
    env = gym.make("skelarm/Reach-v0").unwrapped
    obs, _ = env.reset(seed=2)
    obs, *_ = env.step(np.array([1.0, -1.0]))
    q, dq = env.q, env.dq
    tip = skelarm.tip_position(env.problem.scenario.skeleton.model, q)
    np.testing.assert_allclose(obs[:2], np.cos(q), atol=1e-15)
    np.testing.assert_allclose(obs[2:4], np.sin(q), atol=1e-15)
    np.testing.assert_array_equal(obs[4:6], dq)
    np.testing.assert_allclose(obs[6:8], env.target - tip, atol=1e-15)
    np.testing.assert_array_equal(obs[8:10], env.target)
    track = gym.make("skelarm/Track-v0").unwrapped
    obs, _ = track.reset(seed=0)
    assert obs.shape == (12,)  # + the moving target's velocity
    assert np.hypot(*obs[10:12]) > 0.1


def test_reward_is_distance_and_effort_and_success_ends_the_episode_with_the_bonus():
    env = gym.make("skelarm/Reach-v0", pose_noise=0.0, target_radius=0.0).unwrapped
    env.reset(seed=0)
    tau_max = default_tau_max(env.problem.scenario.skeleton.model)
    np.testing.assert_array_equal(env.action_space.high, tau_max)
    action = np.array([2.0 * tau_max[0], -0.5 * tau_max[1]])  # the first is clipped
    obs, reward, *_ = env.step(action)
    distance = np.hypot(*obs[6:8])
    assert reward == pytest.approx(-distance - 0.1 * (1.0 + 0.25), rel=1e-12)
    assert env.log["tau"][0].tolist() == [tau_max[0], -0.5 * tau_max[1]]
    stats = skelarm_gym.baseline(env, "computed_torque")[0]
    assert stats.success and stats.distance <= 0.02
    assert stats.length < env.problem.steps  # terminated before the duration ran out
    last = stats.log["tip"][-1]
    assert np.hypot(*(last - env.target)) == pytest.approx(stats.distance)


def test_computed_torque_baseline_reproduces_run_scenario_until_success():
    path = example_path("reach.toml")
    env = gym.make("skelarm/Scenario-v0", scenario=str(path), pose_noise=0.0, target_radius=0.0)
    stats = skelarm_gym.baseline(env, "computed_torque")[0]
    reference = run_scenario(load_scenario(path))
    k = stats.length
    np.testing.assert_array_equal(stats.log["q"], reference["q"][: k + 1])
    np.testing.assert_array_equal(stats.log["tau"][:k], reference["tau"][:k])


@pytest.mark.parametrize("controller", ["computed_torque", "joint_pd", "virtual_spring_damper"])
def test_baselines_run_any_controller_on_the_same_reward(controller):
    env = gym.make("skelarm/Reach-v0")
    results = skelarm_gym.baseline(env, controller, episodes=2, seed=4)
    assert len(results) == 2
    for stats in results:
        assert np.isfinite(stats.episode_return)
        assert stats.episode_return == pytest.approx(stats.log.extra["gym"]["return"])
    assert results[0].log["q"][0].tolist() != results[1].log["q"][0].tolist()


def test_truncation_comes_at_the_tasks_duration():
    env = gym.make("skelarm/Track-v0").unwrapped
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(2))
        steps += 1
        assert not terminated  # a tracking task has no tolerance
        if truncated:
            break
    assert steps == env.problem.steps == round(4.0 / 0.002)
    assert info["is_success"] is False
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2))


def test_bad_input_gives_clear_errors(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match=r"nope\.toml"):
        gym.make("skelarm/Scenario-v0", scenario=str(tmp_path / "nope.toml"))
    broken = tmp_path / "broken.toml"
    broken.write_text(
        Path(example_path("reach.toml")).read_text().replace("mass = 0.8", "mass = -0.8")
    )
    with pytest.raises(ValueError, match=r"broken.toml.*mass"):
        gym.make("skelarm/Scenario-v0", scenario=str(broken))
    with pytest.raises(TypeError, match="scenario"):
        gym.make("skelarm/Scenario-v0")
    with pytest.raises(TypeError, match="tau_maxx"):
        gym.make("skelarm/Reach-v0", tau_maxx=3.0)
    with pytest.raises(ValueError, match="tau_max"):
        gym.make("skelarm/Reach-v0", tau_max=[1.0, -1.0])
    with pytest.raises(ValueError, match="tau_max needs one value or 2"):
        gym.make("skelarm/Reach-v0", tau_max=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="pose_noise"):
        gym.make("skelarm/Reach-v0", pose_noise=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        SkelarmEnv(example_path("reach.toml"), render_mode="video")
    robot = tmp_path / "robot.toml"
    robot.write_text(Path(example_path("robots/two_link.toml")).read_text())
    with pytest.raises(ValueError, match=r"robot.toml: \[task\] is required"):
        gym.make("skelarm/Scenario-v0", scenario=str(robot))
    env = gym.make("skelarm/Reach-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="computed_torq"):
        skelarm_gym.baseline(env, "computed_torq")


def test_a_bad_controller_table_does_not_refuse_the_env_only_its_baseline(tmp_path: Path):
    # docs/gym.md: the env does not use [controller]; the baselines take its gains.
    text = Path(example_path("reach.toml")).read_text()
    assert "kp = 200.0" in text
    bad = tmp_path / "bad_gains.toml"
    bad.write_text(text.replace("kp = 200.0", "kp = -1.0"))
    env = gym.make("skelarm/Scenario-v0", scenario=str(bad), pose_noise=0.0).unwrapped
    good = gym.make(
        "skelarm/Scenario-v0", scenario=example_path("reach.toml"), pose_noise=0.0
    ).unwrapped
    for e in (env, good):
        e.reset(seed=3)
    for _ in range(5):
        step = env.step(np.array([1.0, -0.5]))
        np.testing.assert_array_equal(step[0], good.step(np.array([1.0, -0.5]))[0])
    with pytest.raises(ValueError, match=r"kp must be >= 0"):
        skelarm_gym.baseline(env, "computed_torque")
    assert skelarm_gym.baseline(good, "computed_torque")[0].success


def test_ids_are_registered_with_their_scenarios_and_the_module_form_works():
    for env_id, example in skelarm_gym.registration.EXAMPLES.items():
        spec = gym.spec(env_id)
        assert spec.kwargs["scenario"] == str(example_path(example))
        assert spec.vector_entry_point == "skelarm_gym.vector:SkelarmVectorEnv"
    env = gym.make("skelarm_gym:skelarm/Reach4-v0")
    assert env.unwrapped.problem.num_joints == 4
    assert env.observation_space.shape == (16,)
