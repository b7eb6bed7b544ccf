"""Tiered runs: a short run interpreted without numba, bit for bit the compiled run
(also re-run from its log), and the choice ``loop="auto"`` makes. Every example
interpreted against compiled: ``test_compiled_examples.py``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from skelarm import Registry, StateLog, compare_logs, load_scenario, rerun_log, run_scenario
from skelarm.compiled import choose_tier
from skelarm.integrators import CLAMP, RK4, SEMI_IMPLICIT_EULER

REPO = Path(__file__).resolve().parents[1]


def _run_in_fresh_process(code: str, tmp_path: Path) -> dict[str, object]:
    # An empty numba cache: nothing is compiled or cached, as on a first run.
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, env=env
    )
    assert result.returncode == 0, result.stderr
    return dict(json.loads(result.stdout.strip().splitlines()[-1]))


def test_a_short_run_runs_interpreted_without_numba_and_matches_the_compiled_run(
    tmp_path: Path, plugins: Registry
) -> None:
    saved = tmp_path / "reach.sklog.npz"
    code = (
        "import json, sys\n"
        "from skelarm import load_scenario, run_scenario\n"
        f"log = run_scenario(load_scenario({str(REPO / 'examples' / 'reach.toml')!r}))\n"
        f"log.save({str(saved)!r})\n"
        "print(json.dumps({'loop': log.extra['run']['loop'], 'numba': 'numba' in sys.modules}))\n"
    )
    assert _run_in_fresh_process(code, tmp_path) == {"loop": "interpreted", "numba": False}
    recorded = StateLog.load(saved)
    # Reference (IK along the path) and run compiled in this process: bit for bit.
    compiled = run_scenario(load_scenario(REPO / "examples" / "reach.toml"), loop="compiled")
    assert compiled.extra["run"]["loop"] == "compiled"
    assert compare_logs(recorded, compiled) == []
    rerun = rerun_log(recorded)
    assert rerun.extra["run"]["loop"] == "interpreted"
    assert compare_logs(recorded, rerun) == []


def test_skelarm_run_loop_flag_forces_a_path_and_interpreted_imports_no_numba(
    tmp_path: Path,
) -> None:
    code = (
        "import json, sys\n"
        "from skelarm.cli import main\n"
        f"code = main(['run', {str(REPO / 'examples' / 'reach.toml')!r}, '-q', '--loop', "
        f"'interpreted', '--save', {str(tmp_path / 'a.sklog.npz')!r}])\n"
        "print(json.dumps({'code': code, 'numba': 'numba' in sys.modules}))\n"
    )
    assert _run_in_fresh_process(code, tmp_path) == {"code": 0, "numba": False}
    assert StateLog.load(tmp_path / "a.sklog.npz").extra["run"]["loop"] == "interpreted"


def test_auto_compiles_a_long_run_and_a_law_compiled_in_this_process(
    plugins: Registry,
) -> None:
    scenario = load_scenario(REPO / "examples" / "reach.toml")
    law = scenario.take_controller(0.002).compiled_law()
    assert law is not None
    # Ten minutes of simulated time at dt 0.002: interpreted far beyond any compile.
    assert choose_tier(law, 300_000, SEMI_IMPLICIT_EULER, CLAMP) == "compiled"
    assert choose_tier(law, 60_000, RK4, CLAMP) == "compiled"
    # Once the loop, law and plant are compiled here, even a short run uses them.
    run_scenario(scenario, loop="compiled")
    assert choose_tier(law, 10, SEMI_IMPLICIT_EULER, CLAMP) == "compiled"
    assert run_scenario(scenario).extra["run"]["loop"] == "compiled"
