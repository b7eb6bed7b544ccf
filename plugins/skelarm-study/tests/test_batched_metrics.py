"""Metrics of batched runs: one pass over a group's arrays, each run's values those of
`run_metrics(run_scenario(variant))`; plugins without a batched form fall back per run."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from skelarm import BatchedMetricSpec, MetricSpec, Registry
from skelarm.scenario import run_metrics, run_scenario
from skelarm_study import study_from_config
from skelarm_study.engine import run_chunk
from skelarm_study.metrics import _rows

PLUGINS = ("tasks_reaching", "ctrl_classic", "ctrl_reaching")


def _close(got: Any, expected: Any) -> bool:
    if isinstance(expected, float) and not isinstance(expected, bool):
        return isinstance(got, float) and (got == expected or abs(got - expected) <= 1e-12)
    return type(got) is type(expected) and got == expected


def _study(base: dict[str, Any], **blocks: Any) -> Any:
    return study_from_config({"scenario": base, **blocks}, source="s.toml")


def _assert_rows_hold_single_run_metrics(study: Any) -> list[dict[str, Any]]:
    rows = run_chunk(study, list(range(len(study))), batched=True)
    for run, row in enumerate(rows):
        assert row["status"] == "ok"
        expected = run_metrics(run_scenario(study.scenario(run)))
        assert set(expected) == {"reach", "human_likeness"}
        for group, metrics in expected.items():
            for name, value in metrics.items():
                got = row[f"{group}.{name}"]
                assert _close(got, value), (run, f"{group}.{name}", got, value)
    return rows


def test_batched_reach_and_human_likeness_equal_every_single_run(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry = skelarm_registry(*PLUGINS)
    assert registry.batched_metric("reach") is not None
    assert registry.batched_metric("human_likeness") is not None
    study = _study(
        base,
        grid={
            "controller.type": ["computed_torque", "joint_pd", "virtual_spring_damper"],
            "task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]],
        },
        zip={  # one step count: one group whose arms have different time axes
            "simulator.dt": [0.002, 0.003],
            "task.duration": [0.2, 0.3],
            "skeleton.link.2.length": [0.8, 0.7],
        },
    )
    rows = _assert_rows_hold_single_run_metrics(study)
    assert any(row["reach.reached"] for row in rows)
    assert any(row["reach.reached"] is False for row in rows)


def test_batched_metrics_of_a_three_joint_arm(skelarm_registry: Any, base: dict[str, Any]) -> None:
    skelarm_registry(*PLUGINS)
    base["skeleton"]["link"][1]["length"] = 0.5
    base["skeleton"]["link"].append(
        {"length": 0.4, "mass": 0.5, "inertia": 0.02, "com": [0.2, 0.0]}
    )
    base["initial"]["q"] = [30.0, 40.0, 30.0]
    study = _study(
        base,
        grid={
            "controller.type": ["computed_torque", "virtual_spring_damper"],
            "task.target.pos": [[0.9, 0.9], [0.6, 1.1]],
        },
    )
    _assert_rows_hold_single_run_metrics(study)


def test_batched_metrics_without_a_tolerance_or_a_motion(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    skelarm_registry(*PLUGINS)
    del base["task"]["target"]["tolerance"]
    base["task"]["target"]["pos"] = [0.55, 1.21]
    study = _study(base, grid={"controller.kp": [0.0, 200.0], "controller.kd": [0.0, 30.0]})
    rows = _assert_rows_hold_single_run_metrics(study)
    assert all(row["reach.reached"] is None for row in rows)


def test_metric_sets_without_a_batched_form_and_failing_batched_forms_run_per_run(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry(*PLUGINS)
    registry.register(
        MetricSpec("effort", lambda log, task: {"mean_abs_tau": float(np.abs(log["tau"]).mean())})
    )

    def broken(batch: Any, tasks: Any) -> Any:
        raise RuntimeError("no batch today")

    registry.register(BatchedMetricSpec("human_likeness", broken))
    study = _study(base, grid={"controller.kp": [100.0, 300.0]})
    rows = run_chunk(study, [0, 1], batched=True)
    for run, row in enumerate(rows):
        expected = run_metrics(run_scenario(study.scenario(run)))
        assert expected["effort"]["mean_abs_tau"] == row["effort.mean_abs_tau"]
        for name, value in expected["human_likeness"].items():
            assert row[f"human_likeness.{name}"] == value  # the per-run form: exact


def test_a_failing_metric_plugin_is_the_run_status_batched_or_not(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic")

    def fails(log: Any, task: Any) -> Any:
        raise ValueError("bad metric")

    registry.register(MetricSpec("bad", fails))
    study = _study(base, grid={"controller.kp": [100.0, 300.0]})
    for batched in (True, False):
        rows = run_chunk(study, [0, 1], batched=batched)
        for row in rows:
            assert row["status"] == "error: a metric plugin failed: ValueError: bad metric"
            assert not any(name.startswith("reach.") for name in row)
            assert math.isfinite(row["final.q1"])


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_a_diverged_arm_leaves_the_batched_metrics_of_the_others(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    skelarm_registry(*PLUGINS)
    base["simulator"]["enforce_limits"] = False
    study = _study(base, grid={"controller.kp": [1e300, 200.0, 150.0]})
    rows = run_chunk(study, [0, 1, 2], batched=True)
    assert rows[0]["status"].startswith("diverged at t = ")
    assert not any(name.startswith("reach.") for name in rows[0])
    for run in (1, 2):
        expected = run_metrics(run_scenario(study.scenario(run)))
        for group, metrics in expected.items():
            for name, value in metrics.items():
                assert _close(rows[run][f"{group}.{name}"], value)


def test_batched_metrics_shared_out_over_threads_are_each_runs_own(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    from skelarm_ctrl_reaching import metrics as likeness
    from skelarm_tasks_reaching import metrics as reach

    registry = skelarm_registry(*PLUGINS)
    base["task"]["duration"] = 0.04  # 20 steps: many runs, quickly
    study = _study(
        base,
        random={
            "samples": 300,  # ranges of several `GATHER` blocks each
            "seed": 4,
            "task.target.pos": {"uniform": [[0.45, 1.0], [0.7, 1.3]]},
            "controller.kp": {"uniform": [100.0, 400.0]},
        },
    )
    rows, over_runs, splits = {}, reach.over_runs, []
    for threads in (1, 3):  # 3: ranges of unequal length, each on a multiple of GATHER

        def split(pass_: Any, arguments: Any, runs: int, threads: int = threads) -> None:
            over_runs(pass_, arguments, runs, threads)
            splits.append((pass_, threads))  # it finished (a failure falls back per run)

        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(reach, "over_runs", split)
            patch.setattr(likeness, "over_runs", split)
            rows[threads] = run_chunk(
                study, list(range(len(study))), batched=True, registry=registry
            )
    # Each pass ran batched, each way.
    assert len(splits) == 4 and {t for _, t in splits} == {1, 3}
    assert rows[1] == rows[3]
    for run in (0, 31, 32, 150, 299):
        expected = run_metrics(run_scenario(study.scenario(run, registry=registry)))
        for group, metrics in expected.items():
            for name, value in metrics.items():
                got = rows[3][run][f"{group}.{name}"]
                assert _close(got, value), (run, f"{group}.{name}", got, value)


def test_a_batched_sets_rows_are_its_columns_made_plain_run_by_run() -> None:
    # Each run's {metric: plain value}, as `plain` makes each value: numpy scalars as
    # Python numbers, arrays and lists of them as lists; a set of no metric, {} each.
    values: dict[str, list[Any]] = {
        "a": [1.0, np.float64(2.5)],
        "b": [None, True],
        "c": [np.array([1.0, 2.0]), [np.int64(3)]],
        "d": [np.bool_(False), "x"],
    }
    rows = _rows(values, 2)
    assert rows == [
        {"a": 1.0, "b": None, "c": [1.0, 2.0], "d": False},
        {"a": 2.5, "b": True, "c": [3], "d": "x"},
    ]
    assert [type(rows[1]["a"]), type(rows[1]["c"][0]), type(rows[0]["d"])] == [float, int, bool]
    assert rows[0] is not rows[1]
    assert _rows({}, 3) == [{}, {}, {}]
