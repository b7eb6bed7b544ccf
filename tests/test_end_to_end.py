"""Properties across the kernel and every installed plugin: a run log reproduces its run.

For each controller type on the seed reach: save → load → `rerun_log` gives the same
channels bit for bit, and so does `export_scenario_toml` → `load_scenario` →
`run_scenario` (MPC: every channel but its wall-clock ``solve_time``). Override files
end up in the embedded config; ``skelarm info`` and ``skelarm rerun --check`` work on
saved logs; a tracking run needs its reference file only the first time.
"""

from __future__ import annotations

import copy
import json
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import (
    ConfigError,
    Registry,
    StateLog,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    run_scenario,
    scenario_from_config,
)
from skelarm.testing import CliResult

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
REACH_PATH = EXAMPLES / "reach.toml"

REACHING = ("tasks_reaching", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")

# Every controller type the built-in plugins provide (SPEC §7).
CONTROLLER_TYPES = (
    "joint_pd",
    "inverse_dynamics_pd",
    "computed_torque",
    "virtual_spring_damper",
    "time_varying_stiffness",
    "online_shaping",
    "position_dependent_shaping",
    "adaptive_shaping",
    "mpc",
)
# Channels that may differ between two identical runs: MPC's wall-clock solve time.
VOLATILE = {"mpc": ("solve_time",)}


def read_toml(path: Path) -> dict[str, Any]:
    with path.open("rb") as handle:
        return tomllib.load(handle)


def reach_with(controller: dict[str, Any]) -> dict[str, Any]:
    """The seed reach's config with its [controller] table replaced."""
    config = copy.deepcopy(read_toml(REACH_PATH))
    config["controller"] = controller
    return config


def run_reach(controller_type: str) -> StateLog:
    """The seed reach under ``controller_type`` with that controller's default gains."""
    scenario = scenario_from_config(
        reach_with({"type": controller_type}), source=str(REACH_PATH), base_dir=EXAMPLES
    )
    return run_scenario(scenario)


def test_installed_plugins_provide_exactly_the_tested_controller_types(plugins: Registry) -> None:
    assert set(plugins.controllers) == set(CONTROLLER_TYPES)


@pytest.mark.parametrize("controller_type", CONTROLLER_TYPES)
def test_controller_declares_which_channels_may_differ_on_a_rerun(
    controller_type: str, plugins: Registry
) -> None:
    spec = plugins.controller(controller_type)
    assert spec.deterministic
    assert spec.volatile_channels == VOLATILE.get(controller_type, ())


@pytest.mark.parametrize("controller_type", CONTROLLER_TYPES)
def test_saved_log_reruns_bit_for_bit(
    controller_type: str, plugins: Registry, tmp_path: Path
) -> None:
    log = run_reach(controller_type)
    path = log.save(tmp_path / "run.sklog.npz")
    loaded = StateLog.load(path)
    assert compare_logs(log, loaded) == []  # saving loses nothing
    assert loaded.extra["source_config"] == log.extra["source_config"]
    again = rerun_log(loaded)
    assert compare_logs(loaded, again, skip=VOLATILE.get(controller_type, ())) == []


@pytest.mark.parametrize("controller_type", CONTROLLER_TYPES)
def test_exported_config_runs_the_same_bit_for_bit(
    controller_type: str, plugins: Registry, tmp_path: Path
) -> None:
    log = StateLog.load(run_reach(controller_type).save(tmp_path / "run.sklog.npz"))
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    again = run_scenario(load_scenario(exported))
    assert compare_logs(log, again, skip=VOLATILE.get(controller_type, ())) == []
    assert read_toml(exported)["controller"]["type"] == controller_type


def test_mpc_rerun_differs_at_most_in_its_solve_time(plugins: Registry, tmp_path: Path) -> None:
    log = StateLog.load(run_reach("mpc").save(tmp_path / "mpc.sklog.npz"))
    again = rerun_log(log)
    assert "solve_time" in log.channels
    differing = compare_logs(log, again)
    assert all("'solve_time'" in line for line in differing), differing
    for name in set(log.channels) - {"solve_time"}:
        np.testing.assert_array_equal(again[name], log[name], err_msg=name)


@pytest.mark.parametrize(
    ("setting", "value", "key", "exported"),
    [
        ("duration", 1.0, "duration", 1.0),
        ("dt", 0.004, "dt", 0.004),
        ("grav_vec", [0.0, -9.81], "gravity", [0.0, -9.81]),
        ("friction", 0.05, "friction", 0.05),
    ],
)
def test_run_time_setting_survives_rerun_and_export(
    setting: str, value: Any, key: str, exported: Any, plugins: Registry, tmp_path: Path
) -> None:
    # A setting passed to run_scenario (not in the file) is recorded with the run.
    log = run_scenario(load_scenario(REACH_PATH), **{setting: value})
    loaded = StateLog.load(log.save(tmp_path / "settings.sklog.npz"))
    assert compare_logs(loaded, rerun_log(loaded)) == []
    path = export_scenario_toml(loaded, tmp_path / "settings.toml")
    assert read_toml(path)["simulator"][key] == exported
    assert compare_logs(loaded, run_scenario(load_scenario(path))) == []


# --------------------------------------------------------------------------------------
# Override files
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["online_shaping", "mpc", "joint_pd"])
def test_controller_override_is_embedded_in_the_log(
    name: str, plugins: Registry, tmp_path: Path
) -> None:
    override = EXAMPLES / "controllers" / f"{name}.toml"
    table = read_toml(override)["controller"]
    log = run_scenario(load_scenario(REACH_PATH, controller=override))
    loaded = StateLog.load(log.save(tmp_path / "override.sklog.npz"))
    assert loaded.extra["source_config"]["controller"] == table
    assert loaded.extra["run"]["controller_type"] == table["type"]
    # The log alone reproduces the overridden run (the override file is not needed).
    assert compare_logs(loaded, rerun_log(loaded), skip=VOLATILE.get(name, ())) == []


