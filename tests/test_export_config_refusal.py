"""`skelarm export-config` over an existing file refuses without calling it something else.

A scenario file is never replaced without ``--force`` (it may hold hand edits), even one
``export-config`` wrote itself; the refusal must say that, not that the file "is not a
scenario file" (it is one), and must say what to do.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from skelarm.scenario import load_scenario, run_scenario
from skelarm.testing import RegistryFactory

REACH = Path(__file__).resolve().parents[1] / "examples" / "reach.toml"


def test_a_second_export_over_a_scenario_file_refuses_and_says_why(
    tmp_path: Path, skelarm_registry: RegistryFactory, skelarm_cli: Any
) -> None:
    skelarm_registry("tasks_reaching", "ctrl_classic")
    log_path = tmp_path / "reach.sklog.npz"
    run_scenario(load_scenario(REACH), duration=0.02).save(log_path)
    edited = tmp_path / "edited.toml"
    assert skelarm_cli("export-config", log_path, "-o", edited).exit_code == 0
    edited.write_text(edited.read_text(encoding="utf-8") + "# my note\n", encoding="utf-8")
    refused = skelarm_cli("export-config", log_path, "-o", edited)
    assert refused.exit_code == 2
    assert "is not a scenario file" not in refused.stderr
    assert "may hold hand edits" in refused.stderr and "--force" in refused.stderr
    assert edited.read_text(encoding="utf-8").endswith("# my note\n")
    assert skelarm_cli("export-config", log_path, "-o", edited, "--force").exit_code == 0
    load_scenario(edited)
