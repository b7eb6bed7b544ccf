"""Running studies: each run equals run_scenario alone, failures are rows, results files."""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from skelarm import Registry
from skelarm.plugins import use_registry
from skelarm.recording import StateLog
from skelarm.scenario import compare_logs, rerun_differences, rerun_log, run_metrics, run_scenario
from skelarm.simulate import SimulationError
from skelarm_study import read_table, run_study, study_from_config
from skelarm_study.engine import log_path


@pytest.fixture
def make_study(base: dict[str, Any]) -> Any:
    return lambda **blocks: study_from_config({"scenario": base, **blocks}, source="s.toml")


def test_every_row_holds_what_run_scenario_gives_for_that_run_alone(
    plugins: Registry, make_study: Any, tmp_path: Path
) -> None:
    study = make_study(
        grid={"controller.kp": [100.0, 200.0], "task.target.pos": [[0.55, 1.21], [0.5, 1.0]]}
    )
    table = run_study(study, batched=False, save_logs=tmp_path)
    assert list(table["run"]) == [0, 1, 2, 3]
    assert list(table.columns[:4]) == ["run", "controller.kp", "task.target.pos", "status"]
    for run in range(4):
        alone = run_scenario(study.scenario(run))
        row = table.iloc[run]
        assert row["status"] == "ok"
        assert row["controller.kp"] == study.values(run)["controller.kp"]
        for group, metrics in run_metrics(alone).items():
            for name, value in metrics.items():
                assert row[f"{group}.{name}"] == value
        q, dq, tip = alone["q"][-1], alone["dq"][-1], alone["tip"][-1]
        assert [row["final.q1"], row["final.q2"]] == q.tolist()
        assert [row["final.dq1"], row["final.dq2"]] == dq.tolist()
        assert [row["final.tip_x"], row["final.tip_y"]] == tip.tolist()
        kept = StateLog.load(log_path(tmp_path, run))
        assert compare_logs(alone, kept) == []
        assert rerun_differences(kept, rerun_log(kept)) == []


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_a_diverging_run_is_recorded_and_the_others_go_on(
    plugins: Registry, make_study: Any
) -> None:
    study = make_study(
        grid={
            "controller.type": ["joint_pd"],
            "simulator.enforce_limits": [False],
            "controller.kp": [300.0, 1e200, 200.0],
        }
    )
    table = run_study(study, batched=False)
    assert list(table["status"][[0, 2]]) == ["ok", "ok"]
    assert table["status"][1].startswith("diverged at t = ")
    assert math.isnan(table["reach.final_tip_error"][1])
    assert table["reach.final_tip_error"][0] >= 0.0


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
@pytest.mark.parametrize("batched", [True, False], ids=["batched", "single"])
def test_a_diverged_run_keeps_its_frames_in_save_logs(
    plugins: Registry, make_study: Any, tmp_path: Path, batched: bool
) -> None:
    study = make_study(
        grid={
            "controller.type": ["joint_pd"],
            "simulator.enforce_limits": [False],
            "controller.kp": [300.0, 1e200],
        }
    )
    table = run_study(study, batched=batched, save_logs=tmp_path)
    assert table["status"][1].startswith("diverged at t = ")
    with pytest.raises(SimulationError) as alone:
        run_scenario(study.scenario(1))
    kept = StateLog.load(log_path(tmp_path, 1))
    assert alone.value.log is not None and 0 < len(kept) < len(StateLog.load(log_path(tmp_path, 0)))
    assert compare_logs(alone.value.log, kept) == []
    with pytest.raises(SimulationError) as again:  # its re-run diverges the same way
        rerun_log(kept)
    assert again.value.time == alone.value.time


def test_results_are_written_as_parquet_or_csv(
    plugins: Registry, make_study: Any, tmp_path: Path
) -> None:
    study = make_study(grid={"controller.kp": [100.0, 200.0]})
    table = run_study(study, output=tmp_path / "r.parquet", batched=False)
    pd.testing.assert_frame_equal(read_table(tmp_path / "r.parquet"), table)
    assert not (tmp_path / "r.parquet.parts").exists()
    run_study(study, output=tmp_path / "r.csv", batched=False)
    csv = read_table(tmp_path / "r.csv")
    assert list(csv.columns) == list(table.columns)
    np.testing.assert_array_equal(csv["final.q1"], table["final.q1"])


