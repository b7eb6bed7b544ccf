"""A problem inside an override file (``--controller FILE``, ``--task FILE``,
``--initial FILE`` and their API / GUI equivalents) names THAT file and the key path,
never the base scenario (SEED_API.md "Files and command lines"; issues 11 and 15).

Every override kind × every entry: ``skelarm run``, `skelarm.load_scenario`, the seed
script, ``skelarm-gui`` (window and ``--save``), `skelarm_gui.launch` /
`prepare_scenario` (a path or a loaded scenario), ``skelarm-gui inspect`` /
``sandbox`` (``--initial``) and the simulator's F5 reload.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # the F5 test's window: no display

import pytest

from skelarm import ConfigError, load_scenario
from skelarm import cli as skelarm_cli

REPO = Path(__file__).resolve().parents[1]
REACH = REPO / "examples" / "reach.toml"

# kind -> (file text, the key path its problem is at). Each kind also as a bare table
# (a file without the [section] header is the table itself).
BAD = {
    "controller": ('[controller]\ntype = "computed_torque"\nkp = "x"\n', "[controller].kp"),
    "controller-bare": ('kp = 200.0\nkd = "fast"\n', "[controller].kd"),
    "task": (
        '[task]\ntype = "reaching"\nduration = 2.0\n'
        "target = { pos = [0.5, 1.0], tolerance = -0.01 }\n",
        "[task.target].tolerance",
    ),
    "task-bare": ('type = "reaching"\nduration = 2.0\ntarget = [0.5]\n', "[task].target"),
    "initial": ("[initial]\nq = [10.0]\n", "[initial].q"),
    "initial-bare": ('q = [10.0, "x"]\n', "[initial].q"),
}


@pytest.fixture(params=sorted(BAD))
def bad(request, tmp_path, plugins) -> tuple[str, Path, str]:
    """(override flag name, the bad file, the key path its problem is at), with the
    installed plugins as the default registry."""
    name = request.param
    text, where = BAD[name]
    path = tmp_path / f"bad-{name}.toml"
    path.write_text(text, encoding="utf-8")
    return name.split("-")[0], path, where


def assert_names_the_override(message: str, override: Path, where: str) -> None:
    assert f"{override}: {where}" in message, message
    assert f"{REACH}: {where.split('.')[0]}" not in message, message  # not the base


def _run(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["QT_QPA_PLATFORM"] = "offscreen"
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, env=env, timeout=300
    )


def test_skelarm_run(bad, capsys):
    kind, override, where = bad
    assert skelarm_cli.main(["run", str(REACH), f"--{kind}", str(override)]) == 2
    assert_names_the_override(capsys.readouterr().err, override, where)


def test_load_scenario_with_an_override_file(bad):
    kind, override, where = bad
    with pytest.raises(ConfigError) as caught:
        load_scenario(REACH, **{kind: override})
    assert_names_the_override(str(caught.value), override, where)
    assert any(p.source == str(override) for p in caught.value.problems)


def test_the_seed_script(bad):
    kind, override, where = bad
    script = REPO / "tools" / "reaching_simulator.py"
    result = _run(str(script), str(REACH), f"--{kind}", str(override), "--save", "x.sklog.npz")
    assert result.returncode == 2
    assert_names_the_override(result.stderr, override, where)


@pytest.mark.parametrize("save", [False, True], ids=["window", "save"])
def test_skelarm_gui(bad, save, capsys, tmp_path):
    from skelarm_gui import cli

    kind, override, where = bad
    argv = [str(REACH), f"--{kind}", str(override)]
    if save:
        argv += ["--save", str(tmp_path / "run.sklog.npz")]
    assert cli.main(argv) == 2  # before any window opens
    assert_names_the_override(capsys.readouterr().err, override, where)
    assert not (tmp_path / "run.sklog.npz").exists()


def test_skelarm_gui_launch_and_prepare_scenario(bad):
    from skelarm_gui import launch
    from skelarm_gui.app import prepare_scenario

    kind, override, where = bad
    with pytest.raises(ConfigError) as caught:
        launch(REACH, **{kind: override})
    assert_names_the_override(str(caught.value), override, where)
    # An already loaded scenario with an override file (a script's `launch(scenario, …)`).
    with pytest.raises(ConfigError) as caught:
        prepare_scenario(load_scenario(REACH), **{kind: override}, enforce_limits=False)
    assert_names_the_override(str(caught.value), override, where)


@pytest.mark.parametrize("window", ["inspect", "sandbox"])
def test_skelarm_gui_robot_windows_initial(window, tmp_path, capsys, plugins):
    from skelarm_gui import cli

    for name in ("initial", "initial-bare"):
        text, where = BAD[name]
        override = tmp_path / f"{name}.toml"
        override.write_text(text, encoding="utf-8")
        assert cli.main([window, str(REACH), "--initial", str(override)]) == 2
        assert_names_the_override(capsys.readouterr().err, override, where)


def test_f5_reload_names_the_override_file_and_keeps_the_run(bad, qtbot):
    from skelarm_gui.app import prepare_scenario
    from skelarm_gui.simulator import SimulatorWindow

    kind, override, where = bad
    good = override.with_name("good.toml")
    good.write_text(
        {
            "controller": '[controller]\ntype = "computed_torque"\nkp = 100.0\nkd = 20.0\n',
            "task": '[task]\ntype = "reaching"\nduration = 2.0\ntarget = [0.5, 1.0]\n',
            "initial": "[initial]\nq = [30.0, 60.0]\n",
        }[kind],
        encoding="utf-8",
    )
    window = SimulatorWindow(
        prepare_scenario(REACH, **{kind: good}),
        autostart=False,
        reloader=lambda: prepare_scenario(REACH, **{kind: good}),
    )
    qtbot.addWidget(window)
    session = window.session
    good.write_text(override.read_text(encoding="utf-8"), encoding="utf-8")  # the user's edit
    assert window.reload() is False
    assert window.session is session  # the run goes on
    assert window.message.startswith("reload failed:")
    assert_names_the_override(window.message, good, where)
