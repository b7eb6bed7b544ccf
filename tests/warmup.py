"""Compile, in a process of its own, the kernels the suite needs late and that take long
to compile, so that the suite's own process later loads them from numba's disk cache.

    python tests/warmup.py [TEST_ID ...]

The root ``conftest.py`` starts this in the background when a test session begins
with those kernels missing from the cache (a fresh clone): numba
compiles on one core, and pytest runs the kernel's own tests on the other in the
meantime. It runs only what users run, the shipped MPC examples on both loop paths
and with both solvers, and then the MPC README's compiled receding-horizon loop, from
the very file the doc test runs it from (`snippets.block_source`), so what it caches
is exactly what those runs would cache. Then it runs the given tests (`PREFETCH`, those
the session will run) in a pytest session of its own: the later tests whose cold
compiles are the longest, in the order the suite reaches them, so that each compiles
exactly the signatures that test compiles, shortly before the suite gets there.
Nothing here is checked (the tests check it: the suite runs those tests again, warm)
and its output is discarded.
"""

from __future__ import annotations

import contextlib
import copy
import os
import sys
import tempfile
from pathlib import Path

from skelarm import load_scenario, run_scenario
from skelarm.config import load_toml
from skelarm.scenario import scenario_from_config

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
# Docs whose Python blocks compile into numba's cache (``njit(cache=True)``): the doc
# test reaches them last, and the MPC README's loop links the whole solver (~30 s).
COMPILED_DOCS = [REPO / "plugins" / "skelarm-ctrl-mpc" / "README.md"]

# (scenario, controller override): the MPC laws, by far the longest compiles (about
# 2 minutes cold on two cores), which the suite reaches only after the kernel's tests.
CASES = [
    ("reach.toml", "mpc.toml"),
    ("reach.toml", "mpc_tip_target.toml"),
    ("reach_four_joint.toml", "mpc.toml"),
    ("reach_four_joint.toml", "mpc_tip_target.toml"),
]

# Test ids (a file, a function or one case), in the order the suite reaches them: the
# later tests whose compiles are the longest on a cold cache (the batched kernels of the
# vector env and the study, 15-50 s each), behind the MPC warm-up.
PREFETCH = [
    "plugins/skelarm-gym/tests/test_vector_env.py",
    "plugins/skelarm-study/tests/test_batched_metrics.py",
    "plugins/skelarm-study/tests/test_run_study.py::test_batched_runs_equal_single_runs_bit_for_bit_for_every_tracker",
    "plugins/skelarm-study/tests/test_run_study.py::test_three_joint_trackers_batched_equal_single_runs_bit_for_bit",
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


def warm_up_docs() -> None:
    """Run each block of `COMPILED_DOCS` that caches compiled code, as the doc test
    runs it (from the same source file, in a scratch directory)."""
    sys.path.insert(0, str(REPO / "tests"))
    import snippets

    for doc in COMPILED_DOCS:
        for line, language, body, reason in snippets.blocks(doc.read_text(encoding="utf-8")):
            if language != "python" or reason is not None or "cache=True" not in body:
                continue
            source = snippets.block_source(doc, line, body)
            with tempfile.TemporaryDirectory() as scratch, contextlib.chdir(scratch):
                exec(compile(body, str(source), "exec"), snippets.block_namespace())


def prefetch(tests: list[str]) -> None:
    """Run ``tests`` (ids of `PREFETCH`) in a pytest session of this process's own."""
    import pytest

    if tests:
        os.chdir(REPO)
        pytest.main(["-q", "-p", "no:cacheprovider", "--no-header", *tests])


if __name__ == "__main__":
    warm_up()
    warm_up_docs()
    prefetch(sys.argv[1:])
