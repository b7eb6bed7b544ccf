"""Starts drawn in compiled code equal the documented draws of numpy's Generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm.examples import example_path
from skelarm_gym import SkelarmVectorEnv
from skelarm_gym.problem import MAX_TARGET_DRAWS, REACH_MARGIN, EnvProblem


def documented_start(problem: EnvProblem, rng: np.random.Generator):
    """The start docs/gym.md describes, drawn with the Generator's own methods."""
    model = problem.scenario.skeleton.model
    lo, hi = np.asarray(model.limits, dtype=np.float64).T
    q = problem.q0.copy()
    if problem.pose_noise > 0:
        noise = rng.uniform(-problem.pose_noise, problem.pose_noise, problem.num_joints)
        degrees = np.clip(np.rad2deg(problem.q0) + noise, np.rad2deg(lo), np.rad2deg(hi))
        q = np.clip(np.deg2rad(degrees), lo, hi)
    target = None if problem.target0 is None else problem.target0.copy()
    if target is not None and problem.target_radius > 0:
        for _ in range(MAX_TARGET_DRAWS):
            radius = problem.target_radius * math.sqrt(rng.uniform())
            angle = 2.0 * math.pi * rng.uniform()
            x = target[0] + radius * math.cos(angle)
            y = target[1] + radius * math.sin(angle)
            if math.hypot(x - model.base_length, y) <= REACH_MARGIN * model.reach:
                target = np.array([x, y])
                break
    return q, target


@pytest.mark.parametrize(
    ("scenario", "options"),
    [
        ("reach.toml", {}),
        # Wide ranges: offsets clipped at the limits, targets drawn again beyond the reach.
        ("reach.toml", {"pose_noise": 60.0, "target_radius": 2.0}),
        ("reach_four_joint.toml", {"pose_noise": 200.0, "target_radius": 1.0}),
        ("ellipse.toml", {}),  # a moving target: only the pose is drawn
        ("reach.toml", {"pose_noise": 0.0, "target_radius": 0.0}),  # the scenario's start
    ],
)
def test_compiled_starts_draw_what_the_generator_methods_draw(scenario, options):
    problem = EnvProblem.from_scenario(str(example_path(scenario)), **options)
    for seed in range(300):
        ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        start = problem.sample_start(ours)
        q, target = documented_start(problem, theirs)
        np.testing.assert_array_equal(start.q, q)
        if target is None:
            assert start.target is None
        else:
            np.testing.assert_array_equal(start.target, target)
        assert ours.random() == theirs.random()  # the stream consumed alike


def test_compiled_starts_use_any_bit_generator():
    problem = EnvProblem.from_scenario(str(example_path("reach.toml")), target_radius=0.5)
    for bits in (np.random.MT19937, np.random.Philox, np.random.SFC64):
        start = problem.sample_start(np.random.Generator(bits(5)))
        q, target = documented_start(problem, np.random.Generator(bits(5)))
        np.testing.assert_array_equal(start.q, q)
        np.testing.assert_array_equal(start.target, target)


def test_vector_env_restarts_sub_envs_with_their_own_generators():
    envs = SkelarmVectorEnv(3, str(example_path("reach.toml")), target_radius=0.3)
    obs, _ = envs.reset(seed=11)
    problem = envs.problem
    for i in range(3):
        q, target = documented_start(problem, np.random.default_rng(11 + i))
        np.testing.assert_array_equal(envs.q[i], q)
        np.testing.assert_array_equal(obs[i, 8:10], target)
