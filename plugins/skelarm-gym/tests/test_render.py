"""Rendering through skelarm-gui's scene renderer (Qt offscreen in the tests)."""

from __future__ import annotations

import os
import subprocess
import sys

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


def _run_without_a_display(script):
    """``script`` in a fresh interpreter with no display and no Qt platform chosen."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM")
    }
    return subprocess.run(
        [sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300
    )


def test_human_mode_without_a_display_is_a_clear_error_at_make(tmp_path):
    script = tmp_path / "human.py"
    script.write_text(
        "import gymnasium as gym, skelarm_gym\n"
        "from skelarm_gui.scene import DisplayUnavailable\n"
        "try:\n"
        "    gym.make('skelarm/Reach-v0', render_mode='human')\n"
        "except DisplayUnavailable as exc:\n"
        "    print('refused:', exc)\n"
    )
    done = _run_without_a_display(script)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("refused:") and "display" in done.stdout.lower()


def test_rgb_array_without_a_display_draws_offscreen(tmp_path):
    # A headless training machine: no DISPLAY and no QT_QPA_PLATFORM chosen. Qt would
    # abort the process (SIGABRT) creating its application on the X11 plugin.
    script = tmp_path / "headless.py"
    script.write_text(
        "import gymnasium as gym, skelarm_gym\n"
        "env = gym.make('skelarm/Reach-v0', render_mode='rgb_array', width=64, height=48)\n"
        "env.reset(seed=0)\n"
        "print(env.render().shape)\n"
    )
    done = _run_without_a_display(script)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(48, 64, 3)"


def test_the_episode_log_replays_in_the_player_with_the_episodes_target(qtbot):
    from skelarm_gui.player import PlayerWindow

    env = gym.make("skelarm/Reach-v0").unwrapped
    env.reset(seed=9)
    for _ in range(30):
        env.step(np.array([4.0, -1.0]))
    log = env.log
    window = PlayerWindow(log, autoplay=False)
    qtbot.addWidget(window)
    playback = window.playback
    assert playback.overlay_note is None
    assert playback.overlay.targets[0].pos == tuple(env.target)
    window.slider.setValue(30)
    np.testing.assert_array_equal(window.view.scene().points, log.skeleton(30).points)
