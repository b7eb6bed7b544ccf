"""The shipped tracking examples load, run and follow their paths; the reference log is reproducible."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import skelarm_ctrl_classic.plugin as classic
import skelarm_tasks_reaching.plugin as reaching
import skelarm_tasks_tracking.plugin as tracking
from skelarm import Registry, StateLog, load_scenario, run_metrics, run_scenario
from skelarm.testing import RegistryFactory

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture
def registry(skelarm_registry: RegistryFactory) -> Registry:
    return skelarm_registry(reaching, tracking, classic)


@pytest.mark.parametrize(
    ("name", "task_type", "max_error"),
    [
        ("ellipse.toml", "periodic_curve", 0.02),
        ("rose_four_joint.toml", "periodic_curve", 0.01),
        ("track_recorded.toml", "trajectory_tracking", 0.002),
        ("track_recorded_joints.toml", "joint_trajectory_tracking", 0.005),
    ],
)
def test_example_runs_and_stays_on_its_path(
    registry: Registry, name: str, task_type: str, max_error: float
) -> None:
    scenario = load_scenario(EXAMPLES / name, registry=registry)
    assert scenario.task.type == task_type
    log = run_scenario(scenario)
    metrics = run_metrics(log, registry=registry)["tracking"]
    assert metrics["max_tip_error"] < max_error


def test_shipped_reference_log_is_what_make_reference_writes(
    registry: Registry, tmp_path: Path
) -> None:
    spec = importlib.util.spec_from_file_location(
        "make_reference", EXAMPLES / "data" / "make_reference.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--output", str(tmp_path / "ref.sklog.npz")]) == 0
    made = StateLog.load(tmp_path / "ref.sklog.npz")
    shipped = StateLog.load(EXAMPLES / "data" / "reach_reference.sklog.npz")
    assert made.channels_equal(shipped)
    # The noise is there for the filters to remove: the raw tip path is rough.
    roughness = np.abs(np.diff(shipped["tip"], n=2, axis=0)).max()
    assert roughness > 1e-3
