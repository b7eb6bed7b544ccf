"""pytest fixtures for testing skelarm plugins (and skelarm itself).

Tests must not depend on whatever happens to be installed: with these fixtures a test
sees exactly the plugins it names, and nothing is loaded from entry points behind
its back.

Enable the fixtures in the ``conftest.py`` at the top of your project::

    pytest_plugins = ["skelarm.testing"]

(or run ``pytest -p skelarm.testing``, or put ``addopts = "-p skelarm.testing"`` under
``[tool.pytest.ini_options]``). Then:

* every test runs with an **empty** default registry (autouse), so
  ``skelarm.get_registry()``, ``load_scenario`` and the ``skelarm`` command know no
  plugin unless the test asks for one;
* ``skelarm_registry(*plugins)`` builds a `Registry` holding exactly ``plugins`` and
  makes it the default for the rest of the test. A plugin is a module (or any object)
  with ``@skelarm.hookimpl`` functions, or the name of an installed entry point or
  distribution (``"tasks_reaching"``, ``"skelarm-tasks-reaching"``), which is then
  loaded from its real entry point. A plugin that fails to load fails the test
  (``strict=True``); pass ``strict=False`` to test the report-and-skip path;
* ``skelarm_cli(*args)`` runs the ``skelarm`` command in-process against that
  registry and returns its exit code and captured output.

Example, in a plugin's ``tests/test_my_controller.py``::

    import my_skelarm_plugin.plugin as plugin
    from skelarm import load_scenario, run_scenario

    def test_my_controller_reaches_the_goal(skelarm_registry, tmp_path):
        skelarm_registry(plugin, "tasks_reaching")   # my plugin + an installed one
        scenario = load_scenario("tests/data/reach.toml")
        log = run_scenario(scenario)
        assert ...

    def test_plugins_command_lists_my_controller(skelarm_registry, skelarm_cli):
        skelarm_registry(plugin)
        result = skelarm_cli("plugins", "--json")
        assert result.exit_code == 0
        assert "my_controller" in result.stdout
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import NoReturn, Protocol

import attrs
import pytest

from skelarm.plugins import Registry, use_registry

__all__ = [
    "CliResult",
    "RegistryFactory",
    "build_registry",
    "missing_tool",
    "skelarm_cli",
    "skelarm_empty_registry",
    "skelarm_registry",
]


class RegistryFactory(Protocol):
    """The ``skelarm_registry`` fixture: ``skelarm_registry(*plugins, strict=True) -> Registry``."""

    def __call__(self, *plugins: object, strict: bool = True) -> Registry: ...


def build_registry(*plugins: object, strict: bool = True) -> Registry:
    """A registry with exactly ``plugins``: objects with hookimpls, or installed
    entry-point / distribution names (loaded from their entry points).

    A name that matches no installed entry point raises `LookupError`: a test that
    names a plugin must get it.
    """
    names = [p for p in plugins if isinstance(p, str)]
    registry = (
        Registry.from_entry_points(only=names, strict=strict) if names else Registry(strict=strict)
    )
    seen = {info.name for info in registry.plugins} | {
        info.distribution for info in registry.plugins if info.distribution
    }
    missing = [name for name in names if name not in seen]
    if missing:
        raise LookupError(
            f"no installed skelarm plugin named {', '.join(map(repr, missing))} "
            "(entry-point group 'skelarm')"
        )
    for plugin in plugins:
        if not isinstance(plugin, str):
            registry.add_plugin(plugin)
    return registry


def missing_tool(reason: str) -> NoReturn:
    """Skip a test whose tool (an oracle, uv, a network) is missing — except in CI.

    With ``CI=true`` in the environment the test fails instead: in CI every test must
    run, so a missing tool is a broken pipeline, not a reason to pass silently.
    """
    if os.environ.get("CI", "").lower() in ("true", "1", "yes"):
        pytest.fail(f"{reason} (CI=true: tests may not skip)", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


@pytest.fixture(autouse=True)
def skelarm_empty_registry() -> Iterator[Registry]:
    """Every test starts with an empty default registry: nothing is loaded implicitly."""
    with use_registry(Registry(strict=True)) as registry:
        yield registry


@pytest.fixture
def skelarm_registry(skelarm_empty_registry: Registry) -> Iterator[RegistryFactory]:
    """Factory: ``skelarm_registry(*plugins, strict=True)`` builds a `Registry` holding
    exactly ``plugins`` and installs it as the default until the test ends."""
    with contextlib.ExitStack() as stack:

        def factory(*plugins: object, strict: bool = True) -> Registry:
            registry = build_registry(*plugins, strict=strict)
            stack.enter_context(use_registry(registry))
            return registry

        yield factory


@attrs.frozen
class CliResult:
    """What one in-process ``skelarm`` invocation did."""

    exit_code: int
    stdout: str
    stderr: str


@pytest.fixture
def skelarm_cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., CliResult]:
    """Run ``skelarm ARGS…`` in-process (against the test's default registry)."""
    from skelarm.cli import main

    def run(*args: object) -> CliResult:
        capsys.readouterr()  # start from clean buffers
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
