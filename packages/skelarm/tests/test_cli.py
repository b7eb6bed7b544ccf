"""The ``skelarm`` command: every subcommand, its output and its exit code
(0 ok, 1 run failed, 2 bad usage or bad input), plugin subcommands, the progress bar.

Most tests call ``skelarm.cli.main`` in-process through the ``skelarm_cli`` fixture
(against the test's registry); a few run the installed console script in a
subprocess with ``SKELARM_LOAD_PLUGINS`` choosing the plugins.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

import skelarm
from skelarm import CommandSpec, Registry, StateLog
from skelarm.cli import BUILTIN_COMMANDS, ProgressBar
from skelarm.testing import CliResult, RegistryFactory

Cli = Callable[..., CliResult]
MakeConfig = Callable[..., dict[str, Any]]

SKELARM_SCRIPT = Path(sys.executable).with_name("skelarm")


# -- run ---------------------------------------------------------------------------------
def test_run_prints_a_summary_with_the_metrics(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file)
    assert result.exit_code == 0, result.stderr
    lines = {line.split()[0]: line for line in result.stdout.splitlines() if line.strip()}
    assert str(scenario_file) in lines["scenario"]
    assert "2 joints" in lines["arm"]
    assert "goal_pose" in lines["task"] and "(0.300, 0.200)" in lines["task"]
    assert "pd_test" in lines["controller"]
    assert lines["frames"].split()[1] == "101"
    assert "0.200 s" in lines["simulated"]
    assert "final" in lines and "wall" in lines
    assert "goal_metrics.final_error_deg" in lines


def test_run_json_reports_the_summary_and_metrics(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file, "--json")
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["frames"] == 101
    assert summary["task"] == {"type": "goal_pose", "target": [0.3, 0.2]}
    assert summary["controller"] == "pd_test"
    assert summary["arm"]["num_joints"] == 2
    assert set(summary["metrics"]["goal_metrics"]) == {"final_error_deg"}
    assert summary["saved"] is None


def test_run_save_writes_a_log_that_embeds_the_overrides(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    scenario_file: Path,
    tmp_path: Path,
    write_toml: Callable[..., Path],
) -> None:
    controller = write_toml("spring.toml", {"controller": {"type": "spring_test", "k": 20.0}})
    saved = tmp_path / "run.sklog.npz"
    result = skelarm_cli(
        "run", scenario_file, "--save", saved, "--duration", "0.1", "--dt", "0.005",
        "--pose", "0,90", "--no-joint-limits", "--controller", controller, "--quiet",
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    log = StateLog.load(saved)
    assert len(log) == round(0.1 / 0.005) + 1
    np.testing.assert_allclose(log["q"][0], np.deg2rad([0.0, 90.0]))
    assert log.extra["run"]["enforce_limits"] is False
    assert log.extra["source_config"]["controller"] == {"type": "spring_test", "k": 20.0}
    assert "equilibrium" in log.channels


def test_run_with_a_malformed_scenario_exits_2_naming_the_key(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    config = make_config()
    config["skeleton"]["link"][1]["mass"] = -1.0
    path = write_toml("bad.toml", config)
    result = skelarm_cli("run", path)
    assert result.exit_code == 2
    assert f"{path}: [skeleton.link][1].mass must be >= 0, got -1.0" in result.stderr
    assert result.stdout == ""


def test_run_with_an_unknown_controller_says_what_to_install(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    path = write_toml("mpc.toml", make_config(controller={"type": "mpc"}))
    result = skelarm_cli("run", path)
    assert result.exit_code == 2
    assert "[controller].type is 'mpc'" in result.stderr
    assert "pip install skelarm-ctrl-mpc" in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("run",),
        ("run", "s.toml", "--duration", "-1"),
        ("run", "s.toml", "--dt", "zero"),
        ("run", "s.toml", "--pose", "twenty"),
        ("run", "s.toml", "--frobnicate"),
        ("export-config", "run.sklog.npz"),
        ("validate",),
        ("no-such-command",),
        (),
    ],
    ids=lambda args: " ".join(args) or "(nothing)",
)
def test_bad_usage_exits_2(skelarm_cli: Cli, args: tuple[str, ...]) -> None:
    assert skelarm_cli(*args).exit_code == 2


def test_a_missing_scenario_file_exits_2(skelarm_cli: Cli, tmp_path: Path) -> None:
    result = skelarm_cli("run", tmp_path / "nowhere.toml")
    assert result.exit_code == 2
    assert "nowhere.toml: file not found" in result.stderr


def test_a_diverging_run_exits_1_and_saves_the_frames_so_far(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    tmp_path: Path,
) -> None:
    path = write_toml("diverge.toml", make_config(controller={"type": "diverge_test", "at": 0.01}))
    saved = tmp_path / "partial.sklog.npz"
    result = skelarm_cli("run", path, "--save", saved)
    assert result.exit_code == 1
    assert "diverged" in result.stderr
    assert f"saved the 5 frames recorded before the failure to {saved}" in result.stderr
    assert len(StateLog.load(saved)) == 5


def test_a_clamped_initial_pose_is_a_one_line_warning(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file, "--pose", "200,0", "--quiet")
    assert result.exit_code == 0
    assert "warning: " in result.stderr and "200.0 deg -> 180.0 deg" in result.stderr


def test_a_huge_clamped_pose_is_printed_compactly(
    plugin_registry: Registry, skelarm_cli: Cli, scenario_file: Path
) -> None:
    result = skelarm_cli("run", scenario_file, "--pose", "1e308,0", "--quiet")
    assert result.exit_code == 0
    (warning,) = result.stderr.splitlines()
    assert warning.endswith("clamped: joint 1: 1e+308 deg -> 180.0 deg"), warning


# -- rerun ---------------------------------------------------------------------------------
def test_rerun_check_exits_0_when_the_rerun_matches(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    again = tmp_path / "again.sklog.npz"
    result = skelarm_cli("rerun", saved_log, "--check", "--save", again)
    assert result.exit_code == 0, result.stderr
    assert "re-run matches the recording bit for bit" in result.stdout
    assert skelarm.compare_logs(StateLog.load(saved_log), StateLog.load(again)) == []


def test_rerun_check_exits_1_when_the_recording_differs(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    log = StateLog.load(saved_log)
    channels = {name: np.array(log[name]) for name in log.channels}
    channels["tau"][7, 1] += 1e-12
    tampered = StateLog.from_channels(channels, geometry=log.geometry, extra=log.extra)
    for name in log.channels:
        info = log.info(name)
        tampered.declare(name, unit=info.unit, label=info.label, columns=info.columns)
    path = tampered.save(tmp_path / "tampered.sklog.npz")
    result = skelarm_cli("rerun", path, "--check")
    assert result.exit_code == 1
    assert "re-run DIFFERS" in result.stdout
    assert "channel 'tau' differs from frame 7" in result.stdout


def test_rerun_check_json_reports_the_comparison(skelarm_cli: Cli, saved_log: Path) -> None:
    result = skelarm_cli("rerun", saved_log, "--check", "--json")
    assert result.exit_code == 0
    assert json.loads(result.stdout)["check"] == {"identical": True, "differences": []}


def test_rerun_check_skips_volatile_channels(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    tmp_path: Path,
) -> None:
    path = write_toml("volatile.toml", make_config(controller={"type": "volatile_test"}))
    saved = tmp_path / "v.sklog.npz"
    assert skelarm_cli("run", path, "--save", saved, "--quiet").exit_code == 0
    result = skelarm_cli("rerun", saved, "--check")
    assert result.exit_code == 0, result.stdout
    assert "skipping volatile channels wall_time" in result.stdout


def test_rerun_without_the_plugin_exits_2_naming_what_is_missing(
    saved_log: Path, skelarm_registry: RegistryFactory, skelarm_cli: Cli
) -> None:
    skelarm_registry()  # nothing installed
    result = skelarm_cli("rerun", saved_log)
    assert result.exit_code == 2
    assert "[task].type is 'goal_pose', which is not a registered task type" in result.stderr


def test_rerun_of_something_that_is_not_a_log_exits_2(skelarm_cli: Cli, tmp_path: Path) -> None:
    path = tmp_path / "junk.sklog.npz"
    path.write_bytes(b"not a zip archive at all")
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2
    assert str(path) in result.stderr


# -- export-config / validate -----------------------------------------------------------------
def test_export_config_writes_a_scenario_that_reproduces_the_run(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    exported = tmp_path / "edited.toml"
    result = skelarm_cli("export-config", saved_log, "-o", exported)
    assert result.exit_code == 0
    assert f"wrote {exported}" in result.stdout
    again = skelarm.run_scenario(skelarm.load_scenario(exported))
    assert skelarm.compare_logs(StateLog.load(saved_log), again) == []


def test_validate_reports_every_problem_of_every_file_and_exits_2(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    scenario_file: Path,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    config = make_config()
    config["skeleton"]["link"][0]["length"] = 0.0
    config["task"]["dt"] = 0.001
    bad = write_toml("bad.toml", config)
    result = skelarm_cli("validate", scenario_file, bad)
    assert result.exit_code == 2
    assert f"{scenario_file}: ok (task goal_pose, controller pd_test)" in result.stdout
    assert f"{bad}: [skeleton.link][0].length must be > 0" in result.stdout
    assert f"{bad}: [task].dt has moved to the [simulator] table" in result.stdout
    assert "1 of 2 files have problems" in result.stdout


def test_validate_exits_0_when_every_file_is_valid(
    plugin_registry: Registry,
    skelarm_cli: Cli,
    scenario_file: Path,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
) -> None:
    robot = write_toml("robot.toml", make_config(task=None, controller=None))
    result = skelarm_cli("validate", scenario_file, robot)
    assert result.exit_code == 0
    assert f"{robot}: ok (robot only)" in result.stdout
    assert "all 2 files are valid" in result.stdout


# -- info ------------------------------------------------------------------------------------
def test_info_describes_the_log(skelarm_cli: Cli, saved_log: Path) -> None:
    result = skelarm_cli("info", saved_log)
    assert result.exit_code == 0
    out = result.stdout
    for fragment in (
        "producer    skelarm",
        "schema      1",
        "frames      101",
        "2 joints",
        "goal_pose",
        "pd_test",
    ):
        assert fragment in out, fragment
    assert "tau    N·m" in out and "(101, 2)" in out
    assert "goal_metrics.final_error_deg" in out
    assert "plugin skelarm_testplugin" in out


def test_info_prints_the_runs_times_as_numbers_with_their_units(
    skelarm_cli: Cli, saved_log: Path
) -> None:
    from skelarm.recording import StateLog

    log = StateLog.load(saved_log)
    # A duration summed step by step (a GUI recording's) is not a round float.
    log.extra["run"]["duration"] = 35.160000000000004
    log.save(saved_log, force=True)
    result = skelarm_cli("info", saved_log)
    assert result.exit_code == 0, result.stderr
    assert re.search(r"^  duration +35\.16 s$", result.stdout, re.MULTILINE), result.stdout
    assert "35.160000000000004" not in result.stdout
    dt = log.extra["run"]["dt"]
    assert f"{dt:g} s" in result.stdout
    listed = skelarm_cli("info", saved_log, "--json")
    assert '"duration": 35.160000000000004' in listed.stdout  # --json stays exact


def test_info_json_lists_channels_with_units_and_shapes(skelarm_cli: Cli, saved_log: Path) -> None:
    info = json.loads(skelarm_cli("info", saved_log, "--json").stdout)
    channels = {ch["name"]: ch for ch in info["channels"]}
    assert channels["q"]["unit"] == "rad" and channels["q"]["shape"] == [101, 2]
    assert channels["q"]["columns"] == ["q1", "q2"]
    assert info["frames"] == 101
    assert info["controller"] == {"type": "pd_test", "kp": 40.0, "kd": 4.0}
    assert info["run"]["dt"] == 0.002


def test_info_works_without_the_plugins_and_says_metrics_are_unavailable(
    saved_log: Path, skelarm_registry: RegistryFactory, skelarm_cli: Cli
) -> None:
    skelarm_registry()
    result = skelarm_cli("info", saved_log)
    assert result.exit_code == 0
    assert "frames      101" in result.stdout
    assert "metrics: unavailable" in result.stdout and "goal_pose" in result.stdout


# -- plugins -----------------------------------------------------------------------------------
BROKEN_PLUGIN = "raise ImportError('this plugin is broken on purpose')\n"


def test_plugins_shows_a_broken_plugin_with_its_error_and_still_lists_the_others(
    skelarm_registry: RegistryFactory, skelarm_cli: Cli, fake_site: Any, testplugin_source: str
) -> None:
    fake_site.install(
        "skelarm-fake-broken",
        "0.3",
        {"fake_broken": "fake_broken_plugin"},
        {"fake_broken_plugin": BROKEN_PLUGIN},
    )
    fake_site.install(
        "skelarm-fake-goal",
        "1.0",
        {"fake_goal": "fake_goal_plugin"},
        {"fake_goal_plugin": testplugin_source},
    )
    skelarm_registry("fake_broken", "fake_goal", strict=False)
    result = skelarm_cli("plugins")
    assert result.exit_code == 0
    broken_line = next(
        line for line in result.stdout.splitlines() if line.startswith("fake_broken")
    )
    assert "skelarm-fake-broken" in broken_line and "0.3" in broken_line
    assert "FAILED: ImportError: this plugin is broken on purpose" in broken_line
    goal_line = next(line for line in result.stdout.splitlines() if line.startswith("fake_goal"))
    assert "controller: pd_test" in goal_line and "task type: goal_pose" in goal_line
    assert "1 plugin(s) failed to load" in result.stdout

    listing = json.loads(skelarm_cli("plugins", "--json").stdout)
    by_name = {entry["name"]: entry for entry in listing}
    assert by_name["fake_broken"]["distribution"] == "skelarm-fake-broken"
    assert "this plugin is broken on purpose" in by_name["fake_broken"]["error"]
    assert by_name["fake_goal"]["error"] is None
    assert by_name["fake_goal"]["provides"]["command"] == ["hello-test"]


def test_plugins_lists_runtime_registrations(
    plugin_registry: Registry, skelarm_cli: Cli, testplugin: ModuleType
) -> None:
    skelarm.register_controller("late_pd", testplugin.build_pd)
    listing = json.loads(skelarm_cli("plugins", "--json").stdout)
    assert listing[-1]["name"] == "(registered at runtime)"
    assert listing[-1]["provides"] == {"controller": ["late_pd"]}


def test_plugins_with_none_loaded(skelarm_cli: Cli) -> None:
    assert json.loads(skelarm_cli("plugins", "--json").stdout) == []
    assert "no skelarm plugins loaded" in skelarm_cli("plugins").stdout


# -- plugin subcommands ------------------------------------------------------------------------
def test_a_plugin_command_is_a_subcommand(plugin_registry: Registry, skelarm_cli: Cli) -> None:
    result = skelarm_cli("hello-test", "--name", "arm")
    assert (result.exit_code, result.stdout) == (0, "hello arm\n")
    assert "hello-test" in skelarm_cli("--help").stdout


def _command_registry(*specs: CommandSpec) -> Registry:
    registry = Registry(strict=True)
    for spec in specs:
        registry.register(spec, provider="skelarm-fake-commands")
    return registry


def test_a_plugin_command_that_fails_to_configure_does_not_break_the_others(
    skelarm_cli: Cli,
) -> None:
    def bad_configure(parser: Any) -> None:
        raise ValueError("cannot add my arguments")

    registry = _command_registry(
        CommandSpec("wobbly", "breaks at setup", bad_configure, lambda args: 0),
        CommandSpec("steady", "works", lambda parser: None, lambda args: 0),
    )
    with skelarm.use_registry(registry):
        assert skelarm_cli("steady").exit_code == 0
        result = skelarm_cli("wobbly")
    assert result.exit_code == 1
    assert "cannot add my arguments" in result.stderr and "skelarm-fake-commands" in result.stderr


def test_a_plugin_command_that_raises_exits_1_with_its_provider(skelarm_cli: Cli) -> None:
    def explode(args: Any) -> int:
        raise RuntimeError("kaboom")

    with skelarm.use_registry(
        _command_registry(CommandSpec("explode", "fails", lambda p: None, explode))
    ):
        result = skelarm_cli("explode")
    assert result.exit_code == 1
    assert "RuntimeError: kaboom" in result.stderr and "skelarm-fake-commands" in result.stderr


def test_a_plugin_command_cannot_shadow_a_builtin(skelarm_cli: Cli) -> None:
    hijack = CommandSpec("plugins", "hijack", lambda p: None, lambda args: 99)
    with skelarm.use_registry(_command_registry(hijack)):
        result = skelarm_cli("plugins", "--json")
    assert result.exit_code == 0
    assert "provides a command 'plugins', which is built in; ignored" in result.stderr


@pytest.mark.parametrize("command", BUILTIN_COMMANDS)
def test_every_command_has_help_with_an_example(skelarm_cli: Cli, command: str) -> None:
    result = skelarm_cli(command, "--help")
    assert result.exit_code == 0
    assert f"usage: skelarm {command}" in result.stdout
    assert "example:\n  skelarm " in result.stdout or "example:\n  SKELARM_" in result.stdout


# -- progress bar ------------------------------------------------------------------------------
class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_progress_bar_stays_silent_for_the_first_second_then_shows_percent_and_eta() -> None:
    stream, clock = io.StringIO(), _Clock()
    bar = ProgressBar(stream, enabled=True, clock=clock, width=10)
    clock.now = 0.5
    bar(10, 100)
    assert stream.getvalue() == ""
    clock.now = 2.0
    bar(50, 100)
    # 40 steps in the 1.5 s since the first report: 50 more take 1.875 s.
    assert stream.getvalue() == "\r[#####.....]  50%  ETA   1.9 s"
    bar.close()
    assert stream.getvalue().endswith("\n")


def test_progress_bar_is_off_when_the_stream_is_not_a_terminal() -> None:
    stream, clock = io.StringIO(), _Clock()
    bar = ProgressBar(stream, clock=clock)
    clock.now = 5.0
    bar(50, 100)
    bar.close()
    assert stream.getvalue() == ""


def test_a_progress_bar_note_shows_after_the_bar_at_once_and_goes_again() -> None:
    stream, clock = io.StringIO(), _Clock()
    bar = ProgressBar(stream, enabled=True, clock=clock, width=10, unit="runs")
    bar(0, 4)  # within the first second: no bar yet
    bar.note("compiling numba kernels, 3 s")  # but a note is news: drawn now
    assert stream.getvalue() == "\r[..........] 0/4 runs   0%  compiling numba kernels, 3 s"
    bar.note(None)  # the bar alone, the note's place blanked
    line = "[..........] 0/4 runs   0%"
    assert stream.getvalue().endswith("\r" + line + " " * 30)
    bar.close()
    assert stream.getvalue().endswith("\n")


def test_a_note_without_a_bar_leaves_no_empty_line() -> None:
    stream = io.StringIO()
    bar = ProgressBar(stream, enabled=True)
    bar.note("compiling")
    bar.note(None)
    bar.close()  # the line was blanked: nothing to end
    assert stream.getvalue() == "\rcompiling" + "\r" + " " * len("compiling") + "\r"


def test_a_note_on_a_stream_that_is_no_terminal_draws_nothing() -> None:
    stream = io.StringIO()
    bar = ProgressBar(stream)
    bar.note("compiling")
    bar.close()
    assert stream.getvalue() == ""


# -- the installed console script ----------------------------------------------------------------
def _script(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    if not SKELARM_SCRIPT.exists():
        pytest.skip("the skelarm console script is not installed in this environment")
    full_env = {**os.environ, "SKELARM_LOAD_PLUGINS": "", **(env or {})}
    return subprocess.run(
        [str(SKELARM_SCRIPT), *args], capture_output=True, text=True, env=full_env, timeout=120
    )


def test_console_script_help_and_exit_codes(tmp_path: Path) -> None:
    assert _script("--help").returncode == 0
    missing = _script("run", str(tmp_path / "nowhere.toml"))
    assert missing.returncode == 2 and "file not found" in missing.stderr


def test_console_script_plugins_json_shows_a_broken_installed_plugin(fake_site: Any) -> None:
    fake_site.install(
        "skelarm-fake-broken",
        "0.3",
        {"fake_broken": "fake_broken_plugin"},
        {"fake_broken_plugin": BROKEN_PLUGIN},
    )
    result = _script(
        "plugins",
        "--json",
        env={"SKELARM_LOAD_PLUGINS": "fake_broken", "PYTHONPATH": str(fake_site.root)},
    )
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)
    assert (entry["name"], entry["distribution"], entry["version"]) == (
        "fake_broken",
        "skelarm-fake-broken",
        "0.3",
    )
    assert "this plugin is broken on purpose" in entry["error"]
