"""``skelarm-gui inspect``/``sandbox`` print a warning as one plain line, like ``skelarm run``.

A pose outside the joint limits is clamped with a warning. The simulator commands show
it as ``warning: <file>: …``; the inspector and sandbox printed Python's raw warning
format instead (the kernel's source path and line, the class name, then the source
line of code), which tells a user nothing about their file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from skelarm.testing import RegistryFactory

REPO = Path(__file__).resolve().parents[1]
FOUR_JOINT = REPO / "examples" / "reach_four_joint.toml"


@pytest.mark.parametrize("kind", ["inspect", "sandbox"])
def test_a_clamped_pose_is_one_warning_line_naming_the_file(
    kind: str,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture[str],
    skelarm_registry: RegistryFactory,
) -> None:
    pytest.importorskip("skelarm_gui")
    skelarm_registry("tasks_reaching", "ctrl_classic")
    import skelarm_gui.app
    from skelarm_gui.cli import main

    opened: list[Any] = []
    monkeypatch.setattr(skelarm_gui.app, "launch", lambda scenario, **kw: opened.append(kw) or 0)
    assert main([kind, str(FOUR_JOINT), "--pose", "20,45,-30,10"]) == 0
    assert len(opened) == 1
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [
        f"warning: {FOUR_JOINT}: [initial].q outside the joint limits, clamped: "
        "joint 3: -30.0 deg -> -10.0 deg"
    ], err
