"""Compile, in a process of its own, the kernels the suite needs late and that take long
to compile, so that the suite's own process later loads them from numba's disk cache.

    python tests/warmup.py

The root ``conftest.py`` starts this in the background when a test session begins
with those kernels missing from the cache (a fresh clone): numba
compiles on one core, and pytest runs the kernel's own tests on the other in the
meantime. It runs only what users run, the shipped MPC examples on both loop paths
and with both solvers, so what it caches is exactly what those runs would cache;
nothing here is checked (the tests check it) and its output is discarded.
"""

from __future__ import annotations

import copy
from pathlib import Path

from skelarm import load_scenario, run_scenario
from skelarm.config import load_toml
from skelarm.scenario import scenario_from_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# (scenario, controller override): the MPC laws, by far the longest compiles (about
# 2 minutes cold on two cores), which the suite reaches only after the kernel's tests.
CASES = [
    ("reach.toml", "mpc.toml"),
    ("reach.toml", "mpc_tip_target.toml"),
    ("reach_four_joint.toml", "mpc.toml"),
    ("reach_four_joint.toml", "mpc_tip_target.toml"),
]


def warm_up() -> None:
    """Run each case compiled, on the Python loop, and with the condensed solver."""
    for scenario_file, controller_file in CASES:
        path = EXAMPLES / scenario_file
        override = EXAMPLES / "controllers" / controller_file
        scenario = load_scenario(path, controller=override)
        run_scenario(scenario, loop="compiled")
        run_scenario(scenario, python_loop=True)
        config = copy.deepcopy(load_toml(path))
        config["controller"] = {**load_toml(override)["controller"], "solver": "condensed"}
        run_scenario(scenario_from_config(config, base_dir=EXAMPLES), loop="compiled")


if __name__ == "__main__":
    warm_up()
