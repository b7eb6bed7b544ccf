"""Every shipped example and controller override, compiled loop against the Python loop
and against itself interpreted (`loop="interpreted"`: the same functions as plain Python).

Joint trackers must agree bit for bit; the other laws within 1e-12 rad over the whole
run (they agree bit for bit too today: both loops call the same compiled law); each
path re-runs bit-identically; the Python path gives the same metrics.

An interpreted MPC run takes ~30 s (its solver's loops as plain Python): its repeat is
`skelarm run --loop interpreted`, as a user re-runs it, in a second process started
before the first run, so the two share the machine's cores instead of taking turns.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skelarm import Registry, StateLog, compare_logs, load_scenario, run_metrics, run_scenario

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
SCENARIOS = sorted(EXAMPLES.glob("*.toml"))
OVERRIDES = sorted((EXAMPLES / "controllers").glob("*.toml"))
JOINT_TRACKERS = {"joint_pd", "inverse_dynamics_pd", "computed_torque"}
PLUGIN_SWITCHES = ("SKELARM_LOAD_PLUGINS", "SKELARM_DISABLE_PLUGINS", "SKELARM_STRICT_PLUGINS")
NOT_COMPILED: set[str] = set()
"""Controller types that do not offer a compiled law yet (they run the Python loop)."""


def _base(override: Path) -> Path:
    return EXAMPLES / ("reach_four_joint.toml" if "four_joint" in override.stem else "reach.toml")


CASES = [pytest.param(path, None, id=path.name) for path in SCENARIOS] + [
    pytest.param(_base(path), path, id=f"controllers/{path.name}") for path in OVERRIDES
]


@pytest.mark.parametrize(("path", "override"), CASES)
def test_compiled_and_python_loops_agree(
    path: Path, override: Path | None, plugins: Registry
) -> None:
    scenario = load_scenario(path, controller=override)
    kind = scenario.controller_type
    compiled = run_scenario(scenario, loop="auto" if kind in NOT_COMPILED else "compiled")
    again = run_scenario(scenario, loop="auto" if kind in NOT_COMPILED else "compiled")
    python = run_scenario(scenario, python_loop=True)
    python_again = run_scenario(scenario, python_loop=True)
    expected_loop = "python" if kind in NOT_COMPILED else "compiled"
    assert compiled.extra["run"]["loop"] == expected_loop
    assert python.extra["run"]["loop"] == "python"
    volatile = compiled.extra["run"].get("volatile_channels", [])
    assert compare_logs(compiled, again, skip=volatile) == []
    assert compare_logs(python, python_again, skip=volatile) == []
    if kind in JOINT_TRACKERS:
        assert compare_logs(compiled, python) == []
    elif kind == "mpc":  # both loops call the same compiled law: bit for bit but the clock
        assert volatile == ["solve_time"]
        assert compare_logs(compiled, python, skip=volatile) == []
    else:
        assert len(compiled) == len(python)
        assert np.max(np.abs(compiled["q"] - python["q"])) <= 1e-12
    assert run_metrics(compiled) == run_metrics(python)


def _start_interpreted_run(path: Path, override: Path | None, log: Path) -> subprocess.Popen[str]:
    """``skelarm run PATH [--controller OVERRIDE] --loop interpreted --save LOG``, started."""
    argv = [sys.executable, "-m", "skelarm", "run", str(path), "--loop", "interpreted"]
    argv += [*(["--controller", str(override)] if override else []), "--save", str(log), "-q"]
    env = {k: v for k, v in os.environ.items() if k not in PLUGIN_SWITCHES}
    return subprocess.Popen(
        argv,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@pytest.mark.parametrize(("path", "override"), CASES)
def test_interpreted_and_compiled_runs_agree(
    path: Path, override: Path | None, plugins: Registry, tmp_path: Path
) -> None:
    scenario = load_scenario(path, controller=override)
    kind = scenario.controller_type
    repeat = None
    if kind == "mpc":
        repeat = _start_interpreted_run(path, override, tmp_path / "again.sklog.npz")
    try:
        compiled = run_scenario(scenario, loop="compiled")
        interpreted = run_scenario(scenario, loop="interpreted")
        if repeat is None:
            again = run_scenario(scenario, loop="interpreted")
        else:
            output, _ = repeat.communicate(timeout=1800)
            assert repeat.returncode == 0, output
            again = StateLog.load(tmp_path / "again.sklog.npz")
            assert again.extra["run"]["loop"] == "interpreted"
    finally:
        if repeat is not None and repeat.poll() is None:
            repeat.kill()
            repeat.wait()
    assert compiled.extra["run"]["loop"] == "compiled"
    assert interpreted.extra["run"]["loop"] == "interpreted"
    volatile = compiled.extra["run"].get("volatile_channels", [])
    assert compare_logs(interpreted, again, skip=volatile) == []
    if kind in JOINT_TRACKERS:
        assert compare_logs(compiled, interpreted) == []
    else:
        assert len(compiled) == len(interpreted)
        assert np.max(np.abs(compiled["q"] - interpreted["q"])) <= 1e-12
