"""End to end: the example override files on examples/reach.toml, re-runs and metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import skelarm_ctrl_reaching.plugin as reaching_plugin
import skelarm_tasks_reaching.plugin as tasks_plugin
from skelarm import Registry, compare_logs, load_scenario, rerun_log, run_metrics, run_scenario

ROOT = Path(__file__).resolve().parents[3]
REACH = ROOT / "examples" / "reach.toml"
NAMES = (
    "virtual_spring_damper",
    "time_varying_stiffness",
    "online_shaping",
    "position_dependent_shaping",
    "adaptive_shaping",
)


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.from_plugins(tasks_plugin, reaching_plugin)


@pytest.mark.parametrize("name", NAMES)
def test_the_example_override_reaches_the_seed_target_and_reruns_bit_identically(name, registry):
    override = ROOT / "examples" / "controllers" / f"{name}.toml"
    scenario = load_scenario(REACH, controller=override, registry=registry)
    assert scenario.controller_type == name
    log = run_scenario(scenario)
    task = scenario.task
    assert np.linalg.norm(log["tip"][-1] - task.target) < task.tolerance
    assert compare_logs(log, rerun_log(log, registry=registry)) == []
    metrics = run_metrics(log, registry=registry)["human_likeness"]
    assert metrics["speed_peaks"] == 1
    assert metrics["path_straightness"] > 0.98
