"""A metric set's declared metrics (`MetricSpec.metrics`) are the names it computes.

The declarations are what `skelarm study --plot` checks a name against before any run
and where plots and `skelarm run` take the units from: each built-in set that declares
is computed here on real runs of every task type it applies to, per run and batched,
so a declaration cannot drift from the code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import (
    ArmModel,
    Registry,
    RunBatch,
    StateLog,
    load_scenario,
    run_metrics,
    run_scenario,
)
from skelarm.scenario import task_from_log

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# One example per task type that a built-in metric set applies to.
BY_TASK_TYPE = {
    "reaching": "reach.toml",
    "multi_target_reaching": "multi_target.toml",
    "periodic_curve": "ellipse.toml",
    "trajectory_tracking": "track_recorded.toml",
    "joint_trajectory_tracking": "track_recorded_joints.toml",
}
DECLARING = ("reach", "tracking", "human_likeness")


def _batch(log: StateLog) -> RunBatch:
    """One run's log as a batch of one (the run axis last)."""
    return RunBatch(
        time=np.asarray(log.time)[:, None],
        q=log["q"][..., None],
        dq=log["dq"][..., None],
        tau=log["tau"][..., None],
        tip=log["tip"][..., None],
        models=[ArmModel.from_dict(log.geometry)],
    )


def test_the_built_in_sets_declare_their_metrics(plugins: Registry) -> None:
    for name in DECLARING:
        assert plugins.declared_metrics(name), name
        batched = plugins.batched_metric(name)
        if batched is not None:  # both records of a set declare the same
            assert batched.metrics == plugins.metrics[name].metrics, name


@pytest.mark.parametrize("task_type", sorted(BY_TASK_TYPE))
def test_each_declaring_set_computes_exactly_its_declared_metrics(
    plugins: Registry, task_type: str
) -> None:
    scenario = load_scenario(EXAMPLES / BY_TASK_TYPE[task_type], registry=plugins)
    assert scenario.task.type == task_type
    log = run_scenario(scenario, duration=0.3)
    computed = run_metrics(log, registry=plugins)
    applying = [spec.name for spec in plugins.metrics_for(task_type)]
    assert applying and set(computed) == set(applying)
    task = task_from_log(log, registry=plugins)
    assert task is not None
    for name in applying:
        declared = plugins.declared_metrics(name)
        if declared is None:
            continue
        # The names, in the order computed (the order `skelarm run` lists them in).
        assert list(computed[name]) == list(declared), name
        batched = plugins.batched_metric(name)
        if batched is not None:
            assert list(batched.compute(_batch(log), [task])) == list(declared), name


def test_every_declaring_set_is_checked_on_a_task_type(plugins: Registry) -> None:
    declaring = {name for name in plugins.metrics if plugins.declared_metrics(name) is not None}
    assert declaring == set(DECLARING)
    for name in declaring:
        kinds = plugins.metrics[name].task_types
        assert kinds is not None and set(kinds) <= set(BY_TASK_TYPE), name


def test_skelarm_run_prints_the_declared_units_and_json_the_numbers_alone(
    plugins: Registry, skelarm_cli: Any
) -> None:
    path = EXAMPLES / "reach.toml"
    text = skelarm_cli("run", path, "--duration", "0.3")
    assert text.exit_code == 0, text.stderr
    lines = text.stdout.splitlines()
    rows = dict(line.split(None, 1) for line in lines[lines.index("metrics") + 1 :])
    value, unit = rows["reach.final_tip_error"].split()
    assert unit == "m" and float(value) > 0
    assert rows["reach.peak_tip_speed"].endswith(" m/s")
    assert rows["human_likeness.peak_initial_acceleration"].endswith(" m/s²")
    assert rows["reach.reached"] in ("true", "false")  # a boolean: no unit
    assert len(rows["reach.path_length_ratio"].split()) == 1  # a ratio: none
    result = skelarm_cli("run", path, "--duration", "0.3", "--json")
    assert result.exit_code == 0, result.stderr
    metrics = json.loads(result.stdout)["metrics"]
    assert isinstance(metrics["reach"]["final_tip_error"], float)
    assert float(value) == pytest.approx(metrics["reach"]["final_tip_error"], rel=1e-5)
