"""Rendering through skelarm-gui's scene renderer (Qt offscreen in the tests)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("skelarm_gui")


def test_rgb_array_has_the_requested_size_and_draws_the_arm_and_target():
    env = gym.make("skelarm/Reach-v0", render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    background = image[0, 0]
    drawn = np.any(image != background, axis=-1)
    assert 0.01 < drawn.mean() < 0.6  # the arm, the target ring, the grid: not blank
    env.step(np.array([15.0, 3.0]))
    for _ in range(60):
        env.step(np.array([15.0, 3.0]))
    moved = env.render()
    assert np.any(moved != image)
    env.close()


def test_track_render_marks_the_moving_target():
    env = gym.make("skelarm/Track-v0", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(100):
        env.step(np.zeros(2))
    assert first.shape == (480, 480, 3)
    assert np.any(env.render() != first)


def test_human_mode_shows_a_window_and_returns_nothing():
    env = gym.make("skelarm/Reach-v0", render_mode="human", width=200, height=200)
    env.reset(seed=0)  # renders
    assert env.unwrapped._renderer.label.isVisible()
    assert env.render() is None
    env.close()
