"""The vector env: N single envs in one compiled call, step for step, with autoreset."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import tomli_w
from gymnasium.vector import AutoresetMode

from skelarm.examples import example_path
from skelarm_gym import SkelarmEnv, SkelarmVectorEnv

SHORT_REACH = {
    "skeleton": {
        "base_length": 0.1,
        "link": [
            {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0], "limits": [-170, 170]},
            {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.02]},
        ],
    },
    "initial": {"q": [34.4, 57.3]},
    "task": {
        "type": "reaching",
        "target": {"pos": [0.7, 1.1], "tolerance": 0.06},
        "duration": 0.06,
    },
    "simulator": {"dt": 0.002, "gravity": [0.0, -9.81], "friction": 0.05},
}


def short_reach(tmp_path: Path, **simulator) -> str:
    config = {**SHORT_REACH, "simulator": {**SHORT_REACH["simulator"], **simulator}}
    path = tmp_path / "short.toml"
    path.write_bytes(tomli_w.dumps(config).encode())
    return str(path)


def run_side_by_side(
    scenario: str, num_envs: int, steps: int, *, block: int, threads: int = 1, **options
):
    """Step a vector env and num_envs single envs with the same random actions; compare."""
    vector = SkelarmVectorEnv(num_envs, scenario, block=block, threads=threads, **options)
    singles = [SkelarmEnv(scenario, **options) for _ in range(num_envs)]
    obs, _ = vector.reset(seed=7)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=7 + i)[0])
    rng = np.random.default_rng(1)
    high = vector.single_action_space.high
    ends = 0
    pending = [False] * num_envs
    for _ in range(steps):
        actions = rng.uniform(-0.6, 0.6, (num_envs, high.size)) * high
        obs, rewards, terminated, truncated, infos = vector.step(actions)
        if terminated.any() or truncated.any():
            np.testing.assert_array_equal(infos["_is_success"], terminated | truncated)
            np.testing.assert_array_equal(infos["is_success"], terminated)
        else:
            assert infos == {}
        for i, env in enumerate(singles):
            if pending[i]:  # next-step autoreset: this step restarts the sub-env
                single_obs, _ = env.reset()
                expected = (single_obs, 0.0, False, False)
                pending[i] = False
            else:
                single_obs, reward, term, trunc, _ = env.step(actions[i])
                expected = (single_obs, reward, term, trunc)
                pending[i] = term or trunc
                ends += term or trunc
            np.testing.assert_array_equal(obs[i], expected[0])
            assert rewards[i] == expected[1]
            assert (terminated[i], truncated[i]) == (expected[2], expected[3])
    np.testing.assert_array_equal(vector.q, np.array([env.q for env in singles]))
    vector.close()
    return ends


@pytest.mark.parametrize("threads", [1, 2])
def test_vector_env_equals_single_envs_step_for_step_with_autoreset(tmp_path, threads):
    ends = run_side_by_side(short_reach(tmp_path), 5, 120, block=2, threads=threads)
    assert ends >= 10  # several episodes ended (truncated and terminated) and restarted


def test_vector_env_with_rk4_and_constraint_stops_equals_single_envs(tmp_path):
    scenario = short_reach(tmp_path, integrator="rk4", limits="constraint")
    run_side_by_side(scenario, 3, 60, block=4, pose_noise=20.0)


def test_vector_env_tracks_a_moving_target_like_the_single_env():
    run_side_by_side(str(example_path("ellipse.toml")), 3, 30, block=2)


def test_make_vec_returns_the_batched_vector_env_with_next_step_autoreset():
    envs = gym.make_vec("skelarm/Reach-v0", num_envs=4)
    assert isinstance(envs.unwrapped, SkelarmVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 10) and envs.action_space.shape == (4, 2)
    assert envs.observation_space.contains(obs)
    again, _ = envs.reset(seed=0)
    np.testing.assert_array_equal(obs, again)


def test_vector_env_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="num_envs"):
        SkelarmVectorEnv(0, short_reach(tmp_path))
    envs = SkelarmVectorEnv(2, short_reach(tmp_path))
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 2)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"sub-envs \[1\]"):
        envs.step(np.array([[0.0, 0.0], [np.inf, 0.0]]))
    with pytest.raises(ValueError, match="2 seeds"):
        envs.reset(seed=[1, 2, 3])