def test_results_and_scenarios_pickle(plugins: Registry, make_study: Any) -> None:
    study = make_study(grid={"controller.kp": [100.0]})
    table = run_study(study, batched=False)
    pd.testing.assert_frame_equal(pickle.loads(pickle.dumps(table)), table)
    scenario = study.scenario(0)
    again = pickle.loads(pickle.dumps(scenario))
    assert compare_logs(run_scenario(scenario), run_scenario(again)) == []


def test_resume_refuses_another_study_and_a_restart_without_resume(
    plugins: Registry, make_study: Any, tmp_path: Path
) -> None:
    from skelarm.config import ConfigError
    from skelarm_study.store import ResultStore

    study = make_study(grid={"controller.kp": [100.0, 200.0]})
    ResultStore(study, tmp_path / "r.parquet").start(resume=False)
    with pytest.raises(ConfigError, match="--resume"):
        run_study(study, output=tmp_path / "r.parquet")
    other = make_study(grid={"controller.kp": [300.0]})
    with pytest.raises(ConfigError, match="different study"):
        run_study(other, output=tmp_path / "r.parquet", resume=True)


LAW_GRID = {
    "controller.type": ["joint_pd", "inverse_dynamics_pd", "computed_torque"],
    "controller.kp": [150.0, 400.0],
    "task.target.pos": [[0.55, 1.21], [0.6, 1.1]],
}


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_batched_runs_equal_single_runs_bit_for_bit_for_every_tracker(
    plugins: Registry, make_study: Any
) -> None:
    from skelarm_study.batch import run_batched
    from skelarm_study.engine import run_single

    study = make_study(
        grid=LAW_GRID,
        zip={
            "simulator.gravity": [[0.0, -9.81], [0.0, 0.0]],
            "simulator.friction": [0.05, 0.0],
            "skeleton.link.2.mass": [0.8, 1.3],
            "skeleton.base_length": [0.3, 0.0],
            "simulator.enforce_limits": [True, False],
        },
    )
    scenarios = {run: study.scenario(run) for run in range(len(study))}
    batched = run_batched(scenarios)
    assert sorted(batched) == list(range(len(study)))  # every tracker run was batched
    assert all(log.extra["run"]["loop"] == "batched" for _, log in batched.values())
    for run in range(len(study)):
        status, log = run_single(study.scenario(run))
        assert batched[run][0] == status == "ok"
        assert log is not None
        assert compare_logs(log, batched[run][1]) == [], study.values(run)
        for name in log.channels:
            assert batched[run][1].info(name) == log.info(name)
        assert batched[run][1].geometry == log.geometry
        assert batched[run][1].producer == log.producer


def test_a_laws_block_form_and_the_law_per_arm_give_the_same_frames(
    plugins: Registry, make_study: Any
) -> None:
    # The trackers offer their law over a block of arms (CompiledLaw.arms, the law
    # inlined); the block loops call it, or the law per arm for a law without one.
    from skelarm_study.batch import batch_groups, pack, run_group

    study = make_study(grid=LAW_GRID)
    groups = batch_groups({run: study.scenario(run) for run in range(len(study))})
    assert len(groups) == 3
    for _, arms in groups:
        with_form = pack(arms)
        assert with_form.arms is not None
        per_arm = pack(arms)._replace(arms=None)
        run_group(with_form)
        run_group(per_arm)
        for name in ("T", "Q", "DQ", "TAU", "TIP", "CH", "frames", "failed"):
            np.testing.assert_array_equal(getattr(with_form, name), getattr(per_arm, name))


