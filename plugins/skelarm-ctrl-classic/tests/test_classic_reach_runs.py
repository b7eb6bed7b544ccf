"""End to end: the trackers on the example scenarios, reproduction, export and overrides."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skelarm import (
    Registry,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    run_scenario,
    scenario_from_config,
)
from skelarm.task import multi_target_specs, with_active_target
from skelarm_ctrl_classic import plugin
from skelarm_tasks_reaching import plugin as reaching_plugin

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
REACH = EXAMPLES / "reach.toml"
FOUR_JOINT = EXAMPLES / "reach_four_joint.toml"
CONTROLLERS = EXAMPLES / "controllers"


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.from_plugins(reaching_plugin, plugin)


def minimum_jerk_path(start: np.ndarray, target: np.ndarray, t: np.ndarray, T: float) -> np.ndarray:
    """The planned tip path, written out independently of the plugin's schedule code."""
    u = np.clip(t / T, 0.0, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    return start + s[:, None] * (target - start)


def test_computed_torque_ends_the_seed_reach_within_a_millimetre(registry: Registry) -> None:
    log = run_scenario(load_scenario(REACH, registry=registry))
    assert np.linalg.norm(log["tip"][-1] - [0.55, 1.21]) < 1e-3


def test_computed_torque_tracks_the_planned_path_within_a_millimetre(registry: Registry) -> None:
    scenario = load_scenario(REACH, registry=registry)
    log = run_scenario(scenario)
    planned = minimum_jerk_path(scenario.skeleton.tip, np.array([0.55, 1.21]), log.time, 2.0)
    deviation = np.linalg.norm(log["tip"] - planned, axis=1)
    assert deviation.max() < 1e-3


@pytest.mark.parametrize("kind", ["inverse_dynamics_pd", "computed_torque"])
def test_model_based_trackers_compensate_the_simulators_gravity(
    registry: Registry, kind: str
) -> None:
    scenario = load_scenario(REACH, controller={"type": kind}, registry=registry)
    config = scenario.config | {"simulator": {"dt": 0.002, "gravity": [0.0, -9.81]}}
    log = run_scenario(scenario_from_config(config, registry=registry))
    assert np.linalg.norm(log["tip"][-1] - [0.55, 1.21]) < 1e-3


def test_joint_pd_sags_under_gravity_it_does_not_model(registry: Registry) -> None:
    base = load_scenario(REACH, controller={"type": "joint_pd"}, registry=registry).config
    flat = run_scenario(scenario_from_config(base, registry=registry))
    vertical = run_scenario(
        scenario_from_config(base | {"simulator": {"gravity": [0.0, -9.81]}}, registry=registry)
    )
    # Steady-state error of PD against gravity: g(q)/kp, a few mrad at the shoulder.
    assert np.abs(vertical["error"][-1]).max() > 10 * np.abs(flat["error"][-1]).max()


@pytest.mark.parametrize(
    "override",
    [
        None,
        CONTROLLERS / "joint_pd_four_joint.toml",
        CONTROLLERS / "inverse_dynamics_pd_four_joint.toml",
    ],
    ids=["computed_torque", "joint_pd", "inverse_dynamics_pd"],
)
def test_every_tracker_reaches_with_the_four_joint_arm_inside_its_limits(
    registry: Registry, override: Path | None
) -> None:
    scenario = load_scenario(FOUR_JOINT, controller=override, registry=registry)
    log = run_scenario(scenario)
    limits = scenario.skeleton.model.limits
    q = log["q"]
    # Strictly inside: the hard stops (which would clip) never come into play.
    assert np.all(q > limits[:, 0]) and np.all(q < limits[:, 1])
    assert np.linalg.norm(log["tip"][-1] - [0.2, 0.85]) < 0.01  # the target's tolerance


@pytest.mark.parametrize(
    "controller",
    ["joint_pd.toml", "inverse_dynamics_pd.toml", "computed_torque.toml"],
)
def test_rerun_log_reproduces_each_tracker_bit_for_bit(registry: Registry, controller: str) -> None:
    log = run_scenario(load_scenario(REACH, controller=CONTROLLERS / controller, registry=registry))
    assert compare_logs(log, rerun_log(log, registry=registry)) == []


def test_exported_config_reruns_identically(registry: Registry, tmp_path: Path) -> None:
    log = run_scenario(load_scenario(FOUR_JOINT, registry=registry))
    exported = export_scenario_toml(log, tmp_path / "edited.toml")
    again = run_scenario(load_scenario(exported, registry=registry))
    assert compare_logs(log, again) == []


def test_override_files_end_up_in_the_embedded_config(registry: Registry) -> None:
    scenario = load_scenario(
        REACH,
        controller=CONTROLLERS / "joint_pd.toml",
        task=EXAMPLES / "tasks" / "slow_cubic.toml",
        pose=[30.0, 60.0],
        registry=registry,
    )
    config = run_scenario(scenario).extra["source_config"]
    assert config["controller"] == {"type": "joint_pd", "kp": 300.0, "kd": 40.0}
    assert config["task"]["schedule"] == "cubic" and config["task"]["duration"] == 3.0
    assert config["task"]["target"]["pos"] == [0.55, 1.21]  # kept from the base file
    assert config["initial"]["q"] == [30.0, 60.0]


def test_multi_target_example_reaches_each_target(registry: Registry) -> None:
    scenario = load_scenario(EXAMPLES / "multi_target.toml", registry=registry)
    assert scenario.task is not None
    targets = multi_target_specs(scenario.task)
    for index, target in enumerate(targets):
        config = with_active_target(scenario.config, index)
        log = run_scenario(scenario_from_config(config, registry=registry))
        assert np.linalg.norm(log["tip"][-1] - target.pos) < 1e-3
