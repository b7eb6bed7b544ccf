"""Fixtures for the cross-distribution tests: the installed plugins, a scratch copy of
the examples, and a runner for the console scripts and seed scripts as subprocesses.

In-process tests see exactly the plugins they name (the repository conftest gives every
test an empty registry); ``plugins`` below names every installed non-GUI distribution.
A subprocess loads entry points the normal way: `run_command` clears the plugin
switches inherited from the caller's environment and sets ``SKELARM_LOAD_PLUGINS``
only when a test narrows the plugins down on purpose.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from skelarm import Registry
from skelarm.testing import RegistryFactory

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"

# Entry-point names of the built-in headless plugins (see `skelarm plugins --json`).
INSTALLED = ("tasks_reaching", "tasks_tracking", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")
# What a reach needs: its task type, the controllers, and the reach/human-likeness metrics.
REACHING = ("tasks_reaching", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")

# A subprocess must not inherit a narrowed plugin set from whoever runs the tests.
_PLUGIN_SWITCHES = ("SKELARM_LOAD_PLUGINS", "SKELARM_DISABLE_PLUGINS", "SKELARM_STRICT_PLUGINS")

RunCommand = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture
def plugins(skelarm_registry: RegistryFactory) -> Registry:
    """The default registry holding every installed headless plugin (loaded from its entry point)."""
    return skelarm_registry(*INSTALLED)


def copy_examples(directory: Path) -> Path:
    """Copy ``examples/`` (without the plugin example package) into ``directory``; returns it."""
    shutil.copytree(
        EXAMPLES,
        directory / "examples",
        ignore=shutil.ignore_patterns("plugin-example", "__pycache__", "*.pyc"),
    )
    return directory


@pytest.fixture
def workdir(tmp_path: Path) -> Path:
    """A scratch directory holding a copy of ``examples/`` (the docs' relative paths work
    from here, and whatever the commands write stays out of the repository)."""
    return copy_examples(tmp_path)


@pytest.fixture(scope="module")
def module_workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Like `workdir`, shared by the tests of one module (a sequence of commands that
    build on each other's files, as a shell session does)."""
    return copy_examples(tmp_path_factory.mktemp("session"))


def console_script(name: str) -> list[str]:
    """The argv prefix for console script ``name`` of this interpreter's environment."""
    found = shutil.which(name, path=str(Path(sys.executable).parent))
    if found is not None:
        return [found]
    modules = {"skelarm": "skelarm.cli", "skelarm-gui": "skelarm_gui.cli"}
    return [sys.executable, "-m", modules[name]]


def translate_uv_run(argv: Sequence[str]) -> list[str]:
    """``uv run X ARGS…`` (as the docs write it) → the same command in this environment."""
    args = list(argv)
    if args[:2] == ["uv", "run"]:
        args = args[2:]
    if args and args[0] == "python":
        return [sys.executable, *args[1:]]
    if args and args[0] in ("skelarm", "skelarm-gui"):
        return [*console_script(args[0]), *args[1:]]
    return args


def run(
    argv: Sequence[str],
    *,
    cwd: Path,
    plugins: Sequence[str] | None = None,
    timeout: float = 600.0,
) -> subprocess.CompletedProcess[str]:
    """Run one command to completion and capture its output.

    ``timeout`` only guards against a hung command: a command that compiles numba
    kernels cold (after a kernel edit, the MPC examples) takes minutes on a loaded
    two-core machine, and a tighter bound failed such runs that were only slow.

    ``argv`` may start with ``uv run`` (translated by `translate_uv_run`). ``plugins``
    None loads every installed plugin, as a user's shell does; a sequence of
    entry-point names sets ``SKELARM_LOAD_PLUGINS`` to load only those.
    """
    env = {k: v for k, v in os.environ.items() if k not in _PLUGIN_SWITCHES}
    env["QT_QPA_PLATFORM"] = "offscreen"  # nothing here may need a display
    env["COLUMNS"] = "100"
    if plugins is not None:
        env["SKELARM_LOAD_PLUGINS"] = ",".join(plugins)
    return subprocess.run(
        translate_uv_run(argv),
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture(scope="session")
def run_command() -> RunCommand:
    """`run`: ``run_command(argv, cwd=…, plugins=None, timeout=600)`` → CompletedProcess."""
    return run


@pytest.fixture(scope="session")
def command_pool() -> Iterator[ThreadPoolExecutor]:
    """Threads to run independent subprocesses side by side (each one spends most of its
    time importing numpy/numba, so running them in parallel saves wall time).
    Submit work in the order it depends on: a task may wait on one submitted before it."""
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 1)) as pool:
        yield pool