def test_three_joint_trackers_batched_equal_single_runs_bit_for_bit(
    plugins: Registry, base: dict[str, Any]
) -> None:
    # The general block loop (any joint count): the trackers' block forms outside their
    # two-joint branch, and the law per arm, give the single runs' logs.
    from skelarm_study.batch import batch_groups, pack, run_batched, run_group
    from skelarm_study.engine import run_single

    base["skeleton"]["link"][1]["length"] = 0.5
    base["skeleton"]["link"].append(
        {"length": 0.4, "mass": 0.5, "inertia": 0.02, "com": [0.2, 0.0]}
    )
    base["initial"]["q"] = [30.0, 40.0, 30.0]
    base["simulator"]["gravity"] = [0.0, -9.81]
    study = study_from_config({"scenario": base, "grid": LAW_GRID}, source="s.toml")
    scenarios = {run: study.scenario(run) for run in range(len(study))}
    batched = run_batched(scenarios)
    assert sorted(batched) == list(range(len(study)))
    for run in range(len(study)):
        status, log = run_single(study.scenario(run))
        assert batched[run][0] == status == "ok"
        assert log is not None
        assert compare_logs(log, batched[run][1]) == [], study.values(run)
    for _, arms in batch_groups(scenarios):
        with_form, per_arm = pack(arms), pack(arms)._replace(arms=None)
        run_group(with_form)
        run_group(per_arm)
        for name in ("T", "Q", "DQ", "TAU", "TIP", "CH", "frames", "failed"):
            np.testing.assert_array_equal(getattr(with_form, name), getattr(per_arm, name))


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_batched_divergence_keeps_the_frames_and_time_of_the_single_run(
    plugins: Registry, make_study: Any
) -> None:
    from skelarm_study.batch import run_batched
    from skelarm_study.engine import run_single

    study = make_study(
        grid={
            "controller.type": ["joint_pd", "inverse_dynamics_pd", "computed_torque"],
            "controller.kp": [1e200, 100.0, 1e300],
            "simulator.enforce_limits": [False],
        }
    )
    scenarios = {run: study.scenario(run) for run in range(len(study))}
    batched = run_batched(scenarios)
    for run in range(len(study)):
        status, log = run_single(study.scenario(run))
        assert batched[run][0] == status
        assert log is not None
        assert compare_logs(log, batched[run][1]) == []
    assert sum(batched[run][0] != "ok" for run in batched) >= 3


def test_the_batched_table_equals_the_single_table(plugins: Registry, make_study: Any) -> None:
    study = make_study(grid=LAW_GRID)
    pd.testing.assert_frame_equal(run_study(study, batched=True), run_study(study, batched=False))


