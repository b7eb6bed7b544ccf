"""Compile, in a process of its own, the kernels the suite needs late and that take long
to compile, so that the suite's own process later loads them from numba's disk cache.

    python tests/warmup.py

The root ``conftest.py`` starts this in the background when a test session begins
with those kernels missing from the cache (a fresh clone): numba
compiles on one core, and pytest runs the kernel's own tests on the other in the
meantime. It runs only what users run, the shipped MPC examples on both loop paths
and with both solvers, and then the MPC README's compiled receding-horizon loop, from
the very file the doc test runs it from (`snippets.block_source`), so what it caches
is exactly what those runs would cache; nothing here is checked (the tests check it)
and its output is discarded.
"""

from __future__ import annotations

import contextlib
import copy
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


if __name__ == "__main__":
    warm_up()
    warm_up_docs()
