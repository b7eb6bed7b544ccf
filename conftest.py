"""Repository-wide pytest setup.

``skelarm.testing`` gives every test an empty default plugin registry (nothing is
loaded from installed entry points implicitly) and the ``skelarm_registry`` /
``skelarm_cli`` fixtures; ``pytester`` lets tests run pytest on generated test files.

A session that runs both the kernel's tests and the MPC plugin's starts
``tests/warmup.py`` in the background when numba's disk cache lacks the MPC law (a
fresh clone; after a kernel edit its index is still there, so it does not start): it
does the suite's longest compiles on the second core while the kernel's tests run, so
the MPC tests load them instead, and then runs ahead the later tests with the longest
cold compiles (``warmup.PREFETCH``) that this session runs, so that those load theirs.

Hypothesis runs without its wall-clock checks (no deadline, no "generation is slow"
health check): tests carry no wall-clock bounds, and on a busy shared machine those
checks fail tests that are correct.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

pytest_plugins = ["skelarm.testing", "pytester"]

settings.register_profile("skelarm", deadline=None, suppress_health_check=[HealthCheck.too_slow])
# CI runs the same examples every time (a red CI names a real, reproducible case);
# developers keep exploring new ones.
settings.register_profile("skelarm-ci", parent=settings.get_profile("skelarm"), derandomize=True)
settings.load_profile("skelarm-ci" if os.environ.get("CI") else "skelarm")


WARMUP = Path(__file__).resolve().parent / "tests" / "warmup.py"
_PLUGIN_SWITCHES = ("SKELARM_LOAD_PLUGINS", "SKELARM_DISABLE_PLUGINS", "SKELARM_STRICT_PLUGINS")
_warmup: list[subprocess.Popen[bytes]] = []


def _runs(items: list[pytest.Item], folder: str) -> bool:
    return any(f"/{folder}/" in item.path.as_posix() for item in items)


def _prefetched(items: list[pytest.Item]) -> list[str]:
    """The ids of ``warmup.PREFETCH`` that this session runs (some test of each)."""
    spec = importlib.util.spec_from_file_location("skelarm_warmup", WARMUP)
    assert spec is not None and spec.loader is not None
    warmup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(warmup)
    return [
        test
        for test in warmup.PREFETCH
        if any(
            item.nodeid == test or item.nodeid.startswith((f"{test}::", f"{test}["))
            for item in items
        )
    ]


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start the warm-up when the MPC tests come after the kernel's and would compile."""
    if not (_runs(session.items, "packages/skelarm") and _runs(session.items, "skelarm-ctrl-mpc")):
        return
    from skelarm import lazyjit

    try:
        from skelarm_ctrl_mpc.law import mpc_law
    except ImportError:  # the plugin is not installed: nothing to warm up
        return
    if lazyjit.cached_on_disk(mpc_law):
        return
    env = {k: v for k, v in os.environ.items() if k not in _PLUGIN_SWITCHES}
    _warmup.append(
        subprocess.Popen(
            [sys.executable, str(WARMUP), *_prefetched(session.items)],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    )


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Stop a warm-up still running (numba writes each cache file whole, or not at all)."""
    for process in _warmup:
        process.kill()
        process.wait()
    _warmup.clear()
