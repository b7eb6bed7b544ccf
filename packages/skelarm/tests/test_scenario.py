"""Scenarios end to end through a test plugin: load → run → log → re-run / export.

The test plugin (``skelarm_testplugin.py``) registers a task type and controllers
in-process, so these tests pin the kernel's scenario layer without any real plugin.
"""

from __future__ import annotations

import tempfile
import tomllib
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skelarm import (
    ConfigError,
    Controller,
    Registry,
    SimulationError,
    StateLog,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    run_metrics,
    run_scenario,
    scenario_from_config,
)
from skelarm.scenario import rerun_differences

MakeConfig = Callable[..., dict[str, Any]]


# -- one run -------------------------------------------------------------------------------
def test_a_run_through_a_plugin_task_and_controller_logs_every_frame(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    scenario = scenario_from_config(make_config(), source="s.toml")
    log = run_scenario(scenario)
    assert len(log) == round(0.2 / 0.002) + 1
    assert log.channels == ("time", "q", "dq", "tau", "tip", "q_ref", "error")
    np.testing.assert_array_equal(log.time, np.arange(len(log)) * 0.002)
    np.testing.assert_allclose(log["q"][0], np.deg2rad([10.0, 20.0]))
    # The logged reference is the task's: the quintic ends exactly on the goal.
    np.testing.assert_allclose(log["q_ref"][-1], np.deg2rad([30.0, 40.0]), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(log["error"], log["q_ref"] - log["q"])


def test_a_run_embeds_the_config_the_run_settings_and_provenance(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    config = make_config()
    log = run_scenario(scenario_from_config(config, source="s.toml"), duration=0.1)
    assert log.extra["source_config"] == config
    run = log.extra["run"]
    assert (run["duration"], run["dt"], run["steps"]) == (0.1, 0.002, 50)
    assert run["controller_type"] == "pd_test" and run["task_type"] == "goal_pose"
    assert run["scenario_file"] == "s.toml"
    assert log.extra["provenance"]["plugins"] == {"skelarm_testplugin": "unknown"}
    assert "numpy" in log.extra["provenance"]


def test_run_metrics_computes_the_task_types_metric_sets(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    log = run_scenario(scenario_from_config(make_config()))
    final_error = np.rad2deg(np.max(np.abs(np.deg2rad([30.0, 40.0]) - log["q"][-1])))
    assert run_metrics(log) == {"goal_metrics": {"final_error_deg": pytest.approx(final_error)}}


def test_a_diverging_run_keeps_the_frames_recorded_before_it(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    config = make_config(controller={"type": "diverge_test", "at": 0.01})
    with pytest.raises(SimulationError) as caught:
        run_scenario(scenario_from_config(config))
    # Frames at t = 0, 2, 4, 6, 8 ms; the NaN torque at 10 ms is never recorded.
    assert len(caught.value.log) == 5
    assert caught.value.log.extra["run"]["controller_type"] == "diverge_test"


# -- overrides ------------------------------------------------------------------------------
def test_an_override_of_another_type_replaces_the_whole_controller_table(
    plugin_registry: Registry, scenario_file: Path
) -> None:
    scenario = load_scenario(scenario_file, controller={"type": "spring_test", "k": 50.0})
    assert scenario.controller_config == {"type": "spring_test", "k": 50.0}


def test_an_override_replaces_the_table_keeping_only_the_base_type(
    plugin_registry: Registry, scenario_file: Path
) -> None:
    scenario = load_scenario(scenario_file, controller={"kd": 9.0})
    # kp is not carried over from the base table: the controller's default applies.
    assert scenario.controller_config == {"type": "pd_test", "kd": 9.0}


def test_pose_wins_over_an_initial_file_which_wins_over_the_scenario(
    plugin_registry: Registry, scenario_file: Path, write_toml: Callable[..., Path]
) -> None:
    initial = write_toml("initial.toml", {"initial": {"q": [5.0, 6.0]}})
    from_file = load_scenario(scenario_file, initial=initial)
    np.testing.assert_allclose(from_file.skeleton.q, np.deg2rad([5.0, 6.0]))
    posed = load_scenario(scenario_file, initial=initial, pose=[-20.0, 45.0])
    np.testing.assert_allclose(posed.skeleton.q, np.deg2rad([-20.0, 45.0]))


# -- reproduction -------------------------------------------------------------------------------
def _arm_config(
    masses: list[float],
    lengths: list[float],
    gravity: float,
    controller: dict[str, Any],
    task: dict[str, Any],
) -> dict[str, Any]:
    links = [
        {"length": length, "mass": mass, "inertia": mass * length**2 / 12, "com": [length / 2, 0.0]}
        for length, mass in zip(lengths, masses, strict=True)
    ]
    return {
        "skeleton": {"link": links},
        "initial": {"q": [15.0] * len(links)},
        "task": task,
        "simulator": {"gravity": [0.0, -gravity]},
        "controller": controller,
    }


@st.composite
def _runs(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(1, 3))
    floats = st.floats(0.2, 2.0)
    lengths = draw(st.lists(st.floats(0.1, 0.6), min_size=n, max_size=n))
    masses = draw(st.lists(floats, min_size=n, max_size=n))
    duration = draw(st.sampled_from([0.02, 0.05, 0.1]))
    task: dict[str, Any] = {"type": "goal_pose", "duration": duration}
    if draw(st.booleans()):
        goal = draw(st.lists(st.floats(-90.0, 90.0), min_size=n, max_size=n))
        task["goal"] = goal
        controller = {
            "type": "pd_test",
            "kp": draw(st.floats(0.0, 200.0)),
            "kd": draw(st.lists(st.floats(0.0, 20.0), min_size=n, max_size=n)),
        }
    else:
        task["target"] = [draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))]
        controller = {
            "type": "spring_test",
            "k": draw(st.floats(0.0, 300.0)),
            "d": draw(st.floats(0.0, 30.0)),
        }
    gravity = draw(st.sampled_from([0.0, 9.81]))
    config = _arm_config(masses, lengths, gravity, controller, task)
    config["simulator"]["dt"] = draw(st.sampled_from([0.001, 0.002, 0.005]))
    return config


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=_runs())
def test_rerun_of_a_saved_log_is_bit_identical_for_deterministic_controllers(
    testplugin: ModuleType, config: dict[str, Any]
) -> None:
    registry = Registry.from_plugins(testplugin, strict=True)
    try:
        log = run_scenario(scenario_from_config(config, registry=registry))
    except SimulationError as diverged:
        # A random stiff gain may blow up: then the re-run must blow up identically.
        with pytest.raises(SimulationError) as again:
            run_scenario(scenario_from_config(config, registry=registry))
        assert (again.value.step, again.value.quantity) == (diverged.step, diverged.quantity)
        assert diverged.log.channels_equal(again.value.log)
        return
    with tempfile.TemporaryDirectory() as tmp:
        saved = StateLog.load(log.save(Path(tmp) / "run.sklog.npz"))
    again = rerun_log(saved, registry=registry)
    assert compare_logs(log, again) == []
    for name in log.channels:
        assert log[name].tobytes() == again[name].tobytes()


def test_export_then_load_then_run_reproduces_the_run(
    plugin_registry: Registry, scenario_file: Path, tmp_path: Path
) -> None:
    log = run_scenario(load_scenario(scenario_file), dt=0.001)
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    again = run_scenario(load_scenario(exported))
    assert len(again) == 201
    assert compare_logs(log, again) == []


def test_export_reproduces_a_run_whose_length_was_overridden(
    plugin_registry: Registry, scenario_file: Path, tmp_path: Path
) -> None:
    log = run_scenario(load_scenario(scenario_file), duration=0.1)
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    assert compare_logs(log, run_scenario(load_scenario(exported))) == []


def test_an_edited_export_changes_the_run(
    plugin_registry: Registry, scenario_file: Path, tmp_path: Path
) -> None:
    log = run_scenario(load_scenario(scenario_file))
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    config = tomllib.loads(exported.read_text(encoding="utf-8"))
    config["controller"]["kp"] = 400.0
    exported.write_text(tomli_w.dumps(config), encoding="utf-8")
    edited = run_scenario(load_scenario(exported))
    differences = compare_logs(log, edited)
    assert any("'tau'" in line for line in differences)
    assert not np.array_equal(log["q"][-1], edited["q"][-1])


def test_compare_logs_names_the_first_differing_frame_and_a_one_sided_nan() -> None:
    # Frames 1-2 are NaN in both (equal, bit-for-bit semantics); frame 3 is NaN on one
    # side only, frame 4 differs by 0.5. The report used to say frame 1 and "max |Δ| = 0".
    a = np.array([[0.0], [np.nan], [np.nan], [1.0], [2.0]])
    b = np.array([[0.0], [np.nan], [np.nan], [np.nan], [2.5]])
    first = StateLog.from_channels({"q": a})
    second = StateLog.from_channels({"q": b})
    assert compare_logs(first, second) == [
        "channel 'q' differs from frame 3 (max |Δ| = a NaN against a number)"
    ]
    b[3] = 1.0
    assert compare_logs(first, StateLog.from_channels({"q": b})) == [
        "channel 'q' differs from frame 4 (max |Δ| = 0.5)"
    ]
    assert compare_logs(first, StateLog.from_channels({"q": b}), rtol=1e-6, atol=0.6) == []
    assert compare_logs(first, StateLog.from_channels({"q": a.copy()})) == []


def test_volatile_channels_are_skipped_when_checking_a_rerun(
    plugin_registry: Registry, make_config: MakeConfig
) -> None:
    log = run_scenario(scenario_from_config(make_config(controller={"type": "volatile_test"})))
    assert log.extra["run"]["volatile_channels"] == ["wall_time"]
    again = rerun_log(log)
    assert any("'wall_time'" in line for line in compare_logs(log, again))
    assert rerun_differences(log, again) == []


def test_a_programmatic_controller_cannot_be_rerun_or_exported(
    plugin_registry: Registry, make_config: MakeConfig, tmp_path: Path
) -> None:
    class Limp(Controller):
        def control(self, t: float, skeleton: Any) -> np.ndarray:
            return np.zeros(skeleton.num_joints)

    log = run_scenario(scenario_from_config(make_config()), controller=Limp())
    assert "controller" not in log.extra["source_config"]
    with pytest.raises(ConfigError, match="programmatic controller"):
        rerun_log(log)
    with pytest.raises(ConfigError, match="programmatic controller"):
        export_scenario_toml(log, tmp_path / "x.toml")


def test_a_log_without_an_embedded_config_cannot_be_rerun(plugin_registry: Registry) -> None:
    log = StateLog.from_channels({"time": np.zeros(1), "q": np.zeros((1, 2))})
    with pytest.raises(ConfigError, match="no embedded scenario config"):
        rerun_log(log)
