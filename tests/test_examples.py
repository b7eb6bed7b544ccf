"""Every shipped example validates and runs; every override file applies; the seed
scripts in tools/ run headless with ``--save`` as their docstrings say.

The scenarios run in-process against the installed plugins (named explicitly); the
seed scripts run as subprocesses, started side by side, from a scratch copy of the
examples.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import tomllib
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import Registry, StateLog, load_scenario, run_metrics, run_scenario
from skelarm.testing import CliResult

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
TOOLS = REPO / "tools"

SCENARIOS = sorted(EXAMPLES.glob("*.toml"))
CONTROLLER_OVERRIDES = sorted((EXAMPLES / "controllers").glob("*.toml"))
TASK_OVERRIDES = sorted((EXAMPLES / "tasks").glob("*.toml"))

REACHING = ("tasks_reaching", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")
TRACKING = ("tasks_reaching", "tasks_tracking", "ctrl_classic")


def read_toml(path: Path) -> dict[str, Any]:
    with path.open("rb") as handle:
        return tomllib.load(handle)


def expected_frames(config: dict[str, Any]) -> int | None:
    """round(duration / dt) + 1 when the file gives the duration itself, else None."""
    duration = config["task"].get("duration")
    if duration is None:
        return None
    return round(duration / config.get("simulator", {}).get("dt", 0.002)) + 1


def base_scenario(override: Path) -> Path:
    """The scenario an override file is written for (its name says four_joint or not)."""
    return EXAMPLES / ("reach_four_joint.toml" if "four_joint" in override.stem else "reach.toml")


# --------------------------------------------------------------------------------------
# Scenarios
# --------------------------------------------------------------------------------------
def test_the_examples_folder_has_the_documented_scenarios() -> None:
    names = {path.name for path in SCENARIOS}
    assert {"reach.toml", "multi_target.toml", "ellipse.toml", "track_recorded.toml"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_example_validates(
    path: Path, plugins: Registry, skelarm_cli: Callable[..., CliResult]
) -> None:
    config = read_toml(path)
    result = skelarm_cli("validate", path)
    assert result.exit_code == 0, result.stdout + result.stderr
    expected = (
        f"{path}: ok (task {config['task']['type']}, controller {config['controller']['type']})"
    )
    assert result.stdout.splitlines() == [expected]


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_example_runs_headless_to_completion(path: Path, plugins: Registry) -> None:
    config = read_toml(path)
    scenario = load_scenario(path)
    log = run_scenario(scenario)
    frames = expected_frames(config)
    if frames is None:  # the task type works the length out (loops × period, a recording)
        frames = round(scenario.task.duration / scenario.simulator.dt) + 1
    assert len(log) == frames
    assert log.time[-1] == pytest.approx(scenario.task.duration)
    for name in ("q", "dq", "tau", "tip"):
        assert np.isfinite(log[name]).all(), name
    assert log.extra["run"]["controller_type"] == config["controller"]["type"]
    assert run_metrics(log), "no metric set applies to the example's task type"


@pytest.mark.parametrize(
    "path", [p for p in SCENARIOS if "target" in read_toml(p)["task"]], ids=lambda p: p.name
)
def test_single_target_example_ends_within_its_tolerance(path: Path, plugins: Registry) -> None:
    target = read_toml(path)["task"]["target"]
    log = run_scenario(load_scenario(path))
    assert np.hypot(*(log["tip"][-1] - target["pos"])) < target["tolerance"]


def test_seed_reach_ends_within_a_millimetre_of_its_target(plugins: Registry) -> None:
    # examples/reach.toml promises it: "ending within a millimetre of the target".
    config = read_toml(EXAMPLES / "reach.toml")
    log = run_scenario(load_scenario(EXAMPLES / "reach.toml"))
    assert len(log) == expected_frames(config)
    assert np.hypot(*(log["tip"][-1] - config["task"]["target"]["pos"])) < 1e-3


# --------------------------------------------------------------------------------------
# Override files
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("override", CONTROLLER_OVERRIDES, ids=lambda p: p.stem)
def test_controller_override_reaches_the_target(override: Path, plugins: Registry) -> None:
    base = base_scenario(override)
    target = read_toml(base)["task"]["target"]
    table = read_toml(override)["controller"]
    log = run_scenario(load_scenario(base, controller=override))
    assert log.extra["source_config"]["controller"] == table
    assert len(log) == expected_frames(read_toml(base))
    # Each override's comments promise the reach of its scenario within the 2 s.
    assert np.hypot(*(log["tip"][-1] - target["pos"])) < target["tolerance"]


@pytest.mark.parametrize("override", TASK_OVERRIDES, ids=lambda p: p.stem)
def test_task_override_applies_to_the_seed_reach(override: Path, plugins: Registry) -> None:
    base = read_toml(EXAMPLES / "reach.toml")
    table = read_toml(override)["task"]
    log = run_scenario(load_scenario(EXAMPLES / "reach.toml", task=override))
    task = log.extra["source_config"]["task"]
    # The override replaces the whole table; only the type carries over when it has none.
    assert task == {"type": base["task"]["type"], **table}
    duration = task.get("duration", 2.0)  # the documented [task].duration default
    assert len(log) == round(duration / base["simulator"]["dt"]) + 1


# --------------------------------------------------------------------------------------
# The seed scripts (subprocesses)
# --------------------------------------------------------------------------------------
# name -> (script and its arguments, plugins to load, frames the saved log must have)
SEED_RUNS: dict[str, tuple[str, tuple[str, ...], int]] = {
    # The seed reach at full length: 2 s at 2 ms.
    "reaching_simulator": (
        "tools/reaching_simulator.py examples/reach.toml --save reach.sklog.npz",
        REACHING,
        1001,
    ),
    "reaching_simulator_overrides": (
        (
            "tools/reaching_simulator.py examples/reach.toml"
            " --controller examples/controllers/joint_pd.toml"
            " --task examples/tasks/lower_target.toml"
            " --pose 20,45 --no-joint-limits --duration 0.5 --save overrides.sklog.npz"
        ),
        REACHING,
        251,
    ),
    "multi_target_simulator": (
        (
            "tools/multi_target_simulator.py examples/multi_target.toml"
            " --active 1 --duration 0.5 --save mt.sklog.npz"
        ),
        REACHING,
        251,
    ),
    "periodic_curve_simulator": (
        (
            "tools/periodic_curve_simulator.py examples/ellipse.toml"
            " --duration 0.5 --save ellipse.sklog.npz"
        ),
        TRACKING,
        251,
    ),
    "trajectory_tracking_simulator": (
        (
            "tools/trajectory_tracking_simulator.py examples/track_recorded.toml"
            " --duration 0.5 --save track.sklog.npz"
        ),
        TRACKING,
        251,
    ),
}


def _saved_path(command: str) -> str:
    argv = shlex.split(command)
    return argv[argv.index("--save") + 1]


class SeedRuns:
    """The seed-script runs, started together in one scratch directory (the tools are run
    from the repository; the examples they read are the copies)."""

    def __init__(self, cwd: Path, run_command: Callable[..., Any], pool: Executor) -> None:
        self.cwd = cwd
        self.futures: dict[str, Future[subprocess.CompletedProcess[str]]] = {}
        for name, (command, plugins, _) in SEED_RUNS.items():
            script, *args = shlex.split(command)
            argv = [sys.executable, str(REPO / script), *args]
            self.futures[name] = pool.submit(run_command, argv, cwd=cwd, plugins=plugins)

    def result(self, name: str) -> subprocess.CompletedProcess[str]:
        result = self.futures[name].result()
        assert result.returncode == 0, f"{name} exited {result.returncode}:\n{result.stderr}"
        assert "Traceback" not in result.stderr
        return result


@pytest.fixture(scope="module", autouse=True)
def seed_runs(
    module_workdir: Path, run_command: Callable[..., Any], command_pool: Executor
) -> SeedRuns:
    # Autouse: the scripts start with the module's first test and run while the
    # in-process tests do.
    return SeedRuns(module_workdir, run_command, command_pool)


@pytest.mark.parametrize("name", SEED_RUNS)
def test_seed_script_saves_a_complete_log(name: str, seed_runs: SeedRuns) -> None:
    command, _, frames = SEED_RUNS[name]
    result = seed_runs.result(name)
    saved = _saved_path(command)
    assert f"saved {frames} frames" in result.stdout and saved in result.stdout
    log = StateLog.load(seed_runs.cwd / saved)
    assert len(log) == frames
    assert log.extra["run"]["scenario_file"] == shlex.split(command)[1]
    # The metrics of the task follow the summary line, one `set.name = value` each.
    metric_lines = result.stdout.splitlines()[1:]
    assert metric_lines and all(" = " in line for line in metric_lines)


def test_reaching_simulator_prints_the_reach_metrics(seed_runs: SeedRuns) -> None:
    out = seed_runs.result("reaching_simulator").stdout
    assert "reach.reached = True" in out
    assert "reach.final_tip_error = " in out


def test_reaching_simulator_flags_land_in_the_embedded_config(seed_runs: SeedRuns) -> None:
    seed_runs.result("reaching_simulator_overrides")
    log = StateLog.load(seed_runs.cwd / "overrides.sklog.npz")
    config = log.extra["source_config"]
    assert (
        config["controller"] == read_toml(EXAMPLES / "controllers" / "joint_pd.toml")["controller"]
    )
    lower = read_toml(EXAMPLES / "tasks" / "lower_target.toml")["task"]
    assert config["task"]["target"] == lower["target"]
    assert config["task"]["duration"] == 0.5
    assert config["initial"]["q"] == [20.0, 45.0]
    assert config["simulator"]["enforce_limits"] is False
    np.testing.assert_allclose(log["q"][0], np.deg2rad([20.0, 45.0]))


def test_multi_target_simulator_active_flag_picks_the_target(seed_runs: SeedRuns) -> None:
    seed_runs.result("multi_target_simulator")
    log = StateLog.load(seed_runs.cwd / "mt.sklog.npz")
    assert log.extra["source_config"]["task"]["active"] == 1


def test_tracking_simulator_log_embeds_the_recording(seed_runs: SeedRuns) -> None:
    seed_runs.result("trajectory_tracking_simulator")
    log = StateLog.load(seed_runs.cwd / "track.sklog.npz")
    assert "reference" in log.extra["source_config"]["task"]


def test_export_config_script_writes_a_scenario_that_loads(
    seed_runs: SeedRuns, run_command: Callable[..., Any], plugins: Registry
) -> None:
    seed_runs.result("reaching_simulator")
    cwd = seed_runs.cwd
    result = run_command(
        [
            sys.executable,
            str(TOOLS / "export_config.py"),
            *shlex.split("reach.sklog.npz --output edited.toml"),
        ],
        cwd=cwd,
        plugins=REACHING,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "wrote edited.toml"
    edited = read_toml(cwd / "edited.toml")
    reach = read_toml(EXAMPLES / "reach.toml")
    for section in ("skeleton", "initial", "controller"):
        assert edited[section] == reach[section]
    original = StateLog.load(cwd / "reach.sklog.npz")
    again = run_scenario(load_scenario(cwd / "edited.toml"))
    np.testing.assert_array_equal(again["q"], original["q"])
