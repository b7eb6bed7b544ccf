"""A cold start pays only for what it uses: the quick commands never import numba,
``import skelarm`` is light but keeps every public name, kernels compile on first call."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import skelarm

ROBOT = """
[skeleton]
[[skeleton.link]]
length = 0.5
mass = 1.0
inertia = 0.01
[[skeleton.link]]
length = 0.4
mass = 0.8
inertia = 0.01
"""


def _python(code: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, **(env or {})},
    )


HEAVY = ("numba", "pandas", "dask", "scipy")


def _heavy_after(argv: list[str]) -> tuple[list[str], str]:
    """Run ``skelarm ARGV`` in a fresh interpreter, every installed plugin loaded; which
    of `HEAVY` it imported, and its stdout."""
    code = (
        "import sys, json, io, contextlib\n"
        "from skelarm.console import main\n"
        "out = io.StringIO()\n"
        "with contextlib.redirect_stdout(out):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"heavy = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "print(json.dumps([heavy, out.getvalue()]))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("SKELARM_")}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, env=env
    )
    assert result.returncode == 0, result.stderr
    imported, stdout = json.loads(result.stdout.splitlines()[-1])
    return imported, stdout


def test_version_imports_neither_numba_nor_numpy_nor_the_plugins() -> None:
    result = _python(
        "import sys\nfrom skelarm.console import main\nmain(['--version'])\n"
        "print(sorted(m for m in ('numba', 'numpy', 'pluggy') if m in sys.modules))"
    )
    lines = result.stdout.splitlines()
    assert lines[0] == f"skelarm {skelarm.__version__}"
    assert lines[-1] == "[]"
    # The plugins are listed from their metadata, none imported (the workspace has them all).
    assert lines[1] == "plugins:"
    assert any(line.split()[0] == "skelarm-ctrl-classic" for line in lines[2:-1])


def test_every_plugin_is_loaded_by_the_quick_commands() -> None:
    _, stdout = _heavy_after(["plugins"])
    for distribution in ("skelarm-ctrl-classic", "skelarm-ctrl-reaching", "skelarm-ctrl-mpc"):
        assert distribution in stdout
    for name in ("computed_torque", "virtual_spring_damper", "mpc", "study"):
        assert name in stdout


# Every command but --version loads all plugins; the controller plugins decorate their
# compiled laws lazily (`skelarm.lazyjit`) and the study plugin imports pandas and Dask
# only when its command runs, so loading them imports none of these.
@pytest.mark.parametrize("argv", [["--help"], ["plugins"], ["run", "--help"]])
def test_quick_commands_import_nothing_heavy(argv: list[str]) -> None:
    imported, stdout = _heavy_after(argv)
    assert stdout.strip()
    assert imported == []


def test_validate_imports_nothing_heavy_when_nothing_needs_computing(tmp_path: Path) -> None:
    robot = tmp_path / "robot.toml"
    robot.write_text(ROBOT, encoding="utf-8")
    broken = tmp_path / "broken.toml"
    broken.write_text(ROBOT.replace("mass = 1.0", "mass = -1.0"), encoding="utf-8")
    imported, stdout = _heavy_after(["validate", str(robot), str(broken)])
    assert f"{robot}: ok (robot only)" in stdout
    assert "[skeleton.link][0].mass must be >= 0" in stdout
    assert imported == []


def test_import_skelarm_is_light_and_every_public_name_is_importable() -> None:
    code = (
        "import sys, skelarm\n"
        "light = 'numba' not in sys.modules and 'skelarm.scenario' not in sys.modules\n"
        "names = [getattr(skelarm, name) for name in skelarm.__all__]\n"
        "missing = [n for n in skelarm.__all__ if n not in dir(skelarm)]\n"
        "print(light, len(names) == len(skelarm.__all__), missing)\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "True", "[]"]


def test_an_unknown_attribute_is_still_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        skelarm.nope  # noqa: B018


def test_kernels_run_as_python_for_a_few_calls_then_become_dispatchers_callers_see() -> None:
    code = (
        "import sys, numpy as np\n"
        "from skelarm import ArmModel, forward_dynamics, lazyjit\n"
        "import skelarm.dynamics as d\n"
        "before = 'numba' in sys.modules, type(d._rnea_kernel).__name__\n"
        "m = ArmModel.from_links([1.0, 0.5], [1.0, 1.0], [0.1, 0.1])\n"
        "first = forward_dynamics(m, np.zeros(2), np.zeros(2), np.ones(2))\n"
        "interpreted = 'numba' in sys.modules, type(d._rnea_kernel).__name__\n"
        "for _ in range(lazyjit.CALL_BUDGET):\n"
        "    last = forward_dynamics(m, np.zeros(2), np.zeros(2), np.ones(2))\n"
        "import skelarm.integrators as i\n"
        "after = 'numba' in sys.modules, type(d._rnea_kernel).__name__, type(i._step_kernel).__name__\n"
        "print(before, interpreted, after, np.array_equal(first, last))\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == (
        "(False, 'LazyKernel') (False, 'LazyKernel') (True, 'CPUDispatcher', 'CPUDispatcher') True"
    )


def test_kernels_import_no_numba_and_are_typed_inside_your_own_numba_code() -> None:
    code = (
        "import sys, numpy as np\n"
        "from skelarm import ArmModel, kernels\n"
        "before = 'numba' in sys.modules\n"
        "import numba\n"
        "@numba.njit\n"
        "def bias(P, q, dq):\n"
        "    tau = np.empty(q.shape[0])\n"
        "    z = np.zeros(2)\n"
        "    kernels.rnea_into(P, q, dq, np.zeros(q.shape[0]), z, z, np.zeros(q.shape[0]), tau)\n"
        "    return tau\n"
        "m = ArmModel.from_links([1.0, 0.5], [1.0, 1.0], [0.1, 0.1])\n"
        "print(before, bias(m.packed, np.zeros(2), np.ones(2)).tolist())\n"
    )
    result = _python(code)
    assert result.returncode == 0, result.stderr
    before, tau = result.stdout.strip().split(" ", 1)
    assert before == "False"
    expected = skelarm.rnea(
        skelarm.ArmModel.from_links([1.0, 0.5], [1.0, 1.0], [0.1, 0.1]),
        [0.0, 0.0],
        [1.0, 1.0],
        [0.0, 0.0],
    )
    assert tau == str(expected.tolist())
