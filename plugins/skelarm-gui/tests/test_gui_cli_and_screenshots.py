"""The ``skelarm-gui`` command (headless --save, flags, subcommands) and that every
window renders to a non-blank PNG."""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pytest
from PySide6.QtGui import QImage

import skelarm_gui
from skelarm import StateLog, compare_logs, load_scenario, rerun_log
from skelarm.seedcli import add_scenario_arguments, scenario_from_args
from skelarm_gui import app, cli
from skelarm_gui.inspector import KinematicsInspector
from skelarm_gui.sandbox import DynamicsSandbox
from skelarm_gui.simulator import SimulatorWindow


def test_save_runs_headless_with_the_seed_flags_and_writes_a_rerunnable_log(
    registry, reach_file, tmp_path, capsys
):
    out = tmp_path / "run.sklog.npz"
    code = cli.main(
        [
            str(reach_file),
            "--pose",
            "20,45",
            "--no-joint-limits",
            "--duration",
            "0.5",
            "--save",
            str(out),
        ]
    )
    assert code == 0
    assert f"to {out}" in capsys.readouterr().out
    log = StateLog.load(out)
    assert len(log) == 251
    np.testing.assert_allclose(log["q"][0], np.deg2rad([20.0, 45.0]))
    assert log.extra["run"]["enforce_limits"] is False
    assert compare_logs(log, rerun_log(log, registry=registry)) == []


def test_task_and_controller_override_files_replace_their_tables(registry, reach_file, tmp_path):
    task = tmp_path / "task.toml"
    task.write_text("[task]\ntarget = [0.1, 0.7]\n", encoding="utf-8")
    controller = tmp_path / "ctrl.toml"
    controller.write_text('[controller]\ntype = "gui_spring"\nk = 80.0\n', encoding="utf-8")
    parser = argparse.ArgumentParser()
    add_scenario_arguments(parser)
    args = parser.parse_args(
        [str(reach_file), "--task", str(task), "--controller", str(controller)]
    )
    scenario = scenario_from_args(args)
    assert scenario.task.target.tolist() == [0.1, 0.7]
    assert scenario.controller_config["k"] == 80.0


def test_a_bad_scenario_is_one_clear_message_and_exit_code_2(registry, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        "[skeleton]\n[[skeleton.link]]\nlength = -1\nmass = 1\ninertia = 0.1\n", encoding="utf-8"
    )
    assert cli.main([str(bad), "--save", str(tmp_path / "x.sklog.npz")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "length" in err and "Traceback" not in err


def test_bad_pose_is_rejected_by_the_parser(registry, reach_file):
    with pytest.raises(SystemExit):
        cli.main([str(reach_file), "--pose", "20,abc", "--save", "x.sklog.npz"])


def test_play_without_a_player_module_says_so(monkeypatch, capsys):
    # An earlier test may have imported the player: hide the package attribute too,
    # or `from skelarm_gui import player` would find it without importing.
    monkeypatch.delattr(skelarm_gui, "player", raising=False)
    monkeypatch.setitem(sys.modules, "skelarm_gui.player", None)  # import fails
    assert cli.main(["play", "run.sklog.npz"]) == 2
    assert "player is not available" in capsys.readouterr().err


def test_the_window_that_fits_a_scenario(qtbot, registry, reach_file, robot_file):
    controlled = app.open_window(load_scenario(reach_file))
    robot_only = app.open_window(load_scenario(robot_file))
    inspector = app.open_window(load_scenario(robot_file), kind="inspector")
    for window in (controlled, robot_only, inspector):
        qtbot.addWidget(window)
    controlled.timer.stop()
    robot_only.timer.stop()
    assert isinstance(controlled, SimulatorWindow)
    assert isinstance(robot_only, DynamicsSandbox)
    assert isinstance(inspector, KinematicsInspector)


def test_prepare_scenario_folds_no_joint_limits_into_the_config(registry, reach_file):
    scenario = app.prepare_scenario(reach_file, enforce_limits=False, pose=[10.0, 20.0])
    assert scenario.simulator.enforce_limits is False
    assert scenario.config["simulator"]["enforce_limits"] is False
    assert scenario.config["initial"]["q"] == [10.0, 20.0]


def _distinct_colors(image: QImage) -> int:
    return len(
        {image.pixel(x, y) for x in range(0, image.width(), 4) for y in range(0, image.height(), 4)}
    )


def test_every_window_renders_to_a_non_blank_png(
    qtbot, registry, multi_spring_file, robot_file, tmp_path
):
    simulator = SimulatorWindow(load_scenario(multi_spring_file), autostart=False, show_com=True)
    sandbox = DynamicsSandbox(load_scenario(robot_file), autostart=False)
    inspector = KinematicsInspector(load_scenario(robot_file))
    for name, window in (("simulator", simulator), ("sandbox", sandbox), ("inspector", inspector)):
        qtbot.addWidget(window)
        window.show()
        qtbot.waitExposed(window)
        if hasattr(window, "advance"):
            window.advance(100)
        path = tmp_path / f"{name}.png"
        assert window.grab().save(str(path))
        image = QImage(str(path))
        assert image.width() > 600 and image.height() > 400
        assert _distinct_colors(image) > 50, name


def test_loading_the_plugin_and_the_cli_does_not_import_qt():
    import subprocess

    code = (
        "import sys, skelarm, skelarm_gui, skelarm_gui.cli, skelarm_gui.plugin;"
        "skelarm.Registry.from_plugins(skelarm_gui.plugin, strict=True);"
        "print(any(m.startswith('PySide6') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_record_opens_the_teach_recorder_from_the_installed_command(
    monkeypatch, robot_file, tmp_path, capsys
):
    # The recorder was only reachable through the repository's tools/ script:
    # `skelarm-gui record ROBOT.toml` failed with "unrecognized arguments".
    from PySide6.QtWidgets import QApplication

    from skelarm_gui import recorder

    opened = []

    def run(app, prog):
        windows = [w for w in QApplication.topLevelWidgets() if w.isVisible()]
        opened.extend((prog, w) for w in windows if isinstance(w, recorder.TeachRecorderWindow))
        for window in windows:
            window.close()
        return 0

    monkeypatch.setattr(recorder, "run_until_closed", run)
    out = tmp_path / "teach.sklog.npz"
    assert cli.main(["record", str(robot_file), "--mode", "dynamics", "--output", str(out)]) == 0
    assert len(opened) == 1
    prog, window = opened[0]
    assert prog == "skelarm-gui record"
    assert window.recorder.mode == "dynamics" and window.output == out
    assert cli.main(["record", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["record", "--help"])
    assert "usage: skelarm-gui record" in capsys.readouterr().out
    cli.main([])
    assert "skelarm-gui record ROBOT.toml" in capsys.readouterr().err
