"""Fixtures of the kernel tests: the in-repo test plugin, scenario files, fake installs.

The root ``conftest.py`` enables `skelarm.testing`, so every test starts with an empty
default registry; tests that need task types or controllers ask for ``testplugin``
(the module) or ``plugin_registry`` (a default registry holding exactly it).
"""

from __future__ import annotations

import copy
import importlib.util
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import tomli_w

from skelarm import Registry
from skelarm.testing import RegistryFactory

TESTPLUGIN_PATH = Path(__file__).with_name("skelarm_testplugin.py")

BASE_CONFIG: dict[str, Any] = {
    "skeleton": {
        "link": [
            {"length": 0.3, "mass": 1.0, "inertia": 0.01},
            {"length": 0.25, "mass": 0.8, "inertia": 0.008},
        ]
    },
    "initial": {"q": [10.0, 20.0]},
    "task": {"type": "goal_pose", "goal": [30.0, 40.0], "duration": 0.2, "target": [0.3, 0.2]},
    "controller": {"type": "pd_test", "kp": 40.0, "kd": 4.0},
}
"""A valid two-link scenario of the test plugin: 0.2 s at dt = 0.002 (101 frames)."""


def load_testplugin() -> ModuleType:
    """Import ``skelarm_testplugin.py`` by path (test directories are not packages)."""
    name = "skelarm_testplugin"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, TESTPLUGIN_PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    # Registered before executing so attrs/cattrs can resolve the module's annotations.
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def testplugin() -> ModuleType:
    """The test plugin module (task type goal_pose, controllers pd_test, spring_test, …)."""
    return load_testplugin()


@pytest.fixture
def plugin_registry(skelarm_registry: RegistryFactory, testplugin: ModuleType) -> Registry:
    """The default registry for this test: exactly the test plugin."""
    return skelarm_registry(testplugin)


def scenario_config(**sections: Any) -> dict[str, Any]:
    """A deep copy of `BASE_CONFIG` with whole sections replaced (None removes one)."""
    config = copy.deepcopy(BASE_CONFIG)
    for name, table in sections.items():
        if table is None:
            config.pop(name, None)
        else:
            config[name] = copy.deepcopy(table)
    return config


@pytest.fixture
def make_config() -> Callable[..., dict[str, Any]]:
    """`scenario_config`, for tests (test modules cannot import this conftest)."""
    return scenario_config


@pytest.fixture
def write_toml(tmp_path: Path) -> Callable[..., Path]:
    """``write_toml(name, mapping)`` writes a TOML file into the test's tmp dir."""

    def write(name: str, data: Mapping[str, Any]) -> Path:
        path = tmp_path / name
        path.write_text(tomli_w.dumps(dict(data)), encoding="utf-8")
        return path

    return write


@pytest.fixture
def saved_log(plugin_registry: Registry, scenario_file: Path, tmp_path: Path) -> Path:
    """`BASE_CONFIG` run by ``skelarm run --save``: ``run.sklog.npz`` in the tmp dir."""
    from skelarm.cli import main

    path = tmp_path / "run.sklog.npz"
    assert main(["run", str(scenario_file), "--save", str(path), "--quiet"]) == 0
    return path


@pytest.fixture
def scenario_file(write_toml: Callable[..., Path]) -> Path:
    """`BASE_CONFIG` written as ``scenario.toml``."""
    return write_toml("scenario.toml", BASE_CONFIG)


class FakeSite:
    """A directory on ``sys.path`` where tests "install" distributions: plain modules plus a
    ``*.dist-info`` with METADATA and entry_points.txt, which importlib.metadata reads
    exactly as it reads a real installed wheel."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.modules: list[str] = []

    def install(
        self,
        distribution: str,
        version: str,
        entry_points: Mapping[str, str],
        modules: Mapping[str, str] | None = None,
    ) -> Path:
        """Add a distribution; ``modules`` maps module name → source text."""
        for name, source in (modules or {}).items():
            (self.root / f"{name}.py").write_text(source, encoding="utf-8")
            self.modules.append(name)
        info = self.root / f"{distribution.replace('-', '_')}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n", encoding="utf-8"
        )
        lines = "".join(f"{name} = {target}\n" for name, target in entry_points.items())
        (info / "entry_points.txt").write_text(f"[skelarm]\n{lines}", encoding="utf-8")
        return info


@pytest.fixture
def fake_site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[FakeSite]:
    """A temporary site directory prepended to ``sys.path`` (removed afterwards)."""
    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    site = FakeSite(root)
    yield site
    for name in site.modules:  # the next test may install a different module of that name
        sys.modules.pop(name, None)


@pytest.fixture
def testplugin_source() -> str:
    """The test plugin's source, to install under another module name."""
    return TESTPLUGIN_PATH.read_text(encoding="utf-8")
