"""The Scenario API contract (``/work/shared/SEED_API.md``), row by row.

Written from the contract alone: every name is imported from `skelarm.scenario`, and
each test checks one documented signature, return shape or error. The built-in task
and controller types come from their installed entry points; names the contract lets
a user register are registered here through the documented runtime API.
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import site
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w

import skelarm
import skelarm.scenario as api
from skelarm.scenario import (
    Scenario,
    Simulator,
    Task,
    active_target_index,
    apply_active_target,
    build_controller,
    controller_types,
    export_scenario_toml,
    load_reference_log,
    load_scenario,
    multi_target_specs,
    reference_builders,
    register_controller,
    register_reference_builder,
    register_task_type,
    rerun_log,
    run_scenario,
    scenario_from_config,
    scenario_from_log,
    task_types,
)
from skelarm.testing import RegistryFactory

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
REACH = EXAMPLES / "reach.toml"
ELLIPSE = EXAMPLES / "ellipse.toml"

DOCUMENTED_NAMES = (
    "Scenario",
    "Simulator",
    "Task",
    "load_scenario",
    "scenario_from_config",
    "scenario_from_log",
    "run_scenario",
    "rerun_log",
    "export_scenario_toml",
    "load_reference_log",
    "build_controller",
    "register_controller",
    "register_task_type",
    "register_reference_builder",
    "controller_types",
    "task_types",
    "reference_builders",
    "active_target_index",
    "multi_target_specs",
    "apply_active_target",
)


@pytest.fixture
def builtins(skelarm_registry: RegistryFactory) -> None:
    """The built-in reaching and tracking task types and the classic controllers."""
    skelarm_registry("tasks_reaching", "tasks_tracking", "ctrl_classic")


def _reach_config() -> dict[str, Any]:
    import tomllib

    return tomllib.loads(REACH.read_text(encoding="utf-8"))


def _short(config: dict[str, Any], duration: float = 0.1) -> dict[str, Any]:
    config["task"]["duration"] = duration
    return config


# --------------------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", DOCUMENTED_NAMES)
def test_every_documented_name_is_importable_from_skelarm_scenario(name: str) -> None:
    assert hasattr(api, name)


# --------------------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------------------
def test_scenario_is_a_plain_data_class_built_by_its_five_keywords(builtins: None) -> None:
    loaded = load_scenario(REACH)
    task = Task.from_dict({"type": "reaching", "target": [0.55, 1.21], "duration": 0.1})
    controller = build_controller("joint_pd", skeleton=loaded.skeleton, task=task)
    simulator = Simulator(dt=0.005)
    scenario = Scenario(
        skeleton=loaded.skeleton,
        task=task,
        controller=controller,
        simulator=simulator,
        source_config=None,
    )
    assert scenario.skeleton is loaded.skeleton and scenario.task is task
    assert scenario.controller is controller and scenario.simulator is simulator
    assert scenario.source_config is None
    bare = Scenario(skeleton=loaded.skeleton, task=task, controller=controller)
    assert bare.simulator.dt == 0.002 and bare.simulator.enforce_limits is True
    assert bare.source_config is None


def test_a_scenario_built_in_code_runs_and_only_rerun_and_export_need_a_config(
    builtins: None, tmp_path: Path
) -> None:
    skeleton = load_scenario(REACH).skeleton
    task = Task.from_dict({"type": "reaching", "target": [0.55, 1.21], "duration": 0.1})
    controller = build_controller("computed_torque", skeleton=skeleton, task=task)
    scenario = Scenario(skeleton=skeleton, task=task, controller=controller)
    log = run_scenario(scenario)
    assert isinstance(log, api.StateLog)
    assert len(log) == 51  # 0.1 s at the default dt = 0.002 s, both ends included
    assert log.extra["run"]["grav_vec"] == [0.0, 0.0]
    with pytest.raises(ValueError):
        rerun_log(log)
    with pytest.raises(ValueError):
        export_scenario_toml(log, tmp_path / "out.toml")


def test_simulator_defaults_and_from_dict() -> None:
    assert (Simulator().dt, Simulator().enforce_limits) == (0.002, True)
    assert Simulator(dt=0.01, enforce_limits=False).dt == 0.01
    built = Simulator.from_dict({"dt": 0.004})
    assert (built.dt, built.enforce_limits) == (0.004, True)
    empty = Simulator.from_dict({})
    assert (empty.dt, empty.enforce_limits) == (0.002, True)


@pytest.mark.parametrize(
    ("section", "key"),
    [({"dt": -1.0}, "dt"), ({"enforce_limits": "yes"}, "enforce_limits"), ({"dtt": 0.1}, "dtt")],
)
def test_simulator_from_dict_names_a_bad_or_unknown_key(section: dict[str, Any], key: str) -> None:
    with pytest.raises(ValueError, match=key):
        Simulator.from_dict(section)


def test_task_defaults_and_fields() -> None:
    task = Task("custom")
    assert task.type == "custom"
    assert task.target is None and task.label is None and task.tolerance is None
    assert task.color == "purple" and task.duration == 2.0
    assert task.schedule == "minimum_jerk" and task.params == {}
    aimed = Task("custom", target=[1, 2], label="A", color="#00ff00", tolerance=0.01)
    assert isinstance(aimed.target, np.ndarray)
    assert aimed.target.dtype == np.float64 and aimed.target.shape == (2,)
    assert aimed.target.tolist() == [1.0, 2.0]


def test_task_from_dict_reads_a_target_table(builtins: None) -> None:
    task = Task.from_dict(
        {
            "type": "reaching",
            "target": {
                "pos": [0.5, 1.0],
                "label": "goal",
                "color": "darkorange",
                "tolerance": 0.02,
            },
        }
    )
    assert task.target is not None and task.target.tolist() == [0.5, 1.0]
    assert (task.label, task.color, task.tolerance) == ("goal", "darkorange", 0.02)


def test_task_params_hold_every_other_key_verbatim(builtins: None) -> None:
    register_task_type("my_custom_task")
    task = Task.from_dict({"type": "my_custom_task", "speed": 3, "path": {"a": [1, 2]}})
    assert task.params == {"speed": 3, "path": {"a": [1, 2]}}


@pytest.mark.parametrize(
    ("section", "fragment"),
    [
        ({"target": [0.5, 1.0]}, "type"),
        ({"type": "no_such_task_type"}, "reaching"),  # lists the valid ones
        ({"type": "reaching", "target": [0.5, 1.0], "dt": 0.01}, "moved to the [simulator] table"),
        (
            {"type": "reaching", "target": [0.5, 1.0], "enforce_limits": False},
            "moved to the [simulator] table",
        ),
        ({"type": "reaching"}, "target"),
        ({"type": "reaching", "target": [0.5]}, "target"),
        ({"type": "reaching", "target": [0.5, "x"]}, "target"),
    ],
)
def test_task_from_dict_errors(builtins: None, section: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ValueError) as caught:
        Task.from_dict(section)
    assert fragment in str(caught.value)


def test_an_unregistered_task_type_lists_the_valid_ones(builtins: None) -> None:
    with pytest.raises(ValueError) as caught:
        Task.from_dict({"type": "no_such_task_type"})
    for name in task_types():
        assert name in str(caught.value)


def test_task_from_toml_reads_the_task_table(builtins: None, tmp_path: Path) -> None:
    path = tmp_path / "task.toml"
    path.write_text('[task]\ntype = "reaching"\ntarget = [0.5, 1.0]\nduration = 1.5\n')
    task = Task.from_toml(path)
    assert task.type == "reaching" and task.duration == 1.5
    assert task.target is not None and task.target.tolist() == [0.5, 1.0]


def test_require_target_returns_the_array_or_says_the_controller_needs_one() -> None:
    assert Task("custom", target=[0.1, 0.2]).require_target().tolist() == [0.1, 0.2]
    with pytest.raises(ValueError, match="controller needs one"):
        Task("periodic_curve").require_target()


@pytest.mark.parametrize("color", ["purple", "DarkOrange", "lightslategrey", "#a0b1c2"])
def test_qt_svg_colour_names_and_hex_are_accepted(builtins: None, color: str) -> None:
    task = Task.from_dict({"type": "reaching", "target": {"pos": [0.5, 1.0], "color": color}})
    assert task.color == color


@pytest.mark.parametrize("color", ["purpel", "#12345", "rgb(1,2,3)", ""])
def test_an_invalid_colour_is_an_error(builtins: None, color: str) -> None:
    with pytest.raises(ValueError, match="color"):
        Task.from_dict({"type": "reaching", "target": {"pos": [0.5, 1.0], "color": color}})
    with pytest.raises(ValueError, match="color"):
        Task("custom", color=color)


def test_without_a_tolerance_nothing_reports_reached_or_failed(builtins: None) -> None:
    config = _short(_reach_config())
    config["task"]["target"] = [0.55, 1.21]  # no tolerance
    log = run_scenario(scenario_from_config(config))
    metrics = api.run_metrics(log)["reach"]
    assert metrics["reached"] is None
    assert metrics["tolerance"] is None


# --------------------------------------------------------------------------------------
# Functions
# --------------------------------------------------------------------------------------
def test_load_scenario_returns_a_scenario_with_its_source_config(builtins: None) -> None:
    scenario = load_scenario(REACH)
    assert isinstance(scenario, Scenario)
    assert set(scenario.source_config or {}) >= {"skeleton", "initial", "task", "controller"}
    assert scenario.controller is not None


@pytest.mark.parametrize("section", ["task", "controller"])
def test_scenario_from_config_requires_task_and_controller(builtins: None, section: str) -> None:
    config = _reach_config()
    del config[section]
    with pytest.raises(ValueError, match=rf"\[{section}\]"):
        scenario_from_config(config)


def test_scenario_from_config_keeps_the_data_as_source_config(builtins: None) -> None:
    config = _reach_config()
    scenario = scenario_from_config(config)
    assert scenario.source_config == config


def test_scenario_from_config_inlines_reference_samples(builtins: None) -> None:
    scenario = load_scenario(EXAMPLES / "track_recorded.toml")
    task_table = (scenario.source_config or {})["task"]
    assert "file" not in task_table and "reference" in task_table


def test_scenario_from_log_returns_the_scenario_and_the_run(builtins: None) -> None:
    log = run_scenario(load_scenario(REACH), duration=0.1)
    result = scenario_from_log(log)
    assert isinstance(result, tuple) and len(result) == 2
    scenario, run = result
    assert isinstance(scenario, Scenario)
    assert run["duration"] == 0.1 and run["dt"] == 0.002
    assert run["grav_vec"] == [0.0, 0.0] and run["enforce_limits"] is True


def test_scenario_from_log_without_a_config_is_a_value_error() -> None:
    log = api.StateLog.from_channels({"time": np.zeros(1), "tip": np.zeros((1, 2))})
    with pytest.raises(ValueError):
        scenario_from_log(log)


def test_run_scenario_defaults_and_overrides(builtins: None) -> None:
    scenario = scenario_from_config(_short(_reach_config(), 0.2))
    log = run_scenario(scenario)
    run = log.extra["run"]
    assert run["duration"] == 0.2 and run["dt"] == 0.002
    assert run["grav_vec"] == [0.0, 0.0] and run["enforce_limits"] is True
    assert set(log.extra) >= {"source_config", "run", "provenance"}
    assert len(log) == 101
    other = run_scenario(
        scenario, duration=0.1, dt=0.005, grav_vec=[0.0, -9.81], enforce_limits=False
    )
    run = other.extra["run"]
    assert (run["duration"], run["dt"], run["enforce_limits"]) == (0.1, 0.005, False)
    assert run["grav_vec"] == [0.0, -9.81]
    assert len(other) == 21


def test_rerun_log_reproduces_and_needs_metadata(builtins: None) -> None:
    log = run_scenario(load_scenario(REACH), duration=0.1, grav_vec=[0.0, -9.81])
    again = rerun_log(log)
    np.testing.assert_array_equal(again["q"], log["q"])
    with pytest.raises(ValueError):
        rerun_log(api.StateLog.from_channels({"time": np.zeros(1), "tip": np.zeros((1, 2))}))


def test_export_scenario_toml_writes_a_file_load_scenario_reads_back(
    builtins: None, tmp_path: Path
) -> None:
    log = run_scenario(load_scenario(REACH), duration=0.1)
    path = tmp_path / "exported.toml"
    export_scenario_toml(log, path)
    again = run_scenario(load_scenario(path))
    np.testing.assert_array_equal(again["q"], log["q"])


def test_load_reference_log_raises_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_reference_log(tmp_path / "missing.sklog.npz")


def test_build_controller_accepts_every_documented_source(builtins: None, tmp_path: Path) -> None:
    scenario = load_scenario(REACH)
    path = tmp_path / "ctrl.toml"
    path.write_text('[controller]\ntype = "joint_pd"\nkp = 10.0\n')
    sources: list[Any] = [
        {"type": "joint_pd", "kp": 10.0},
        {"controller": {"type": "joint_pd", "kp": 10.0}},
        path,
        str(path),
        "joint_pd",
    ]
    for source in sources:
        built = build_controller(source, skeleton=scenario.skeleton, task=scenario.task)
        assert isinstance(built, api.Controller)
    for bad in ({"kp": 1.0}, {"type": "no_such_controller"}, "no_such_controller"):
        with pytest.raises(ValueError):
            build_controller(bad, skeleton=scenario.skeleton, task=scenario.task)


def test_the_builder_receives_the_table_without_type_plus_dt(builtins: None) -> None:
    seen: list[dict[str, Any]] = []

    def builder(params: dict[str, Any], skeleton: Any, task: Any) -> Any:
        seen.append(dict(params))
        return api.Controller()

    register_controller("recording_builder", builder)
    scenario = load_scenario(REACH)
    build_controller(
        {"type": "recording_builder", "gain": 2.0},
        skeleton=scenario.skeleton,
        task=scenario.task,
        dt=0.004,
    )
    (params,) = seen
    assert "type" not in params and params["gain"] == 2.0 and params["dt"] == 0.004
    defaults = inspect.signature(build_controller).parameters["dt"].default
    assert defaults == 0.002


def test_register_controller_returns_none_and_registering_again_replaces(
    builtins: None,
) -> None:
    def first(params: Any, skeleton: Any, task: Any) -> Any:
        return api.Controller()

    class Second(api.Controller):
        pass

    def second(params: Any, skeleton: Any, task: Any) -> Any:
        return Second()

    assert register_controller("twice_registered", first) is None
    register_controller("twice_registered", second)
    scenario = load_scenario(REACH)
    built = build_controller("twice_registered", skeleton=scenario.skeleton, task=scenario.task)
    assert isinstance(built, Second)
    # Replacing also works for a name a plugin provides: the user's call wins.
    register_controller("joint_pd", second)
    assert isinstance(
        build_controller("joint_pd", skeleton=scenario.skeleton, task=scenario.task), Second
    )


def test_register_task_type_is_idempotent(builtins: None) -> None:
    assert register_task_type("idempotent_task") is None
    register_task_type("idempotent_task")
    assert task_types().count("idempotent_task") == 1
    register_task_type("reaching")  # a registered one stays as it was
    assert Task.from_dict({"type": "reaching", "target": [0.5, 1.0]}).target is not None


def test_register_reference_builder_calls_builder_with_skeleton_and_task(
    builtins: None,
) -> None:
    calls: list[tuple[Any, ...]] = []
    reach = scenario_from_config(_short(_reach_config()))

    def builder(*args: Any) -> Any:
        calls.append(args)
        skeleton = args[0]
        zero = np.zeros((1, skeleton.num_joints))
        return skelarm.SampledJointReference([0.0], skeleton.q[None, :], zero, zero)

    register_task_type("hold_here")
    assert register_reference_builder("hold_here", builder) is None
    assert "hold_here" in reference_builders()
    config = _short(_reach_config())
    config["task"] = {"type": "hold_here", "duration": 0.1}
    config["controller"] = {"type": "joint_pd"}
    log = run_scenario(scenario_from_config(config))
    assert len(calls) >= 1 and all(len(args) == 2 for args in calls)
    skeleton, task = calls[0]
    assert isinstance(skeleton, type(reach.skeleton)) and isinstance(task, Task)
    np.testing.assert_allclose(log["q"][-1], log["q"][0], atol=1e-9)


def test_listings_are_sorted_tuples_of_names(builtins: None) -> None:
    for listing in (controller_types(), task_types(), reference_builders()):
        assert isinstance(listing, tuple)
        assert list(listing) == sorted(listing)
        assert all(isinstance(name, str) for name in listing)
    assert {"joint_pd", "computed_torque"} <= set(controller_types())
    assert {"reaching", "periodic_curve"} <= set(task_types())
    assert "reaching" in reference_builders()


def _multi(active: int | None = None) -> Task:
    table: dict[str, Any] = {
        "type": "multi_target_reaching",
        "targets": [
            {"pos": [0.5, 1.0], "label": "A", "color": "orange", "tolerance": 0.02},
            [1.2, 0.4],
        ],
    }
    if active is not None:
        table["active"] = active
    return Task.from_dict(table)


def test_multi_target_helpers(builtins: None) -> None:
    task = _multi()
    assert active_target_index(task) == 0
    specs = multi_target_specs(task)
    assert isinstance(specs, list) and len(specs) == 2
    pos, label, color, tolerance = specs[0]
    assert list(pos) == [0.5, 1.0] and (label, color, tolerance) == ("A", "orange", 0.02)
    pos, label, color, tolerance = specs[1]
    assert list(pos) == [1.2, 0.4] and (label, tolerance) == (None, None)
    second = _multi(active=1)
    assert active_target_index(second) == 1
    assert apply_active_target(second) is None
    assert second.target is not None and second.target.tolist() == [1.2, 0.4]
    assert (second.label, second.tolerance) == (None, None)
    with pytest.raises(ValueError):
        multi_target_specs(Task("multi_target_reaching"))
    out_of_range = _multi()
    out_of_range.params["active"] = 5
    with pytest.raises(ValueError):
        apply_active_target(out_of_range)


# --------------------------------------------------------------------------------------
# Files and command lines
# --------------------------------------------------------------------------------------
def _embedded(log_path: Path) -> dict[str, Any]:
    return dict(api.StateLog.load(log_path).extra["source_config"])


def test_a_controller_file_setting_only_kd_gets_the_default_kp(
    builtins: None, skelarm_cli: Any, tmp_path: Path
) -> None:
    override = tmp_path / "kd.toml"
    override.write_text("[controller]\nkd = 5.0\n")
    log = tmp_path / "run.sklog.npz"
    result = skelarm_cli("run", REACH, "--controller", override, "--duration", "0.1", "--save", log)
    assert result.exit_code == 0, result.stderr
    assert _embedded(log)["controller"] == {"type": "computed_torque", "kd": 5.0}


def test_a_task_file_switches_the_curve(builtins: None, skelarm_cli: Any, tmp_path: Path) -> None:
    override = tmp_path / "circle.toml"
    override.write_text(
        '[task]\ntype = "periodic_curve"\ncurve = "circle"\nradius = 0.3\n'
        "center = [0.9, 0.7]\nperiod = 2.0\nloops = 1\n"
    )
    log = tmp_path / "run.sklog.npz"
    result = skelarm_cli("run", ELLIPSE, "--task", override, "--duration", "0.1", "--save", log)
    assert result.exit_code == 0, result.stderr
    task = _embedded(log)["task"]
    assert task["curve"] == "circle" and "a" not in task and "b" not in task


def test_a_problem_in_an_override_file_names_that_file(
    builtins: None, skelarm_cli: Any, tmp_path: Path
) -> None:
    override = tmp_path / "bad_gain.toml"
    override.write_text('[controller]\ntype = "joint_pd"\nkp = -1.0\n')
    result = skelarm_cli("run", REACH, "--controller", override)
    assert result.exit_code == 2
    assert f"{override}: [controller].kp" in result.stderr
    assert f"{REACH}: [controller]" not in result.stderr


def test_other_tables_in_an_override_file_are_reported_as_ignored(
    builtins: None, skelarm_cli: Any, tmp_path: Path
) -> None:
    override = tmp_path / "mixed.toml"
    override.write_text(
        '[controller]\ntype = "joint_pd"\n\n[simulator]\ndt = 0.5\n\n[task]\nduration = 9.0\n'
    )
    result = skelarm_cli("run", REACH, "--controller", override, "--duration", "0.1")
    assert result.exit_code == 0, result.stderr
    assert "warning:" in result.stderr and str(override) in result.stderr
    assert "[simulator]" in result.stderr and "[task]" in result.stderr
    assert "ignored" in result.stderr


@pytest.mark.parametrize(
    ("config_path", "key", "value"),
    [
        (ELLIPSE, "schedule", "minimum_jerk"),
        (ELLIPSE, "schedule", "bogus"),
        (ELLIPSE, "target", [0.5, 0.5]),
        (EXAMPLES / "track_recorded.toml", "schedule", "cubic"),
        (EXAMPLES / "track_recorded_joints.toml", "target", [0.5, 0.5]),
    ],
)
def test_a_key_the_task_type_does_not_use_is_an_error_naming_it(
    builtins: None, config_path: Path, key: str, value: Any
) -> None:
    import tomllib

    config = tomllib.loads(config_path.read_text(encoding="utf-8"))
    config["task"][key] = value
    with pytest.raises(ValueError, match=rf"\[task\]\.{key}"):
        scenario_from_config(config, base_dir=config_path.parent)


def test_an_absurd_duration_is_a_config_error_naming_the_key(builtins: None) -> None:
    config = _reach_config()
    config["task"]["duration"] = 1e308
    with pytest.raises(api.ConfigError, match=r"\[task\]\.duration"):
        scenario_from_config(config)
    config["task"]["duration"] = 1e6  # 5e8 steps of 2 ms: refused before allocating
    with pytest.raises(api.ConfigError, match=r"\[task\]\.duration"):
        scenario_from_config(config)


def test_override_rules_hold_through_the_seed_scripts(tmp_path: Path) -> None:
    override = tmp_path / "kd.toml"
    override.write_text("[controller]\nkd = 5.0\n\n[initial]\nq = [0.0, 0.0]\n")
    log = tmp_path / "run.sklog.npz"
    env = {k: v for k, v in os.environ.items() if not k.startswith("SKELARM_")} | {
        "QT_QPA_PLATFORM": "offscreen"
    }
    done = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "reaching_simulator.py"),
            str(REACH),
            "--controller",
            str(override),
            "--duration",
            "0.1",
            "--save",
            str(log),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "[initial]" in done.stderr and "ignored" in done.stderr
    config = _embedded(log)
    assert config["controller"] == {"type": "computed_torque", "kd": 5.0}
    assert config["initial"] == {"q": [34.4, 57.3]}  # the ignored table changed nothing
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\ntype = "joint_pd"\nkp = -1.0\n')
    refused = subprocess.run(
        [
            sys.executable,
            str(REPO / "tools" / "reaching_simulator.py"),
            str(REACH),
            "--controller",
            str(bad),
            "--save",
            str(tmp_path / "x.sklog.npz"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert refused.returncode == 2
    assert f"{bad}: [controller].kp" in refused.stderr


# --------------------------------------------------------------------------------------
# Installed distributions (a real temporary virtual environment)
# --------------------------------------------------------------------------------------
IMPORT_TIME_MODULE = '''
"""Registers through the documented runtime API when skelarm imports it."""
import numpy as np
import skelarm
from skelarm.scenario import register_controller, register_task_type


class Still(skelarm.Controller):
    def control(self, t, skeleton):
        return np.zeros(skeleton.num_joints)


register_task_type("still_task")
register_controller("still", lambda params, skeleton, task: Still())
'''

TWIN_MODULE = """
import numpy as np
import skelarm
from skelarm import ControllerSpec


