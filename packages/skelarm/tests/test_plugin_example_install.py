"""The example plugin package installed for real: built into a wheel by its own
``pyproject.toml``, installed into a fresh virtual environment next to the kernel, and
found by the installed ``skelarm`` command through its entry point (which imports
every module of the plugin; running its scenario is covered in-process by
``test_plugins.py``, without paying for a cold numba cache here).

Offline: both distributions are built locally without their dependencies; the new
environment borrows numpy, numba, … from this one through a ``.pth`` line. Skipped
when ``uv`` is not available or cannot build offline.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

from skelarm.testing import missing_tool

REPO = Path(__file__).resolve().parents[3]
EXAMPLE = REPO / "examples" / "plugin-example"


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    uv = shutil.which("uv")
    if uv is None:
        missing_tool("uv is not installed")
    root = tmp_path_factory.mktemp("venv") / "env"
    env = {**os.environ, "VIRTUAL_ENV": str(root)}
    steps = [
        [uv, "venv", "-q", str(root), "--python", sys.executable],
        [
            uv,
            "pip",
            "install",
            "-q",
            "--offline",
            "--no-deps",
            str(REPO / "packages" / "skelarm"),
            str(EXAMPLE),
        ],
    ]
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, env=env, timeout=300)
        if done.returncode != 0:
            missing_tool(f"cannot build the environment offline: {done.stderr.strip()[-300:]}")
    (site_packages,) = root.glob("lib/python*/site-packages")
    # Dependencies come from this environment, after the new one's own packages.
    (site_packages / "borrowed_dependencies.pth").write_text(
        "\n".join(site.getsitepackages()) + "\n"
    )
    return root


def _skelarm(venv: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "SKELARM_LOAD_PLUGINS": "example_gravity_comp"}
    env.pop("VIRTUAL_ENV", None)
    return subprocess.run(
        [str(venv / "bin" / "skelarm"), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_installed_example_is_listed_by_skelarm_plugins(venv: Path) -> None:
    result = _skelarm(venv, "plugins", "--json")
    assert result.returncode == 0, result.stderr
    (entry,) = json.loads(result.stdout)
    assert entry["distribution"] == "skelarm-example-gravity-comp"
    assert entry["version"] == "0.1.0"
    assert entry["error"] is None
    assert entry["provides"] == {"controller": ["gravity_comp_pd"], "task type": ["hold_pose"]}
