"""The seed scripts' shared front end (skelarm.seedcli) driving the classic trackers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import Registry, StateLog, compare_logs, load_scenario, run_scenario, seedcli
from skelarm_ctrl_classic import plugin
from skelarm_tasks_reaching import plugin as reaching_plugin

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
REACH = str(EXAMPLES / "reach.toml")


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry.from_plugins(reaching_plugin, plugin)


def run(registry: Registry, *argv: str, active: bool = False) -> int:
    return seedcli.run_simulator_script(
        list(argv), prog="test", description="test", active=active, registry=registry
    )


def test_save_runs_headless_and_prints_the_reach_metrics(
    registry: Registry, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "reach.sklog.npz"
    assert run(registry, REACH, "--save", str(out)) == 0
    log = StateLog.load(out)
    assert len(log) == 1001
    printed = capsys.readouterr().out
    assert "reach.final_tip_error = " in printed and "reach.reached = True" in printed


def test_every_flag_lands_in_the_embedded_config(registry: Registry, tmp_path: Path) -> None:
    out = tmp_path / "run.sklog.npz"
    code = run(
        registry,
        REACH,
        "--save", str(out),
        "--controller", str(EXAMPLES / "controllers" / "joint_pd.toml"),
        "--task", str(EXAMPLES / "tasks" / "lower_target.toml"),
        "--pose", "20,45",
        "--no-joint-limits",
        "--duration", "1.5",
    )  # fmt: skip
    assert code == 0
    log = StateLog.load(out)
    config = log.extra["source_config"]
    assert config["controller"]["type"] == "joint_pd"
    assert config["task"]["target"]["pos"] == [1.2, 0.4]
    assert config["task"]["duration"] == 1.5
    assert config["initial"]["q"] == [20.0, 45.0]
    assert config["simulator"]["enforce_limits"] is False
    assert len(log) == 751
    np.testing.assert_allclose(log["q"][0], np.deg2rad([20.0, 45.0]))


def test_active_flag_picks_the_multi_target(registry: Registry, tmp_path: Path) -> None:
    out = tmp_path / "mt.sklog.npz"
    assert (
        run(
            registry,
            str(EXAMPLES / "multi_target.toml"),
            "--active",
            "1",
            "--save",
            str(out),
            active=True,
        )
        == 0
    )
    log = StateLog.load(out)
    assert log.extra["source_config"]["task"]["active"] == 1
    assert np.linalg.norm(log["tip"][-1] - [1.3, 0.6]) < 1e-3


def test_saved_log_exports_to_a_scenario_that_reruns_identically(
    registry: Registry, tmp_path: Path
) -> None:
    out = tmp_path / "reach.sklog.npz"
    edited = tmp_path / "edited.toml"
    assert run(registry, REACH, "--save", str(out), "--pose", "30,50") == 0
    assert seedcli.export_config_main([str(out), "--output", str(edited)]) == 0
    again = run_scenario(load_scenario(edited, registry=registry))
    assert compare_logs(StateLog.load(out), again) == []


def test_bad_input_is_one_message_and_exit_code_2(
    registry: Registry, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    override = tmp_path / "bad.toml"
    override.write_text('[controller]\ntype = "computed_torque"\nkp = -5\n')
    code = run(
        registry, REACH, "--controller", str(override), "--save", str(tmp_path / "x.sklog.npz")
    )
    assert code == seedcli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    # The problem is in the override file, so that file is named.
    assert f"{override}: [controller].kp must be >= 0, got -5.0" in err
    assert "Traceback" not in err


def test_out_of_range_active_target_is_bad_input(
    registry: Registry, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = run(
        registry,
        str(EXAMPLES / "multi_target.toml"),
        "--active",
        "9",
        "--save",
        str(tmp_path / "x"),
        active=True,
    )
    assert code == seedcli.EXIT_BAD_INPUT
    assert "[task].active is 9, out of range for 4 targets" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_diverging_run_exits_1_and_keeps_its_frames(
    registry: Registry, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    override = tmp_path / "wild.toml"
    override.write_text('[controller]\ntype = "joint_pd"\nkp = 1e300\nkd = 1e300\n')
    out = tmp_path / "diverged.sklog.npz"
    code = run(
        registry, REACH, "--controller", str(override), "--no-joint-limits", "--save", str(out)
    )
    assert code == seedcli.EXIT_DIVERGED
    assert "diverged" in capsys.readouterr().err
    assert 0 < len(StateLog.load(out)) < 1001


def test_without_save_and_without_the_gui_it_says_what_to_install(
    registry: Registry, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(seedcli, "_launch_gui", lambda: None)
    assert run(registry, REACH) == 2
    assert "needs skelarm-gui: pip install skelarm-gui" in capsys.readouterr().err


def test_without_save_the_gui_gets_the_scenario_with_its_overrides(
    registry: Registry, monkeypatch: pytest.MonkeyPatch
) -> None:
    launched: list[Any] = []

    def fake_launch(scenario: Any, **options: Any) -> int:
        launched.append(scenario)
        reload = options.pop("reload")
        assert callable(reload)  # F5 in the window reloads the scenario and its overrides
        assert options == {"show_com": False, "speed": 1.0, "record": True, "paused": False}
        return 0

    monkeypatch.setattr(seedcli, "_launch_gui", lambda: fake_launch)
    assert run(registry, REACH, "--pose", "10,20") == 0
    (scenario,) = launched
    assert scenario.config["initial"]["q"] == [10.0, 20.0]


def test_export_of_a_missing_log_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert seedcli.export_config_main([str(tmp_path / "nope.sklog.npz")]) == seedcli.EXIT_BAD_INPUT
    assert "nope.sklog.npz" in capsys.readouterr().err
