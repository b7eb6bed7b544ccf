"""Faulty plugins and hostile logs at run time (issue 18 items 3, 4, 8, 10, 11).

The faulty plugin is a real installed distribution (a ``*.dist-info`` with entry points
in a temporary site directory, loaded through ``importlib.metadata`` like any wheel):
controllers that raise mid-run, return text torques or change a channel's shape, a
raising builder and task hook, a command returning a non-int, a plugin calling
``sys.exit(3)`` at import and one with a misspelled hook. Ctrl-C is a real SIGINT to
a ``skelarm run --save`` subprocess. Hostile logs are real files.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import Registry, StateLog
from skelarm.testing import CliResult, RegistryFactory

Cli = Callable[..., CliResult]
MakeConfig = Callable[..., dict[str, Any]]

SKELARM_SCRIPT = Path(sys.executable).with_name("skelarm")

FAULTY_PLUGIN = textwrap.dedent(
    '''
    """A plugin whose code goes wrong in every way the kernel must survive."""
    import time

    import numpy as np

    import skelarm
    from skelarm import CommandSpec, Controller, ControllerSpec, TaskTypeSpec
    from skelarm.config import ConfigError, Problem


    class Raising(Controller):
        def control(self, t, skeleton):
            if t >= 0.05:
                raise ZeroDivisionError("the faulty controller divided by zero")
            return np.zeros(skeleton.num_joints)


    class TextTorque(Controller):
        def control(self, t, skeleton):
            return ["a lot", "of torque"] if t >= 0.05 else np.zeros(skeleton.num_joints)


    class ShapeShifter(Controller):
        channels = {"gain": skelarm.ChannelInfo("", "gain")}

        def __init__(self):
            self.t = 0.0

        def control(self, t, skeleton):
            self.t = t
            return np.zeros(skeleton.num_joints)

        def log_channels(self):
            return {"gain": np.zeros(2 if self.t < 0.05 else 3)}


    class Exiting(Controller):
        def control(self, t, skeleton):
            if t >= 0.05:
                raise SystemExit(7)  # sys.exit() mid-run
            return np.zeros(skeleton.num_joints)


    class WrongShape(Controller):
        def control(self, t, skeleton):
            return np.zeros(3 if t >= 0.05 else skeleton.num_joints)


    class ResetRaises(Controller):
        def reset(self, skeleton):
            raise KeyError("the faulty reset")

        def control(self, t, skeleton):
            return np.zeros(skeleton.num_joints)


    class BadDeclaration(Controller):
        channels = {"gain": 3}  # not a ChannelInfo

        def control(self, t, skeleton):
            return np.zeros(skeleton.num_joints)


    class Slow(Controller):
        def control(self, t, skeleton):
            if abs(t - 0.02) < 1e-9:  # some frames are recorded by now
                print("running", flush=True)
            time.sleep(0.001)
            return np.zeros(skeleton.num_joints)


    def plain(cls):
        return lambda params, skeleton, task: cls()


    def broken_builder(params, skeleton, task):
        return {}["no such key"]


    def broken_validate(task):
        raise RuntimeError("the faulty task hook broke")


    @skelarm.hookimpl
    def skelarm_controllers():
        return [
            ControllerSpec("raising", plain(Raising), "raises at 0.05 s"),
            ControllerSpec("text_torque", plain(TextTorque), "returns text"),
            ControllerSpec("shape_shifter", plain(ShapeShifter), "changes a channel's shape"),
            ControllerSpec("slow", plain(Slow), "sleeps every step"),
            ControllerSpec("exiting", plain(Exiting), "calls sys.exit at 0.05 s"),
            ControllerSpec("wrong_shape", plain(WrongShape), "returns 3 torques at 0.05 s"),
            ControllerSpec("reset_raises", plain(ResetRaises), "its reset raises"),
            ControllerSpec("bad_declaration", plain(BadDeclaration), "declares a channel badly"),
            ControllerSpec("broken_builder", broken_builder, "its builder raises"),
        ]


    @skelarm.hookimpl
    def skelarm_task_types():
        return [TaskTypeSpec("broken_task", summary="validate raises", validate=broken_validate)]


    @skelarm.hookimpl
    def skelarm_commands():
        return [CommandSpec("says-yes", "returns a string", lambda parser: None, lambda args: "yes")]
    '''
)


@pytest.fixture
def faulty(fake_site: Any, skelarm_registry: RegistryFactory, testplugin: Any) -> Registry:
    fake_site.install(
        "skelarm-faulty", "6.6", {"faulty": "faulty_plugin"}, {"faulty_plugin": FAULTY_PLUGIN}
    )
    return skelarm_registry("faulty", testplugin)


def scenario_with(
    make_config: MakeConfig, write_toml: Callable[..., Path], name: str, **tables: Any
) -> Path:
    config = make_config(**tables)
    config["task"]["duration"] = 0.2
    return write_toml(f"{name}.toml", config)


@pytest.mark.parametrize(
    ("controller", "says"),
    [
        ("raising", "ZeroDivisionError: the faulty controller divided by zero"),
        ("text_torque", "returning the torque ['a lot', 'of torque']"),
        ("shape_shifter", "logging its channels: ValueError: channel 'gain'"),
        # sys.exit() mid-run ended the process (exit 7) and lost the frames
        ("exiting", "computing the torque: SystemExit: 7"),
        # a plugin fault, not "simulation diverged"
        ("wrong_shape", "returning the torque: ValueError: shape (3,), expected (2,)"),
    ],
)
def test_a_controller_fault_mid_run_names_the_plugin_and_keeps_the_frames(
    faulty: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    tmp_path: Path,
    controller: str,
    says: str,
) -> None:
    path = scenario_with(make_config, write_toml, controller, controller={"type": controller})
    saved = tmp_path / "partial.sklog.npz"
    result = skelarm_cli("run", path, "--save", saved)
    assert result.exit_code == 1
    assert "faulty_plugin" in result.stderr and says in result.stderr, result.stderr
    assert "at t = 0.05 s (step 25)" in result.stderr
    assert "Traceback" not in result.stderr
    log = StateLog.load(saved)
    assert len(log) == 25  # frames 0..24, before the faulty step
    assert f"saved the 25 frames recorded before the failure to {saved}" in result.stderr


@pytest.mark.parametrize(
    ("controller", "says"),
    [
        ("reset_raises", "resetting: KeyError: 'the faulty reset'"),
        ("bad_declaration", "declaring its channels: AttributeError"),
    ],
)
@pytest.mark.parametrize("loop", ["auto", "python"])
def test_a_controller_fault_before_the_first_frame_names_the_plugin_and_keeps_the_file(
    faulty: Registry,
    skelarm_cli: Cli,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    tmp_path: Path,
    controller: str,
    says: str,
    loop: str,
) -> None:
    # A traceback before; and an empty log must not replace the one at --save.
    path = scenario_with(make_config, write_toml, controller, controller={"type": controller})
    saved_log = StateLog.from_channels({"time": np.arange(3.0)}).save(tmp_path / "old.sklog.npz")
    before = saved_log.read_bytes()
    result = skelarm_cli("run", path, "--save", saved_log, "--loop", loop)
    assert result.exit_code == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert "faulty_plugin" in result.stderr and says in result.stderr, result.stderr
    assert "at t = 0 s (step 0)" in result.stderr
    assert f"nothing was recorded, so {saved_log} was not written" in result.stderr
    assert saved_log.read_bytes() == before


def test_a_raising_builder_names_the_plugin(
    faulty: Registry, skelarm_cli: Cli, make_config: MakeConfig, write_toml: Callable[..., Path]
) -> None:
    path = scenario_with(make_config, write_toml, "b", controller={"type": "broken_builder"})
    for command in ("validate", "run"):
        result = skelarm_cli(command, path)
        assert result.exit_code == 1, result
        assert "building the controller 'broken_builder'" in result.stderr
        assert "KeyError" in result.stderr and "raised in faulty_plugin" in result.stderr


def test_a_raising_task_hook_names_the_plugin(
    faulty: Registry, skelarm_cli: Cli, make_config: MakeConfig, write_toml: Callable[..., Path]
) -> None:
    path = scenario_with(
        make_config, write_toml, "t", task={"type": "broken_task", "duration": 0.2}
    )
    result = skelarm_cli("run", path)
    assert result.exit_code == 1
    assert f"{path}: plugin code failed while loading the scenario" in result.stderr
    assert "RuntimeError: the faulty task hook broke (raised in faulty_plugin" in result.stderr


def test_a_command_returning_a_non_int_is_reported(faulty: Registry, skelarm_cli: Cli) -> None:
    result = skelarm_cli("says-yes")
    assert result.exit_code == 1
    assert "returned 'yes', not an exit code" in result.stderr


def _script(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(SKELARM_SCRIPT), *args],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
    )


def test_sys_exit_at_a_plugins_import_does_not_exit_every_command(fake_site: Any) -> None:
    fake_site.install(
        "skelarm-exits",
        "1.0",
        {"exits": "exits_plugin"},
        {"exits_plugin": "import sys\nsys.exit(3)\n"},
    )
    result = _script(
        "plugins",
        "--json",
        env={"SKELARM_LOAD_PLUGINS": "exits", "PYTHONPATH": str(fake_site.root)},
    )
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)
    assert entry["name"] == "exits" and entry["error"] == "SystemExit: 3"


def test_a_misspelled_hook_is_rejected(fake_site: Any, skelarm_registry: RegistryFactory) -> None:
    source = "import skelarm\n\n@skelarm.hookimpl\ndef skelarm_controler():\n    return []\n"
    fake_site.install("skelarm-typo", "1.0", {"typo": "typo_plugin"}, {"typo_plugin": source})
    registry = skelarm_registry("typo", strict=False)
    (info,) = registry.plugins
    assert info.error is not None and "skelarm_controler" in info.error


def test_ctrl_c_during_run_save_keeps_what_was_simulated(
    fake_site: Any, make_config: MakeConfig, write_toml: Callable[..., Path], tmp_path: Path
) -> None:
    fake_site.install(
        "skelarm-faulty", "6.6", {"faulty": "faulty_plugin"}, {"faulty_plugin": FAULTY_PLUGIN}
    )
    path = write_toml("slow.toml", make_config(controller={"type": "slow"}))
    saved = tmp_path / "interrupted.sklog.npz"
    testplugin_dir = str(Path(__file__).parent)
    env = {
        **os.environ,
        "SKELARM_LOAD_PLUGINS": "faulty,goal",
        "PYTHONPATH": os.pathsep.join([str(fake_site.root), testplugin_dir]),
    }
    goal = fake_site.root / "skelarm_goal-1.0.dist-info"
    goal.mkdir()
    (goal / "METADATA").write_text("Metadata-Version: 2.1\nName: skelarm-goal\nVersion: 1.0\n")
    (goal / "entry_points.txt").write_text("[skelarm]\ngoal = skelarm_testplugin\n")
    # A suite started in the background (`bash .ci/run &`) inherits SIGINT ignored, and
    # so would the child, which would then run its 100 s to the end. A handler installed
    # here while the child starts is reset to the default at its exec: the child gets
    # Ctrl-C as from a terminal whatever this process inherited.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen(
            [str(SKELARM_SCRIPT), "run", str(path), "--save", str(saved), "--duration", "100"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
    finally:
        if previous is not None:  # None: a handler installed outside Python, now gone
            signal.signal(signal.SIGINT, previous)
    assert process.stdout is not None
    assert process.stdout.readline() == "running\n"
    process.send_signal(signal.SIGINT)
    _, err = process.communicate()
    assert process.returncode == 130, err
    assert "interrupted; saved the" in err
    log = StateLog.load(saved)
    assert len(log) >= 10
    assert np.all(np.diff(log.time) > 0)


# -- hostile logs at run time --------------------------------------------------------------------
def _tampered(log: StateLog, path: Path, **channels: np.ndarray) -> Path:
    arrays = {name: np.array(log[name]) for name in log.channels}
    arrays.update(channels)
    forged = StateLog.from_channels(arrays, geometry=log.geometry, extra=log.extra)
    return forged.save(path)


def test_rerun_check_ignores_volatile_channels_and_tolerance_claimed_by_the_log(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    log = StateLog.load(saved_log)
    log.extra["run"]["volatile_channels"] = list(log.channels)
    log.extra["run"]["deterministic"] = False
    forged = _tampered(log, tmp_path / "forged.sklog.npz", q=np.zeros_like(log["q"]))
    result = skelarm_cli("rerun", forged, "--check")
    assert result.exit_code == 1, result.stdout
    assert "re-run DIFFERS" in result.stdout and "channel 'q' differs" in result.stdout


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("dt", "fast", "[run].dt must be a number, got 'fast'"),
        ("dt", -1.0, "[run].dt must be > 0, got -1.0"),
        ("duration", 1e300, "[run].duration is 1e+300 s at dt = 0.002 s"),
        ("gravity", [0.0], "[run].gravity must be two numbers"),
        ("friction", [1.0, 2.0, 3.0], "[run].friction needs one value or 2, got 3"),
        ("friction", "sticky", "[run].friction"),
        ("enforce_limits", "yes", "[run].enforce_limits must be true or false"),
    ],
)
def test_hostile_run_parameters_are_config_errors_with_key_paths(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path, key: str, value: Any, message: str
) -> None:
    log = StateLog.load(saved_log)
    log.extra["run"][key] = value
    path = log.save(tmp_path / "hostile.sklog.npz")
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2, result.stderr
    assert f"{path} (embedded run parameters): {message}" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_run_that_is_not_a_table_is_refused(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    log = StateLog.load(saved_log)
    log.extra["run"] = "everything"
    path = log.save(tmp_path / "hostile.sklog.npz")
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2
    assert "(embedded run parameters): run must be a table" in result.stderr


def test_a_bad_f_ext_channel_is_refused(skelarm_cli: Cli, saved_log: Path, tmp_path: Path) -> None:
    log = StateLog.load(saved_log)
    path = _tampered(log, tmp_path / "fext.sklog.npz", f_ext=np.zeros((len(log), 2)))
    assert skelarm_cli("rerun", path).exit_code == 0  # the right shape replays
    bad = np.zeros((len(log), 2))
    bad[3, 0] = np.inf
    path = _tampered(log, tmp_path / "fext2.sklog.npz", f_ext=bad)
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2
    assert "channel 'f_ext' must hold" in result.stderr


@pytest.mark.parametrize("time", ["soon", float("inf"), float("nan")])
def test_a_retarget_time_that_is_not_a_number_is_refused_naming_the_log(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path, time: Any
) -> None:
    # The older [time, target] form went through float() and round(): a traceback, exit 1.
    log = StateLog.load(saved_log)
    log.extra["run"]["interactive"] = {"retargets": [[time, 0]]}
    path = log.save(tmp_path / "retarget.sklog.npz")
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2, result.stderr
    assert f"{path} (embedded run parameters): [run.interactive.retargets][0]" in result.stderr
    assert "Traceback" not in result.stderr


def test_a_non_finite_tau_ext_channel_is_bad_input_not_a_diverged_run(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    log = StateLog.load(saved_log)
    pushes = np.zeros((len(log), 2))
    pushes[7, 1] = np.nan
    path = _tampered(log, tmp_path / "tau_ext.sklog.npz", tau_ext=pushes)
    result = skelarm_cli("rerun", path)
    assert result.exit_code == 2, result.stderr
    assert (
        f"{path} (embedded run parameters): [channels].tau_ext must be finite, row 7 is [0.0, nan]"
    ) in result.stderr
    pushes[7, 1] = 0.0
    assert skelarm_cli("rerun", _tampered(log, path, tau_ext=pushes)).exit_code == 0


@pytest.mark.parametrize("command", ["info", "rerun"])
def test_a_path_named_inside_a_log_is_never_opened(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path, command: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    secret = tmp_path / "secret.sklog.npz"
    StateLog.load(saved_log).save(secret)
    log = StateLog.load(saved_log)
    log.extra["source_config"]["task"]["file"] = "../" * 8 + str(secret).lstrip("/")
    path = log.save(tmp_path / "names-a-file.sklog.npz")
    opened: list[str] = []
    real_load = StateLog.load.__func__  # type: ignore[attr-defined]

    def spy(cls: type[StateLog], target: Any) -> StateLog:
        opened.append(str(target))
        return real_load(cls, target)

    monkeypatch.setattr(StateLog, "load", classmethod(spy))
    result = skelarm_cli(command, path)
    assert opened == [str(path)]
    if command == "rerun":
        assert result.exit_code == 2
        assert "[task].file names a file" in result.stderr
        assert "does not open files a log names" in result.stderr
    else:
        assert result.exit_code == 0
        assert "metrics: unavailable" in result.stdout


SLEEPY_PLUGIN = 'import time\n\nprint("importing", flush=True)\ntime.sleep(3600)\n'


def _declared_script(name: str) -> str:
    """The ``module:function`` a workspace pyproject declares for console script ``name``
    (read from the source, so a stale venv's generated script cannot hide a change)."""
    root = Path(__file__).resolve().parents[3]
    for pyproject in [
        root / "packages/skelarm/pyproject.toml",
        *root.glob("plugins/*/pyproject.toml"),
    ]:
        scripts = tomllib.loads(pyproject.read_text()).get("project", {}).get("scripts", {})
        if name in scripts:
            return str(scripts[name])
    pytest.skip(f"no workspace pyproject declares {name}")


@pytest.mark.parametrize(
    ("script", "args"),
    [("skelarm", ["plugins"]), ("skelarm-gui", ["SCENARIO", "--save", "out.sklog.npz"])],
)
def test_ctrl_c_while_the_plugins_import_ends_in_one_line_and_130(
    script: str,
    args: list[str],
    fake_site: Any,
    make_config: MakeConfig,
    write_toml: Callable[..., Path],
    tmp_path: Path,
) -> None:
    module, function = _declared_script(script).split(":")
    # What the installed console script runs (pip's and uv's generated wrapper).
    launcher = f"import sys\nfrom {module} import {function}\nsys.exit({function}())"
    fake_site.install(
        "skelarm-sleepy", "1.0", {"sleepy": "sleepy_plugin"}, {"sleepy_plugin": SLEEPY_PLUGIN}
    )
    scenario = str(write_toml("reach.toml", make_config()))
    env = {**os.environ, "PYTHONPATH": str(fake_site.root)}
    # As in test_ctrl_c_during_run_save_keeps_what_was_simulated: the child gets Ctrl-C's
    # default behaviour even when this suite was started with SIGINT ignored.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen(
            [
                sys.executable,
                "-c",
                launcher,
                *(scenario if a == "SCENARIO" else a for a in args),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tmp_path,
        )
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    assert process.stdout is not None
    assert process.stdout.readline() == "importing\n"  # the plugin is mid-import now
    process.send_signal(signal.SIGINT)
    _, err = process.communicate()
    assert process.returncode == 130, err
    assert err == f"{script}: interrupted\n"
