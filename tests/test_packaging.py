"""Every distribution is packaged like a published library, and the examples travel with the kernel.

The built wheels themselves are checked by ``.ci/check-wheels`` (fresh venv, pip
install, the README's Python snippet verbatim); this module pins what the sources
must hold for that to work.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest

from skelarm import load_scenario
from skelarm.examples import PATTERNS, example_names, example_path, examples_dir
from skelarm.testing import CliResult

REPO = Path(__file__).resolve().parents[1]
DISTRIBUTIONS = [REPO / "packages" / "skelarm", *sorted((REPO / "plugins").iterdir())]
Cli = Callable[..., CliResult]


def _project(dist: Path) -> dict[str, object]:
    return dict(tomllib.loads((dist / "pyproject.toml").read_text(encoding="utf-8"))["project"])


@pytest.mark.parametrize("dist", DISTRIBUTIONS, ids=lambda p: p.name)
def test_every_distribution_ships_the_mit_license_and_py_typed(dist: Path) -> None:
    assert (dist / "LICENSE").read_text() == (REPO / "LICENSE").read_text()
    project = _project(dist)
    assert project["license"] == "MIT"
    assert project["license-files"] == ["LICENSE"]
    (package,) = [p for p in (dist / "src").iterdir() if p.is_dir() and p.name != "__pycache__"]
    assert (package / "py.typed").is_file()


@pytest.mark.parametrize("dist", DISTRIBUTIONS, ids=lambda p: p.name)
def test_every_distribution_has_authors_classifiers_and_a_readme_of_its_own(dist: Path) -> None:
    project = _project(dist)
    assert project["authors"]
    classifiers = project["classifiers"]
    assert isinstance(classifiers, list)
    assert "Typing :: Typed" in classifiers
    assert "Programming Language :: Python :: 3.11" in classifiers
    readme = (dist / "README.md").read_text(encoding="utf-8")
    assert len(readme) > 800, f"{dist.name}'s README is too short to stand on its own on PyPI"
    assert "pip install" in readme
    # A wheel's readme is read on an index, away from the repository: no relative links.
    assert "](../" not in readme and "](docs/" not in readme and "](examples/" not in readme


def test_the_kernel_declares_no_unused_dependency_and_its_extras() -> None:
    project = _project(REPO / "packages" / "skelarm")
    dependencies = [str(d) for d in project["dependencies"]]  # type: ignore[attr-defined]
    assert not any(d.startswith("scipy") for d in dependencies)
    extras = project["optional-dependencies"]
    assert isinstance(extras, dict)
    assert extras["test"] == ["pytest>=8"]
    assert {"data", "plot", "all"} <= set(extras)


def test_the_example_names_cover_the_shipped_patterns() -> None:
    names = example_names()
    assert {"reach.toml", "ellipse.toml", "controllers/mpc.toml", "tasks/slow_cubic.toml"} <= set(
        names
    )
    assert "data/reach_reference.sklog.npz" in names
    assert not any(name.endswith(".py") for name in names)
    assert "robots/two_link.toml" in names and "initial/elbow_up.toml" in names
    assert "studies/reach_gains.toml" in names  # skelarm study's example ships too
    assert example_path("reach.toml") == examples_dir() / "reach.toml"


def test_the_build_hook_ships_the_example_patterns() -> None:
    # The wheel's build hook cannot import skelarm: it keeps its own copy of the list.
    hook = ast.parse((REPO / "packages" / "skelarm" / "hatch_build.py").read_text())
    (assigned,) = [
        node.value
        for node in hook.body
        if isinstance(node, ast.Assign) and ast.unparse(node.targets[0]) == "PATTERNS"
    ]
    assert ast.literal_eval(assigned) == PATTERNS


def test_an_unknown_example_lists_the_real_ones() -> None:
    with pytest.raises(KeyError, match=r"no example named 'rech.toml'.*reach\.toml"):
        example_path("rech.toml")


def test_every_example_scenario_loads_from_the_accessor(plugins: object) -> None:
    for name in example_names():
        if name.count("/") == 0:
            load_scenario(example_path(name))


def test_examples_command_lists_and_copies(tmp_path: Path, skelarm_cli: Cli) -> None:
    listing = skelarm_cli("examples")
    assert listing.exit_code == 0
    assert listing.stdout.splitlines()[1:] == list(example_names())
    copied = skelarm_cli("examples", "--copy", tmp_path / "mine")
    assert copied.exit_code == 0, copied.stderr
    for name in example_names():
        assert (tmp_path / "mine" / name).read_bytes() == example_path(name).read_bytes()
    again = skelarm_cli("examples", "--copy", tmp_path / "mine")  # identical files: fine
    assert again.exit_code == 0


def test_examples_copy_refuses_to_replace_a_users_edited_file(
    tmp_path: Path, skelarm_cli: Cli
) -> None:
    edited = tmp_path / "mine" / "reach.toml"
    edited.parent.mkdir()
    edited.write_text("# my edits\n")
    result = skelarm_cli("examples", "--copy", tmp_path / "mine")
    assert result.exit_code == 2
    assert "reach.toml" in result.stderr and "nothing copied" in result.stderr
    assert edited.read_text() == "# my edits\n"
    assert not (tmp_path / "mine" / "ellipse.toml").exists()


def test_version_lists_the_installed_plugins(skelarm_cli: Cli) -> None:
    result = skelarm_cli("--version")
    assert result.exit_code == 0
    lines = result.stdout.splitlines()
    assert lines[0] == "skelarm 0.1.0"
    assert any(line.split()[:2] == ["skelarm-ctrl-mpc", "0.1.0"] for line in lines[2:])


def test_python_dash_m_skelarm_is_the_command() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "skelarm", "--version"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("skelarm 0.1.0\nplugins:")


def test_skelarm_gui_version() -> None:
    from skelarm_gui.cli import main

    assert main(["--version"]) == 0