def test_task_override_is_merged_into_the_embedded_task(plugins: Registry) -> None:
    override = EXAMPLES / "tasks" / "slow_cubic.toml"
    log = run_scenario(load_scenario(REACH_PATH, task=override))
    expected = {**read_toml(REACH_PATH)["task"], **read_toml(override)["task"]}
    assert log.extra["source_config"]["task"] == expected
    assert len(log) == round(expected["duration"] / 0.002) + 1


def test_run_command_with_override_saves_it_in_the_log(
    plugins: Registry, skelarm_cli: Callable[..., CliResult], tmp_path: Path
) -> None:
    override = EXAMPLES / "controllers" / "virtual_spring_damper.toml"
    saved = tmp_path / "vsd.sklog.npz"
    result = skelarm_cli("run", REACH_PATH, "--controller", override, "--save", saved, "--quiet")
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    log = StateLog.load(saved)
    assert log.extra["source_config"]["controller"] == read_toml(override)["controller"]


# --------------------------------------------------------------------------------------
# The command line on saved logs
# --------------------------------------------------------------------------------------
def test_skelarm_info_prints_the_metrics_of_a_saved_log(
    plugins: Registry, tmp_path: Path, run_command: Callable[..., Any]
) -> None:
    path = run_scenario(load_scenario(REACH_PATH)).save(tmp_path / "reach.sklog.npz")
    result = run_command(
        ["uv", "run", "skelarm", "info", path.name], cwd=tmp_path, plugins=REACHING
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "metrics" in lines
    metrics = lines[lines.index("metrics") + 1 :]
    rows = dict(line.split(None, 1) for line in metrics)
    assert rows["reach.reached"].strip() == "true"
    value, unit = rows["reach.final_tip_error"].split()  # the unit reach declares
    assert unit == "m" and float(value) < read_toml(REACH_PATH)["task"]["target"]["tolerance"]
    assert any(line.split()[:1] == ["q_ref"] for line in lines)  # the controller's channels
    assert "controller  computed_torque (kp = 200.0, kd = 30.0)" in lines


def test_skelarm_info_json_matches_the_log(
    plugins: Registry, tmp_path: Path, skelarm_cli: Callable[..., CliResult]
) -> None:
    log = run_reach("joint_pd")
    path = log.save(tmp_path / "pd.sklog.npz")
    result = skelarm_cli("info", path, "--json")
    assert result.exit_code == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["frames"] == len(log)
    assert [c["name"] for c in info["channels"]] == list(log.channels)
    assert info["controller"] == {"type": "joint_pd"}
    target = read_toml(REACH_PATH)["task"]["target"]["pos"]
    final_error = float(np.hypot(*(log["tip"][-1] - target)))
    assert info["metrics"]["reach"]["final_tip_error"] == pytest.approx(final_error)


def test_rerun_check_exits_1_when_the_recording_was_altered(
    plugins: Registry, tmp_path: Path, skelarm_cli: Callable[..., CliResult]
) -> None:
    log = run_reach("computed_torque")
    channels = {name: np.array(log[name]) for name in log.channels}
    channels["tau"][10, 0] += 1e-9
    altered = StateLog.from_channels(channels, geometry=log.geometry, extra=log.extra)
    path = altered.save(tmp_path / "altered.sklog.npz")
    result = skelarm_cli("rerun", path, "--check")
    assert result.exit_code == 1
    assert "re-run DIFFERS" in result.stdout
    assert "channel 'tau' differs from frame 10" in result.stdout


def test_rerun_check_exits_0_for_an_untouched_log(
    plugins: Registry, tmp_path: Path, skelarm_cli: Callable[..., CliResult]
) -> None:
    path = run_reach("computed_torque").save(tmp_path / "reach.sklog.npz")
    result = skelarm_cli("rerun", path, "--check", "--quiet")
    assert result.exit_code == 0, result.stdout + result.stderr


def test_a_file_that_is_not_a_log_is_rejected_plainly(
    plugins: Registry, tmp_path: Path, skelarm_cli: Callable[..., CliResult]
) -> None:
    path = tmp_path / "notes.sklog.npz"
    path.write_text("not a log\n", encoding="utf-8")
    result = skelarm_cli("info", path)
    assert result.exit_code == 2
    assert str(path) in result.stderr
    assert "pickle" not in result.stderr


@pytest.mark.parametrize("command", ["rerun", "export-config"])
def test_a_log_without_a_config_is_refused_naming_the_file(
    command: str, plugins: Registry, workdir: Path, skelarm_cli: Callable[..., CliResult]
) -> None:
    recording = (
        workdir / "examples" / "data" / "reach_reference.sklog.npz"
    )  # a recording tool's log
    args = ["-o", workdir / "out.toml"] if command == "export-config" else []
    result = skelarm_cli(command, recording, *args)
    assert result.exit_code == 2
    assert "no embedded scenario config" in result.stderr
    assert "reach_reference.sklog.npz" in result.stderr


# --------------------------------------------------------------------------------------
# Tracking a recording: the log carries the reference samples
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("example", ["track_recorded.toml", "track_recorded_joints.toml"])
def test_tracking_log_reruns_and_exports_after_the_reference_file_is_deleted(
    example: str, plugins: Registry, workdir: Path
) -> None:
    scenario_path = workdir / "examples" / example
    log = run_scenario(load_scenario(scenario_path))
    saved = log.save(workdir / "track.sklog.npz")
    for reference in (workdir / "examples" / "data").glob("*.sklog.npz"):
        reference.unlink()
    with pytest.raises(ConfigError, match=r"\[task\]\.file"):
        load_scenario(scenario_path)  # the file really is gone and was needed
    loaded = StateLog.load(saved)
    assert compare_logs(loaded, rerun_log(loaded)) == []
    exported = export_scenario_toml(loaded, workdir / "exported.toml")
    assert "file" not in read_toml(exported)["task"] or "reference" in read_toml(exported)["task"]
    assert compare_logs(loaded, run_scenario(load_scenario(exported))) == []
