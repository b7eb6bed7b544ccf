"""Tests of the example plugin, written the way a plugin author would.

``skelarm.testing`` (enabled in pyproject.toml with ``-p skelarm.testing``) gives each
test an empty plugin registry; ``skelarm_registry(plugin)`` installs exactly this
plugin, so the tests never depend on what else is installed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import skelarm_example_gravity_comp.plugin as plugin

import skelarm

SCENARIO = Path(__file__).resolve().parents[1] / "scenario.toml"


@pytest.fixture
def registry(skelarm_registry):
    return skelarm_registry(plugin)


def test_holds_a_pose_under_gravity_without_moving(registry):
    log = skelarm.run_scenario(skelarm.load_scenario(SCENARIO))
    # At rest on the reference, τ = g(q) cancels gravity exactly: nothing moves.
    np.testing.assert_allclose(log["q"], np.broadcast_to(log["q"][0], log["q"].shape), atol=1e-9)
    np.testing.assert_allclose(log["gravity_torque"][0], log["tau"][0])


def test_drives_the_arm_to_a_new_pose(registry):
    scenario = skelarm.load_scenario(SCENARIO, task={"pose": [60.0, 10.0]})
    log = skelarm.run_scenario(scenario)
    start, final = np.abs(log["error"][0]), np.abs(log["error"][-1])
    assert np.all(final < 0.01 * start)


def test_a_negative_gain_names_its_key(registry):
    with pytest.raises(skelarm.ConfigError, match=r"\[controller\]\.kp must be >= 0"):
        skelarm.load_scenario(SCENARIO, controller={"kp": -1.0})


def test_a_pose_of_the_wrong_length_names_its_key(registry):
    with pytest.raises(skelarm.ConfigError, match=r"\[task\]\.pose needs 2 values"):
        skelarm.load_scenario(SCENARIO, task={"pose": [1.0, 2.0, 3.0]})


def test_skelarm_plugins_lists_the_controller(registry, skelarm_cli):
    result = skelarm_cli("plugins", "--json")
    assert result.exit_code == 0
    (info,) = json.loads(result.stdout)
    assert info["provides"]["controller"] == ["gravity_comp_pd"]
    assert info["provides"]["task type"] == ["hold_pose"]
