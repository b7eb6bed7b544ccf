"""The same table wherever the chunks run: a Dask cluster, and a study killed and resumed."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import tomli_w

from skelarm import Registry
from skelarm_study import read_table, run_study, study_from_config

PLUGIN_NAMES = "tasks_reaching,ctrl_classic"


def _study_file(path: Path, base: dict[str, Any], runs: int) -> Path:
    kps = [100.0 + 10.0 * i for i in range(runs)]
    data = {
        "scenario": base,
        "grid": {"controller.kp": kps, "controller.type": ["joint_pd", "computed_torque"]},
    }
    path.write_text(tomli_w.dumps(data))
    return path


def test_a_local_dask_cluster_gives_the_local_table_row_for_row(
    plugins: Registry, base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The workers load their plugins from entry points: the same ones as this test's registry.
    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", PLUGIN_NAMES)
    study = study_from_config(
        {
            "scenario": base,
            "grid": {
                "controller.type": ["joint_pd", "inverse_dynamics_pd", "computed_torque"],
                "controller.kp": [100.0],
            },
        },
        source="s.toml",
    )
    local = run_study(study)
    on_cluster = run_study(study, workers=2, chunk_size=1)
    pd.testing.assert_frame_equal(on_cluster, local)


def _parts(output: Path) -> list[Path]:
    return sorted(output.with_name(output.name + ".parts").glob("part-*"))


def test_resume_after_a_kill_gives_the_full_table_once(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    base["task"]["duration"] = 0.1
    study_path = _study_file(tmp_path / "s.toml", base, runs=10)
    output = tmp_path / "r.parquet"
    env = {**os.environ, "SKELARM_LOAD_PLUGINS": f"{PLUGIN_NAMES},study"}
    command = [sys.executable, "-m", "skelarm.cli", "study", str(study_path), "-o", str(output)]
    process = subprocess.Popen([*command, "--chunk-size", "1", "-q"], env=env)
    while not _parts(output) and process.poll() is None:
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the study finished before it could be killed"
    finished = len(_parts(output))
    assert 0 < finished < 20 and not output.exists()
    resumed = subprocess.run([*command, "--resume", "-q"], env=env, check=False)
    assert resumed.returncode == 0
    table = read_table(output)
    assert list(table["run"]) == list(range(20))  # every run once, none missing
    fresh = run_study(study_path)
    pd.testing.assert_frame_equal(table, fresh, check_like=False)


def test_single_runs_in_local_worker_processes_give_the_local_table(
    plugins: Registry, base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    from skelarm_study import execute

    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", PLUGIN_NAMES)
    study = study_from_config(
        {
            "scenario": base,
            "grid": {
                "controller.type": ["joint_pd", "computed_torque"],
                "controller.kp": [100.0, 150.0, 200.0],
            },
        },
        source="s.toml",
    )
    local = run_study(study)
    # Every run single: all of them in the two processes.
    pd.testing.assert_frame_equal(run_study(study, batched=False, processes=2), local)
    # Joint PD taken for a law with no compiled form: its runs go to the processes while
    # the computed-torque runs run batched here, at the same time.
    sent: list[int] = []
    real = execute.offers_law_of

    def batchable(scenario: Any) -> bool:
        return real(scenario) and scenario.controller_type != "joint_pd"

    monkeypatch.setattr(execute, "offers_law_of", batchable)
    monkeypatch.setattr(execute, "_piece_size", lambda runs, processes: sent.append(runs) or 1)
    pd.testing.assert_frame_equal(run_study(study, processes=2), local)
    assert sent == [3]


def test_single_runs_get_processes_only_when_they_pay_for_starting_them(
    plugins: Registry, base: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    from skelarm_study import execute
    from skelarm_study.execute import PROCESS_START_COST, PYTHON_STEP_COST, RUN_COST

    base["task"]["duration"] = 2.0  # 1000 steps
    per_run = RUN_COST + 1000 * PYTHON_STEP_COST
    # Over two processes a run gives back half its time: enough runs to repay a start.
    enough = math.ceil(2 * PROCESS_START_COST / per_run) + 1
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0 + i for i in range(enough)]}},
        source="s.toml",
    )
    scenarios = dict(enumerate(study.check()))
    everything = list(scenarios)
    monkeypatch.setattr(execute, "_usable_cores", lambda: 2)
    # Compiled single runs are quick: not worth a process.
    assert execute.single_processes(scenarios, everything) == 0
    monkeypatch.setattr(execute, "offers_law_of", lambda scenario: False)
    assert execute.single_processes(scenarios, everything) == 2
    assert execute.single_processes(scenarios, everything[: enough // 2]) == 0
    monkeypatch.setattr(execute, "_usable_cores", lambda: 1)
    assert execute.single_processes(scenarios, everything) == 0


def test_processes_are_refused_beside_a_cluster_and_below_zero(
    plugins: Registry, base: dict[str, Any]
) -> None:
    study = study_from_config({"scenario": base}, source="s.toml")
    with pytest.raises(ValueError, match="without a cluster"):
        run_study(study, processes=2, workers=2)
    with pytest.raises(ValueError, match=">= 0"):
        run_study(study, processes=-1)


def test_save_logs_on_a_cluster_land_where_the_study_runs(
    plugins: Registry,
    base: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Workers elsewhere (another machine, or only another working directory) write their
    # logs nowhere the study's user looks: the logs come back with the rows.
    from dask.distributed import Client, LocalCluster

    from skelarm.recording import StateLog
    from skelarm.scenario import compare_logs, rerun_differences, rerun_log, run_scenario

    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", PLUGIN_NAMES)
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    monkeypatch.chdir(here)
    study = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [100.0, 200.0, 300.0]}}, source="s.toml"
    )
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        client.run(os.chdir, str(there))
        table = run_study(
            study, scheduler=cluster.scheduler_address, save_logs="logs", log_runs=[0, 2]
        )
    assert list(table["status"]) == ["ok"] * 3
    assert sorted(p.name for p in (here / "logs").iterdir()) == [
        "run-000000.sklog.npz",
        "run-000002.sklog.npz",
    ]
    assert list(there.iterdir()) == []
    for run in (0, 2):
        kept = StateLog.load(here / "logs" / f"run-{run:06d}.sklog.npz")
        assert compare_logs(run_scenario(study.scenario(run)), kept) == []
        assert rerun_differences(kept, rerun_log(kept)) == []