def test_a_studys_chunks_reuse_their_frame_arrays_and_give_the_same_rows_and_logs(
    plugins: Registry, make_study: Any, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from skelarm_study.batch import FramePool

    study = make_study(grid={"controller.kp": [100.0, 150.0, 200.0, 250.0, 300.0, 350.0]})
    whole = run_study(study, chunk_size=6, batched=True, save_logs=tmp_path / "whole")
    # Chunks of two: the second and third reuse the first's frame arrays and stacked
    # references, filled with NaN here, so that an element left unwritten would show.
    reused: list[tuple[int, ...]] = []
    empty = FramePool.empty

    def poisoned(self: FramePool, shape: tuple[int, ...]) -> np.ndarray:
        spare = bool(self._spare.get(shape))
        array = empty(self, shape)
        if spare:
            reused.append(shape)
            array.fill(np.nan)
        return array

    monkeypatch.setattr(FramePool, "empty", poisoned)
    pieces = run_study(study, chunk_size=2, batched=True, save_logs=tmp_path / "pieces")
    assert len(reused) == 2 * 7  # two chunks, six frame arrays and the references each
    pd.testing.assert_frame_equal(pieces, whole, check_exact=True)
    for run in range(len(study)):
        one, other = (StateLog.load(log_path(tmp_path / d, run)) for d in ("whole", "pieces"))
        assert compare_logs(one, other) == [], run


def test_a_frame_array_something_still_views_is_not_reused(
    plugins: Registry, make_study: Any
) -> None:
    from skelarm_study.batch import FramePool, _Arm, pack

    study = make_study(grid={"controller.kp": [100.0, 200.0]})
    arms = [_Arm(study.scenario(run)) for run in range(2)]
    pool = FramePool()
    group = pack(arms, pool)
    held = group.Q[:, 0, 1]  # a log's channel, say
    assert pool.release(group) == 6
    again = pack(arms, pool)
    assert again.T is group.T and again.ref is group.ref and again.Q is not group.Q
    assert held.base is group.Q


def test_skelarm_study_is_run_study_imported_on_call(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    import tomli_w

    import skelarm

    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps({"scenario": base, "grid": {"controller.kp": [100.0, 200.0]}}))
    table = skelarm.study(path)
    assert isinstance(table, pd.DataFrame)
    pd.testing.assert_frame_equal(table, run_study(path))


ENDPOINT_LAWS = [
    "virtual_spring_damper",
    "time_varying_stiffness",
    "position_dependent_shaping",
    "adaptive_shaping",
    "online_shaping",
]


@pytest.mark.parametrize(
    ("integrator", "limits"), [("semi_implicit_euler", "clamp"), ("rk4", "constraint")]
)
def test_every_controller_type_batched_or_single_equals_its_single_run(
    skelarm_registry: Any, make_study: Any, integrator: str, limits: str
) -> None:
    from skelarm_study.batch import run_batched
    from skelarm_study.engine import run_chunk, run_single

    skelarm_registry("tasks_reaching", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")
    types = ["joint_pd", "inverse_dynamics_pd", "computed_torque", *ENDPOINT_LAWS, "mpc"]
    study = make_study(
        grid={
            "controller.type": types,
            "simulator.integrator": [integrator],
            "simulator.limits": [limits],
        }
    )
    scenarios = {run: study.scenario(run) for run in range(len(study))}
    batched = run_batched(scenarios)
    assert set(batched) == set(range(len(types)))  # every built-in type offers a compiled law
    rows = run_chunk(study, list(range(len(study))), batched=True)
    for run in range(len(study)):
        status, alone = run_single(study.scenario(run))
        assert status == "ok" and alone is not None
        if run in batched:
            volatile = alone.extra["run"].get("volatile_channels", [])  # mpc's solve_time
            assert compare_logs(alone, batched[run][1], skip=volatile) == [], types[run]
        assert rows[run]["final.q1"] == alone["q"][-1][0]


def test_arms_holding_a_lazy_proxy_or_its_dispatcher_share_one_batched_loop(
    plugins: Registry, make_study: Any
) -> None:
    # Arms built before numba is loaded hold a kernel's lazy proxy; arms built after it
    # hold the dispatcher that replaced the proxy. A 1000-run study crosses that point.
    import attrs

    from skelarm import lazyjit
    from skelarm_study.batch import _Arm, batch_groups

    study = make_study(grid={"controller.kp": [100.0, 200.0]})
    scenarios = {run: study.scenario(run) for run in range(len(study))}
    first, second = (_Arm(scenarios[run]) for run in (0, 1))
    law = second.law
    proxy = lazyjit.LazyKernel(lazyjit.source_function(law.update))
    proxied = attrs.evolve(law, update=proxy)
    assert proxied.update is not law.update
    second.law = proxied
    assert first.key() == second.key()
    assert [runs for runs, _ in batch_groups(scenarios)] == [[0, 1]]


def test_a_batched_arm_copies_its_scenarios_skeleton_once(
    plugins: Registry, make_study: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The arm's own copy is what its controller is reset on and what the loop starts
    # from (`run_scenario` resets the controller on the skeleton it steps).
    from skelarm.model import Skeleton
    from skelarm_study.batch import _Arm

    scenario = make_study(grid={"controller.kp": [100.0]}).scenario(0)
    clones: list[Skeleton] = []
    clone = Skeleton.clone

    def counted(self: Skeleton) -> Skeleton:
        clones.append(clone(self))
        return clones[-1]

    monkeypatch.setattr(Skeleton, "clone", counted)
    arm = _Arm(scenario)
    assert clones == [arm.initial] and arm.initial is not scenario.skeleton
    np.testing.assert_array_equal(arm.initial.q, scenario.skeleton.q)


@pytest.mark.parametrize("enabled", [True, False])
def test_a_study_pauses_the_cyclic_collector_and_leaves_it_as_it_found_it(
    plugins: Registry, make_study: Any, monkeypatch: pytest.MonkeyPatch, enabled: bool
) -> None:
    import gc

    import skelarm_study.engine as engine

    seen = []
    original = engine.batch_groups
    monkeypatch.setattr(
        engine, "batch_groups", lambda built: seen.append(gc.isenabled()) or original(built)
    )
    study = make_study(grid={"controller.kp": [100.0, 200.0]})
    was = gc.isenabled()
    try:
        if not enabled:
            gc.disable()
        table = run_study(study, batched=True)
        assert gc.isenabled() is enabled
    finally:
        if was:
            gc.enable()
    assert seen == [False] and list(table["status"]) == ["ok", "ok"]


@pytest.mark.parametrize("enabled", [True, False])
def test_single_runs_run_with_the_cyclic_collector_as_the_caller_has_it(
    plugins: Registry,
    make_study: Any,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    enabled: bool,
) -> None:
    # A controller with no compiled law runs its own Python every step: its reference
    # cycles are collected as in any run (unless the caller turned the collector off),
    # while the study around them keeps it paused.
    import gc

    import skelarm_study.engine as engine
    from skelarm_study.store import ResultStore

    seen = []
    original = engine.run_single
    monkeypatch.setattr(
        engine,
        "run_single",
        lambda scenario, **how: seen.append(gc.isenabled()) or original(scenario, **how),
    )
    stored = []
    add = ResultStore.add
    monkeypatch.setattr(
        ResultStore, "add", lambda self, rows: stored.append(gc.isenabled()) or add(self, rows)
    )
    was = gc.isenabled()
    try:
        if not enabled:
            gc.disable()
        table = run_study(
            make_study(grid={"controller.kp": [100.0, 200.0]}),
            batched=False,
            output=tmp_path / "out.parquet",
        )
        assert gc.isenabled() is enabled
    finally:
        if was:
            gc.enable()
    assert seen == [enabled, enabled] and list(table["status"]) == ["ok", "ok"]
    assert stored == [False]


REPO = Path(__file__).resolve().parents[3]


def test_a_short_study_on_a_cold_kernel_cache_runs_singly_and_equals_the_batched_table(
    tmp_path: Path,
) -> None:
    # A fresh process with an empty numba cache, as the first study after installing
    # or upgrading: its four runs go singly on the loop run_scenario picks (the
    # interpreted one), instead of waiting ~50 s for the batched loop to compile.
    example = REPO / "examples" / "studies" / "reach_gains.toml"
    cold = tmp_path / "cold"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    command = [sys.executable, "-m", "skelarm", "study", str(example), "--quiet"]
    command += ["-o", str(tmp_path / "cold.parquet"), "--save-logs", str(cold)]
    done = subprocess.run(command, capture_output=True, text=True, check=False, env=env)
    assert done.returncode == 0, done.stderr
    loops = {StateLog.load(path).extra["run"]["loop"] for path in cold.iterdir()}
    assert loops == {"interpreted"}
    # The runs the batched loop gives here (with every installed plugin, as the command
    # had): the same trajectories, bit for bit, and so the same final states; the
    # metrics as the batched metric passes agree with the per-run ones (to 1e-12).
    with use_registry(Registry.from_entry_points()):
        batched = run_study(example, batched=True, save_logs=tmp_path / "batched")
    for run in range(4):
        kept = StateLog.load(log_path(tmp_path / "batched", run))
        assert kept.extra["run"]["loop"] == "batched"
        assert compare_logs(StateLog.load(log_path(cold, run)), kept) == []
    table = read_table(tmp_path / "cold.parquet")
    final = [name for name in table.columns if name.startswith("final.")]
    pd.testing.assert_frame_equal(table[final], batched[final], check_exact=True)
    pd.testing.assert_frame_equal(table, batched, check_exact=False, rtol=0.0, atol=1e-12)


def test_a_long_study_or_compiled_kernels_are_batched_even_on_a_cold_cache(
    plugins: Registry, make_study: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skelarm import lazyjit
    from skelarm_study.batch import _Arm, quicker_singly

    arm = _Arm(make_study(grid={"controller.kp": [100.0]}).scenario(0))  # 100 steps
    monkeypatch.setattr(lazyjit, "_spent", {})
    monkeypatch.setattr(lazyjit, "compiled_here", lambda function: False)
    monkeypatch.setattr(lazyjit, "cached_on_disk", lambda function: False)
    assert quicker_singly([arm] * 4)  # ~30 ms interpreted against a minute compiling
    # Beyond what the kernel ever interprets (lazyjit.INTERPRETED_LIMIT): batched.
    assert not quicker_singly([arm] * 2000)
    monkeypatch.setattr(lazyjit, "compiled_here", lambda function: True)
    assert not quicker_singly([arm] * 4)  # compiled in this process: batched
