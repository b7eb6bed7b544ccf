"""Every shipped example and controller override, compiled loop against the Python loop
and against itself interpreted (`loop="interpreted"`: the same functions as plain Python).

Joint trackers must agree bit for bit; the other laws within 1e-12 rad over the whole
run (they agree bit for bit too today: both loops call the same compiled law); each
path re-runs bit-identically; the Python path gives the same metrics.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skelarm import Registry, compare_logs, load_scenario, run_metrics, run_scenario

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
SCENARIOS = sorted(EXAMPLES.glob("*.toml"))
OVERRIDES = sorted((EXAMPLES / "controllers").glob("*.toml"))
JOINT_TRACKERS = {"joint_pd", "inverse_dynamics_pd", "computed_torque"}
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


@pytest.mark.parametrize(("path", "override"), CASES)
def test_interpreted_and_compiled_runs_agree(
    path: Path, override: Path | None, plugins: Registry
) -> None:
    scenario = load_scenario(path, controller=override)
    kind = scenario.controller_type
    compiled = run_scenario(scenario, loop="compiled")
    interpreted = run_scenario(scenario, loop="interpreted")
    again = run_scenario(scenario, loop="interpreted")
    assert compiled.extra["run"]["loop"] == "compiled"
    assert interpreted.extra["run"]["loop"] == "interpreted"
    volatile = compiled.extra["run"].get("volatile_channels", [])
    assert compare_logs(interpreted, again, skip=volatile) == []
    if kind in JOINT_TRACKERS:
        assert compare_logs(compiled, interpreted) == []
    else:
        assert len(compiled) == len(interpreted)
        assert np.max(np.abs(compiled["q"] - interpreted["q"])) <= 1e-12
