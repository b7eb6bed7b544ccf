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


def test_vector_env_of_a_four_joint_arm_equals_single_envs():
    # Not two joints: the general batched step (skelarm.batched.step_soa), not the fused one.
    run_side_by_side(str(example_path("reach_four_joint.toml")), 3, 30, block=2)


def test_vector_env_without_copies_reuses_its_arrays_and_copies_by_default(tmp_path):
    scenario = short_reach(tmp_path)
    shared = SkelarmVectorEnv(2, scenario, copy=False)
    copied = SkelarmVectorEnv(2, scenario)
    first = [env.reset(seed=3)[0] for env in (shared, copied)]
    np.testing.assert_array_equal(first[0], first[1])
    actions = np.full((2, 2), 0.5)
    obs_shared, rewards_shared, *_ = shared.step(actions)
    obs_copied, rewards_copied, *_ = copied.step(actions)
    np.testing.assert_array_equal(obs_shared, obs_copied)
    np.testing.assert_array_equal(rewards_shared, rewards_copied)
    kept = obs_copied.copy()
    again_shared, *_ = shared.step(actions)
    again_copied, *_ = copied.step(actions)
    assert again_shared is obs_shared  # overwritten in place
    assert again_copied is not obs_copied
    np.testing.assert_array_equal(obs_copied, kept)  # the returned array was left alone
    np.testing.assert_array_equal(again_shared, again_copied)


def test_default_threads_use_the_cores_for_many_sub_envs(monkeypatch):
    from skelarm_gym import vector

    monkeypatch.setattr(vector.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert vector.default_threads(1) == 1
    assert vector.default_threads(vector.ENVS_PER_THREAD - 1) == 1
    assert vector.default_threads(2 * vector.ENVS_PER_THREAD) == 2
    assert vector.default_threads(100 * vector.ENVS_PER_THREAD) == 2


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
    with pytest.raises(ValueError, match="block"):
        SkelarmVectorEnv(2, short_reach(tmp_path), block=257)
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


def test_threads_claiming_blocks_take_each_block_exactly_once():
    import threading

    import numba

    from skelarm_gym.kernels import claim_block

    @numba.njit(nogil=True)
    def take(counters, blocks, from_end, seen):
        while True:
            b = claim_block(counters, blocks, from_end)
            if b < 0:
                return
            seen[b] += 1

    blocks, threads = 20_000, 4
    for _ in range(3):
        counters = np.zeros(3, dtype=np.int64)
        seen = np.zeros((threads, blocks), dtype=np.int64)
        take(np.zeros(3, dtype=np.int64), 1, False, seen[0].copy())  # compile first
        workers = [
            threading.Thread(target=take, args=(counters, blocks, t % 2 == 1, seen[t]))
            for t in range(threads)
        ]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        np.testing.assert_array_equal(seen.sum(axis=0), np.ones(blocks))
        front = np.flatnonzero(seen[0] + seen[2])  # the front takers' blocks come first
        back = np.flatnonzero(seen[1] + seen[3])
        assert front.size == 0 or back.size == 0 or front.max() < back.min()


def test_reset_mask_restarts_only_those_sub_envs_as_sync_vector_env_does(tmp_path):
    scenario = short_reach(tmp_path)
    num_envs = 4
    vector = SkelarmVectorEnv(num_envs, scenario, block=3)
    sync = gym.vector.SyncVectorEnv(
        [lambda: SkelarmEnv(scenario) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode.NEXT_STEP,
    )
    np.testing.assert_array_equal(vector.reset(seed=7)[0], sync.reset(seed=7)[0])
    rng = np.random.default_rng(2)
    high = vector.single_action_space.high
    # Partial resets mid-episode, right after episodes end (pending autoresets, some
    # cleared by the mask, some kept), seeded and unseeded.
    resets = {
        5: ([True, False, False, True], 11),
        30: ([False, True, False, False], None),  # 1 and 2 ended at step 29: 2 autoresets
        35: ([True, True, False, False], [1, 2, 3, 4]),  # 0 and 3 ended at 34: 3 autoresets
        50: ([False, False, True, False], None),
    }
    ended = np.zeros(num_envs, dtype=bool)
    for step in range(70):
        if step in resets:
            assert step not in (30, 35) or ended.sum() == 2, ended  # autoresets pending
            mask, seed = resets[step]
            options = {"reset_mask": np.array(mask)}
            ours, _ = vector.reset(seed=seed, options=dict(options))
            theirs, _ = sync.reset(seed=seed, options=dict(options))
            np.testing.assert_array_equal(ours, theirs)
        actions = rng.uniform(-0.6, 0.6, (num_envs, high.size)) * high
        ours_step = vector.step(actions)
        theirs_step = sync.step(actions)
        for mine, expected in zip(ours_step[:4], theirs_step[:4], strict=True):
            np.testing.assert_array_equal(mine, expected)
        ended = theirs_step[2] | theirs_step[3]
    options = {"reset_mask": np.array([True, False, False, False])}
    vector.reset(options=options)
    assert "reset_mask" in options  # the caller's options are not consumed
    with pytest.raises(TypeError, match="numpy array"):
        vector.reset(options={"reset_mask": [True] * num_envs})
    with pytest.raises(ValueError, match="shape"):
        vector.reset(options={"reset_mask": np.ones(3, dtype=bool)})
    with pytest.raises(TypeError, match="dtype"):
        vector.reset(options={"reset_mask": np.ones(num_envs)})
    with pytest.raises(ValueError, match="at least one True"):
        vector.reset(options={"reset_mask": np.zeros(num_envs, dtype=bool)})
    with pytest.raises(ValueError, match="not used"):
        vector.reset(options={"reset_mask": np.ones(num_envs, dtype=bool), "x": 1})
    with pytest.raises(RuntimeError, match="reset"):
        SkelarmVectorEnv(2, scenario).reset(options={"reset_mask": np.ones(2, dtype=bool)})
    vector.close()
    sync.close()
