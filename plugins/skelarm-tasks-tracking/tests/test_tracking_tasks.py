"""The three task types end to end: scenarios load, run, re-run and export as specified."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import skelarm_ctrl_classic.plugin as classic
import skelarm_tasks_reaching.plugin as reaching
import skelarm_tasks_tracking.plugin as tracking
from skelarm import (
    ConfigError,
    CurveSpec,
    Registry,
    StateLog,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    run_metrics,
    run_scenario,
    scenario_from_config,
    tip_position,
)
from skelarm.testing import RegistryFactory

TWO_LINK = {
    "base_length": 0.0,
    "link": [
        {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0]},
        {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.0]},
    ],
}
COMPUTED_TORQUE = {"type": "computed_torque", "kp": 200.0, "kd": 30.0}


@pytest.fixture
def registry(skelarm_registry: RegistryFactory) -> Registry:
    return skelarm_registry(reaching, tracking, classic)


def _config(task: dict[str, Any], q: list[float] | None = None) -> dict[str, Any]:
    return {
        "skeleton": copy.deepcopy(TWO_LINK),
        "initial": {"q": q or [20.0, 60.0]},
        "task": task,
        "simulator": {"dt": 0.002},
        "controller": dict(COMPUTED_TORQUE),
    }


def _write_scenario(path: Path, config: dict[str, Any]) -> Path:
    import tomli_w

    path.write_text(tomli_w.dumps(config))
    return path


CIRCLE = {
    "type": "periodic_curve",
    "curve": "circle",
    "radius": 0.25,
    "center": [0.9, 0.6],
    "period": 2.0,
    "start": "on_path",
}


# --------------------------------------------------------------------------------------
# periodic_curve
# --------------------------------------------------------------------------------------
def test_circle_traced_by_computed_torque_stays_within_2cm_of_the_circle(
    registry: Registry,
) -> None:
    log = run_scenario(scenario_from_config(_config(CIRCLE), registry=registry))
    distance_from_circle = np.abs(np.linalg.norm(log["tip"] - [0.9, 0.6], axis=-1) - 0.25)
    assert np.max(distance_from_circle) < 0.02
    assert log.time[-1] == pytest.approx(2.0)


def test_circle_reference_goes_round_once_per_period_with_consistent_rates(
    registry: Registry,
) -> None:
    scenario = scenario_from_config(_config(CIRCLE), registry=registry)
    dt = 0.002
    reference = scenario.task.joint_reference(scenario.skeleton, dt)
    q = reference.value
    tips = tip_position(scenario.skeleton.model, q)
    angle = np.unwrap(np.arctan2(tips[:, 1] - 0.6, tips[:, 0] - 0.9))
    assert angle[-1] - angle[0] == pytest.approx(2.0 * math.pi, abs=1e-6)
    np.testing.assert_allclose(np.linalg.norm(tips - [0.9, 0.6], axis=-1), 0.25, atol=1e-9)
    # central differences of q_r agree with q̇_r, and of q̇_r with q̈_r
    np.testing.assert_allclose((q[2:] - q[:-2]) / (2 * dt), reference.rate[1:-1], atol=1e-4)
    np.testing.assert_allclose(
        (reference.rate[2:] - reference.rate[:-2]) / (2 * dt), reference.accel[1:-1], atol=1e-2
    )


def test_start_on_path_poses_the_tip_on_the_curves_first_point_moving_with_it(
    registry: Registry,
) -> None:
    on_path = scenario_from_config(_config(CIRCLE), registry=registry)
    np.testing.assert_allclose(on_path.skeleton.tip, [1.15, 0.6], atol=1e-9)
    # d/dt of c + R (cos θ, sin θ) at θ = 0 with θ = 2πt/T: R·2π/T·(0, 1).
    speed = 0.25 * 2.0 * np.pi / 2.0
    np.testing.assert_allclose(on_path.skeleton.tip_velocity, [0.0, speed], atol=1e-9)
    initial = scenario_from_config(_config({**CIRCLE, "start": "initial"}), registry=registry)
    np.testing.assert_allclose(np.rad2deg(initial.skeleton.q), [20.0, 60.0])


def test_periodic_duration_defaults_to_loops_times_period_and_an_explicit_one_wins(
    registry: Registry,
) -> None:
    task = {**CIRCLE, "period": 1.5, "loops": 3}
    assert scenario_from_config(_config(task), registry=registry).task.duration == pytest.approx(
        4.5
    )
    explicit = scenario_from_config(_config({**task, "duration": 2.0}), registry=registry)
    assert explicit.task.duration == 2.0


def test_without_a_period_the_curve_is_traced_loops_times_in_the_duration(
    registry: Registry,
) -> None:
    task = {k: v for k, v in CIRCLE.items() if k != "period"} | {"duration": 2.0, "loops": 2}
    scenario = scenario_from_config(_config(task), registry=registry)
    reference = scenario.task.joint_reference(scenario.skeleton, 0.002)
    tips = tip_position(scenario.skeleton.model, reference.value)
    angle = np.unwrap(np.arctan2(tips[:, 1] - 0.6, tips[:, 0] - 0.9))
    assert angle[-1] - angle[0] == pytest.approx(4.0 * math.pi, abs=1e-6)


def test_curve_phase_is_given_in_degrees(registry: Registry) -> None:
    scenario = scenario_from_config(_config({**CIRCLE, "phase": 90.0}), registry=registry)
    np.testing.assert_allclose(scenario.skeleton.tip, [0.9, 0.85], atol=1e-9)


def test_overlay_draws_the_whole_curve_closed(registry: Registry) -> None:
    scenario = scenario_from_config(_config(CIRCLE), registry=registry)
    overlay = registry.task_type("periodic_curve").overlay(scenario.task, scenario.skeleton)
    (path,) = overlay.paths
    assert path.closed
    np.testing.assert_allclose(np.linalg.norm(path.points - [0.9, 0.6], axis=-1), 0.25)


@pytest.mark.parametrize(
    ("change", "what"),
    [
        ({"curve": "square"}, "[task].curve is 'square'; valid: circle, ellipse"),
        ({"radius": "big"}, "[task].radius must be a number"),
        ({"width": 0.2}, "[task].width is not a key of periodic_curve"),
        ({"start": "anywhere"}, "[task].start is 'anywhere'; valid: initial, on_path"),
        ({"period": 0.0}, "[task].period must be > 0"),
        ({"curve": "rose", "k": 2.5, "radius": None}, "integer k"),
        ({"center": [5.0, 5.0]}, "[task].start is 'on_path', but the curve's first point"),
        # values that overflow: a traceback or "a bug in that plugin" before
        ({"period": 1e308, "loops": 2}, "[task].period × loops is not a finite duration"),
        ({"loops": 1e308}, "[task].period × loops is not a finite duration"),
        ({"curve": "ellipse", "radius": None, "a": 0.2, "b": 1e308}, "[task].curve its position"),
        ({"radius": 1e308, "start": "initial"}, "[task].curve its position"),
    ],
)
def test_bad_periodic_keys_are_reported_at_their_key(
    registry: Registry, change: dict[str, Any], what: str
) -> None:
    task = {k: v for k, v in {**CIRCLE, **change}.items() if v is not None}
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(_config(task), source="curve.toml", registry=registry)
    assert what in str(caught.value)
    assert str(caught.value).startswith("curve.toml: ")


def test_a_plugin_curve_is_available_to_periodic_curve(registry: Registry) -> None:
    def small_loop(theta: np.ndarray, *, size: float = 0.1) -> tuple[np.ndarray, ...]:
        c, s = np.cos(theta), np.sin(theta)
        return (
            size * np.stack([c, s], axis=-1),
            size * np.stack([-s, c], axis=-1),
            size * np.stack([-c, -s], axis=-1),
        )

    registry.register(CurveSpec("my_loop", small_loop, {"size": 0.1}))
    task = {"type": "periodic_curve", "curve": "my_loop", "size": 0.2, "center": [0.9, 0.6]}
    scenario = scenario_from_config(_config(task | {"start": "on_path"}), registry=registry)
    np.testing.assert_allclose(scenario.skeleton.tip, [1.1, 0.6], atol=1e-9)


# --------------------------------------------------------------------------------------
# Recorded references
# --------------------------------------------------------------------------------------
REACH_END = np.array([0.55, 1.21])


@pytest.fixture
def recorded_reach(registry: Registry, tmp_path: Path) -> Path:
    """A 1.5 s reach recorded at 100 Hz (reach 1.2 s, then hold), saved to a file."""
    task = {"type": "reaching", "target": REACH_END.tolist(), "duration": 1.2}
    run = run_scenario(
        scenario_from_config(_config(task, q=[34.4, 57.3]), registry=registry), duration=1.5
    )
    rows = slice(None, None, 5)
    log = StateLog.from_channels(
        {"time": run.time[rows], "q": run["q"][rows], "tip": run["tip"][rows]},
        geometry=run.geometry,
    )
    return log.save(tmp_path / "recorded.sklog.npz")


def _tracking_task(kind: str, **keys: Any) -> dict[str, Any]:
    return {"type": kind, "file": "recorded.sklog.npz", "start": "on_path", **keys}


@pytest.mark.parametrize("kind", ["trajectory_tracking", "joint_trajectory_tracking"])
@pytest.mark.parametrize(
    "keys",
    [{}, {"filter": {"kind": "savgol", "window": 9, "polyorder": 3}}, {"interpolator": "linear"}],
    ids=["plain", "savgol", "linear"],
)
def test_tracking_a_recorded_reach_ends_on_its_end_point(
    registry: Registry, recorded_reach: Path, kind: str, keys: dict[str, Any]
) -> None:
    path = _write_scenario(
        recorded_reach.parent / "track.toml", _config(_tracking_task(kind, **keys))
    )
    scenario = load_scenario(path, registry=registry)
    assert scenario.task.duration == pytest.approx(1.5)  # the reference's length
    log = run_scenario(scenario)
    recorded = StateLog.load(recorded_reach)
    assert np.linalg.norm(log["tip"][-1] - recorded["tip"][-1]) < 1e-3
    assert np.linalg.norm(log["tip"][-1] - REACH_END) < 2e-3


@pytest.mark.parametrize("kind", ["trajectory_tracking", "joint_trajectory_tracking"])
def test_start_on_path_poses_the_arm_at_the_recordings_first_point(
    registry: Registry, recorded_reach: Path, kind: str
) -> None:
    path = _write_scenario(recorded_reach.parent / "track.toml", _config(_tracking_task(kind)))
    scenario = load_scenario(path, registry=registry)
    recorded = StateLog.load(recorded_reach)
    np.testing.assert_allclose(scenario.skeleton.tip, recorded["tip"][0], atol=1e-9)


@pytest.mark.parametrize("kind", ["trajectory_tracking", "joint_trajectory_tracking"])
def test_rerun_after_deleting_the_reference_file_is_bit_identical(
    registry: Registry, recorded_reach: Path, tmp_path: Path, kind: str
) -> None:
    task = _tracking_task(kind, filter={"kind": "butterworth", "cutoff_hz": 5.0, "order": 2})
    path = _write_scenario(tmp_path / "track.toml", _config(task))
    run_path = run_scenario(load_scenario(path, registry=registry)).save(tmp_path / "run.sklog.npz")
    recorded_reach.unlink()
    log = StateLog.load(run_path)
    assert compare_logs(log, rerun_log(log, registry=registry)) == []
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    assert compare_logs(log, run_scenario(load_scenario(exported, registry=registry))) == []


def test_a_recording_is_read_once_per_version_of_its_file(
    registry: Registry, recorded_reach: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    import skelarm_tasks_tracking.tracking as module

    reads: list[Path] = []
    original = module.load_reference_log
    monkeypatch.setattr(module, "load_reference_log", lambda p: reads.append(p) or original(p))
    path = _write_scenario(
        recorded_reach.parent / "track.toml", _config(_tracking_task("trajectory_tracking"))
    )
    first = load_scenario(path, registry=registry).config["task"]["reference"]
    again = load_scenario(path, registry=registry).config["task"]["reference"]
    assert len(reads) == 1 and again == first
    # Rewritten (here: the tip moved 1 cm up), the file is read again.
    log = StateLog.load(recorded_reach)
    moved = StateLog.from_channels(
        {"time": log.time, "q": log["q"], "tip": log["tip"] + [0.0, 0.01]}, geometry=log.geometry
    )
    moved.save(recorded_reach)
    stat = recorded_reach.stat()
    os.utime(recorded_reach, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    changed = load_scenario(path, registry=registry).config["task"]["reference"]
    assert len(reads) == 2
    np.testing.assert_array_equal(changed["tip"], np.asarray(first["tip"]) + np.array([0.0, 0.01]))


def test_the_embedded_config_holds_the_samples_instead_of_the_file(
    registry: Registry, recorded_reach: Path
) -> None:
    path = _write_scenario(
        recorded_reach.parent / "track.toml", _config(_tracking_task("trajectory_tracking"))
    )
    table = load_scenario(path, registry=registry).config["task"]
    recorded = StateLog.load(recorded_reach)
    assert "file" not in table
    assert table["reference"]["source"] == "recorded.sklog.npz"
    np.testing.assert_array_equal(table["reference"]["time"], recorded.time)
    np.testing.assert_array_equal(table["reference"]["tip"], recorded["tip"])


def test_tracking_metrics_measure_the_distance_from_the_reference(
    registry: Registry, recorded_reach: Path
) -> None:
    path = _write_scenario(
        recorded_reach.parent / "track.toml", _config(_tracking_task("trajectory_tracking"))
    )
    log = run_scenario(load_scenario(path, registry=registry))
    metrics = run_metrics(log, registry=registry)["tracking"]
    assert 0.0 <= metrics["rms_tip_error"] <= metrics["max_tip_error"] < 0.01


def test_a_missing_reference_file_is_a_clear_error(registry: Registry, tmp_path: Path) -> None:
    path = _write_scenario(tmp_path / "track.toml", _config(_tracking_task("trajectory_tracking")))
    with pytest.raises(ConfigError) as caught:
        load_scenario(path, registry=registry)
    message = str(caught.value)
    assert message.startswith(f"{path}: [task].file file not found: ")
    assert "recorded.sklog.npz" in message


def test_joint_tracking_of_a_recording_with_another_joint_count_is_a_clear_error(
    registry: Registry, recorded_reach: Path
) -> None:
    config = _config(
        _tracking_task("joint_trajectory_tracking", start="initial"), q=[0.0, 0.0, 0.0]
    )
    config["skeleton"]["link"].append({"length": 0.2, "mass": 0.1, "inertia": 0.001})
    path = _write_scenario(recorded_reach.parent / "track.toml", config)
    with pytest.raises(ConfigError) as caught:
        load_scenario(path, registry=registry)
    assert "[task].file records 2 joint angles per sample" in str(caught.value)
    assert "the arm has 3 joints" in str(caught.value)


@pytest.mark.parametrize(
    ("keys", "what"),
    [
        ({"filter": {"kind": "savgol", "window": 8}}, "window must be an odd number"),
        ({"filter": {"kind": "lowpass", "cutoff_hz": 80.0}}, "below the Nyquist frequency 50 Hz"),
        ({"filter": {"kind": "butterworth", "cutoff_hz": 1e-9}}, "cutoff_hz is too low to filter"),
        ({"filter": {"kind": "lowpass", "cutoff_hz": 1e-320}}, "cutoff_hz is too low to filter"),
        ({"interpolator": "nearest"}, "[task].interpolator is 'nearest'"),
        ({"smoothing": 3}, "[task].smoothing is not a key of trajectory_tracking"),
    ],
)
def test_bad_tracking_keys_are_reported_at_their_key(
    registry: Registry, recorded_reach: Path, keys: dict[str, Any], what: str
) -> None:
    path = _write_scenario(
        recorded_reach.parent / "track.toml", _config(_tracking_task("trajectory_tracking", **keys))
    )
    with pytest.raises(ConfigError) as caught:
        load_scenario(path, registry=registry)
    assert str(caught.value).startswith(f"{path}: ")
    assert what in str(caught.value)


def test_a_hand_written_inline_reference_is_tracked(registry: Registry) -> None:
    times = np.linspace(0.0, 1.0, 21)
    tip = np.stack([0.9 + 0.1 * times, 0.6 + 0.05 * np.sin(math.pi * times)], axis=-1)
    task = {
        "type": "trajectory_tracking",
        "reference": {"time": times.tolist(), "tip": tip.tolist()},
    }
    scenario = scenario_from_config(_config(task | {"start": "on_path"}), registry=registry)
    log = run_scenario(scenario)
    assert np.linalg.norm(log["tip"][-1] - tip[-1]) < 1e-3


_GOOD_TIP = [[0.9, 0.6], [0.95, 0.62], [1.0, 0.6]]


@pytest.mark.parametrize(
    ("time", "tip", "message"),
    [
        (None, [[0.9, 0.6], [0.9, True], [1.0, 0.6]], "[task.reference.tip][1] must be a list of numbers, item 1 is True (bool)"),
        (None, [[0.9, 0.6], [0.9, "0.6"], [1.0, 0.6]], "[task.reference.tip][1] must be a list of numbers, item 1 is '0.6' (str)"),
        (None, [[0.9, 0.6], [0.9, math.nan], [1.0, 0.6]], "[task.reference.tip][1] must contain only finite numbers, got [0.9, nan]"),
        (None, [[0.9, 0.6], [0.9], [1.0, 0.6]], "[task.reference].tip rows must all have the same length"),
        (None, [[0.9, 0.6], 3, [1.0, 0.6]], "[task.reference.tip][1] must be a list of numbers, got 3 (int)"),
        ([0.0, True, 1.0], _GOOD_TIP, "[task.reference].time must be a list of numbers, item 1 is True (bool)"),
        ([0.0, math.inf, 1.0], _GOOD_TIP, "[task.reference].time must contain only finite numbers, got [0.0, inf, 1.0]"),
    ],
)  # fmt: skip
def test_a_bad_inline_reference_sample_is_reported_at_its_key(
    registry: Registry, time: list[Any] | None, tip: list[Any], message: str
) -> None:
    # Well-formed samples take a fast path (one numpy conversion); anything else is
    # checked key by key, as before, to say where it is wrong.
    task = {
        "type": "trajectory_tracking",
        "reference": {"time": time or [0.0, 0.5, 1.0], "tip": tip},
    }
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(_config(task), registry=registry)
    assert message in str(caught.value)


def test_an_inline_reference_of_ints_and_floats_is_read_as_floats(registry: Registry) -> None:
    task = {
        "type": "trajectory_tracking",
        "reference": {"time": [0, 0.5, 1], "tip": [[1, 0.6], [0.95, 0.62], [0.9, 0.6]]},
    }
    scenario = scenario_from_config(_config(task | {"start": "on_path"}), registry=registry)
    assert scenario.task.duration == 1.0