class Zero(skelarm.Controller):
    def control(self, t, skeleton):
        return np.zeros(skeleton.num_joints)


@skelarm.hookimpl
def skelarm_controllers():
    return [
        ControllerSpec("twin", lambda p, s, t: Zero()),
        ControllerSpec("{own}", lambda p, s, t: Zero()),
    ]
"""


def _write_distribution(root: Path, name: str, module: str, source: str) -> Path:
    project = root / name
    (project / module).mkdir(parents=True)
    (project / module / "__init__.py").write_text(textwrap.dedent(source), encoding="utf-8")
    (project / "pyproject.toml").write_text(
        textwrap.dedent(
            f"""
            [project]
            name = "{name}"
            version = "0.0.1"
            dependencies = []

            [project.entry-points.skelarm]
            {module} = "{module}"

            [build-system]
            requires = ["hatchling>=1.25"]
            build-backend = "hatchling.build"

            [tool.hatch.build.targets.wheel]
            packages = ["{module}"]
            """
        ),
        encoding="utf-8",
    )
    return project


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    uv = shutil.which("uv")
    if uv is None:
        pytest.skip("uv is not installed")
    root = tmp_path_factory.mktemp("seedapi")
    projects = [
        _write_distribution(root, "skelarm-still", "skelarm_still", IMPORT_TIME_MODULE),
        _write_distribution(
            root, "skelarm-twin-a", "skelarm_twin_a", TWIN_MODULE.replace("{own}", "a_only")
        ),
        _write_distribution(
            root, "skelarm-twin-b", "skelarm_twin_b", TWIN_MODULE.replace("{own}", "b_only")
        ),
    ]
    env_dir = root / "env"
    env = {**os.environ, "VIRTUAL_ENV": str(env_dir)}
    steps = [
        [uv, "venv", "-q", str(env_dir), "--python", sys.executable],
        [
            uv,
            "pip",
            "install",
            "-q",
            "--offline",
            "--no-deps",
            str(REPO / "packages" / "skelarm"),
            *[str(p) for p in projects],
        ],
    ]
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, env=env, timeout=300)
        if done.returncode != 0:
            pytest.skip(f"cannot build the environment offline: {done.stderr.strip()[-300:]}")
    (site_packages,) = env_dir.glob("lib/python*/site-packages")
    (site_packages / "borrowed_dependencies.pth").write_text(
        "\n".join(site.getsitepackages()) + "\n"
    )
    yield env_dir


def _installed_skelarm(
    venv: Path, *args: str, plugins: str, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("SKELARM_")}
    env.pop("VIRTUAL_ENV", None)
    env["SKELARM_LOAD_PLUGINS"] = plugins
    return subprocess.run(
        [str(venv / "bin" / "skelarm"), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=cwd,
    )


def _robot_scenario(path: Path, task: str, controller: str) -> Path:
    config = {
        "skeleton": {"link": [{"length": 0.5, "mass": 1.0, "inertia": 0.02}]},
        "task": {"type": task, "duration": 0.01},
        "controller": {"type": controller},
    }
    path.write_text(tomli_w.dumps(config), encoding="utf-8")
    return path


def test_register_calls_at_import_time_of_an_installed_plugin_are_used_by_skelarm_run(
    venv: Path, tmp_path: Path
) -> None:
    listed = _installed_skelarm(venv, "plugins", "--json", plugins="skelarm_still")
    assert listed.returncode == 0, listed.stderr
    (entry,) = json.loads(listed.stdout)
    assert entry["distribution"] == "skelarm-still" and entry["error"] is None
    assert entry["provides"] == {"task type": ["still_task"], "controller": ["still"]}
    scenario = _robot_scenario(tmp_path / "still.toml", "still_task", "still")
    ran = _installed_skelarm(venv, "run", str(scenario), "--json", plugins="skelarm_still")
    assert ran.returncode == 0, ran.stderr
    assert json.loads(ran.stdout)["controller"] == "still"


def test_two_installed_distributions_providing_one_name_are_an_error_naming_both(
    venv: Path, tmp_path: Path
) -> None:
    both = "skelarm_still,skelarm_twin_a,skelarm_twin_b"
    twin = _robot_scenario(tmp_path / "twin.toml", "still_task", "twin")
    refused = _installed_skelarm(venv, "run", str(twin), plugins=both)
    assert refused.returncode == 2
    assert "skelarm-twin-a and skelarm-twin-b" in refused.stderr
    assert "SKELARM_DISABLE_PLUGINS" in refused.stderr
    # Every other name of both distributions stays usable, with a warning about the twin.
    for own in ("a_only", "b_only"):
        scenario = _robot_scenario(tmp_path / f"{own}.toml", "still_task", own)
        ran = _installed_skelarm(venv, "run", str(scenario), "--quiet", plugins=both)
        assert ran.returncode == 0, ran.stderr
        assert "warning: controller 'twin' is provided by both" in ran.stderr
    listed = _installed_skelarm(venv, "plugins", plugins=both)
    assert listed.returncode == 0
    assert "twin (AMBIGUOUS: unusable)" in listed.stdout
    assert "warning: controller 'twin'" in listed.stderr
