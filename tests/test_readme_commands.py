"""The commands and the Python snippet in README.md work as written.

README.md's fenced ``sh`` blocks are read as one shell session in a scratch copy of
the examples. The commands run side by side, but one that reads another's output
waits for it (``rerun`` waits for ``run --save reach.sklog.npz``).
``uv run X`` becomes the same console script of this environment (no nested ``uv``).
Every README command has a check below or a reason to skip it, so a new command in
the README fails here until someone says what it should do. docs/cli.md must
document every subcommand and flag the parsers define.
"""

from __future__ import annotations

import argparse
import glob
import re
import shlex
import subprocess
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import attrs
import numpy as np
import pytest

from skelarm import Registry, StateLog, load_scenario, run_scenario

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
REACH = tomllib.loads((REPO / "examples" / "reach.toml").read_text(encoding="utf-8"))
REACH_FRAMES = round(REACH["task"]["duration"] / REACH["simulator"]["dt"]) + 1

# Plugins each subprocess loads: None = every installed one (what a user's shell gets).
# The reach commands load only what a reach needs, which keeps each process quick.
REACHING = ("tasks_reaching", "ctrl_classic", "ctrl_reaching", "ctrl_mpc")

FENCE = re.compile(r"^```(\w*)\s*\n(.*?)^```\s*$", re.MULTILINE | re.DOTALL)


def fenced_blocks(language: str) -> list[str]:
    """The bodies of README.md's fenced blocks in ``language``, in order."""
    text = README.read_text(encoding="utf-8")
    return [body for lang, body in FENCE.findall(text) if lang == language]


def readme_commands() -> list[str]:
    """Every command line of the README's ``sh`` blocks, comments stripped."""
    commands = []
    for block in fenced_blocks("sh"):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            if words:
                commands.append(" ".join(words))
    return commands


COMMANDS = readme_commands()


# --------------------------------------------------------------------------------------
# What each command must do
# --------------------------------------------------------------------------------------
Check = Callable[[subprocess.CompletedProcess[str], Path], None]


def _summary_rows(stdout: str) -> dict[str, str]:
    """``skelarm run``'s summary as {row name: value} (metric rows are indented)."""
    rows = {}
    for line in stdout.splitlines():
        parts = re.split(r"\s{2,}", line.strip(), maxsplit=1)
        if len(parts) == 2:
            rows[parts[0]] = parts[1]
    return rows


def _assert_reach_summary(stdout: str, controller: str) -> None:
    rows = _summary_rows(stdout)
    assert rows["controller"] == controller
    assert rows["frames"].startswith(f"{REACH_FRAMES} ")
    assert rows["reach.reached"] == "true"
    tip = [float(v) for v in re.findall(r"-?\d+\.\d+", rows["final tip"])]
    target = REACH["task"]["target"]
    assert np.hypot(*np.subtract(tip, target["pos"])) < target["tolerance"]
    value, unit = rows["reach.final_tip_error"].split()  # the unit reach declares
    assert unit == "m" and float(value) < target["tolerance"]
    assert "human_likeness.path_straightness" in rows


def check_run(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    _assert_reach_summary(result.stdout, REACH["controller"]["type"])


def check_run_save(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    _assert_reach_summary(result.stdout, REACH["controller"]["type"])
    assert "saved       reach.sklog.npz" in result.stdout
    log = StateLog.load(cwd / "reach.sklog.npz")
    assert len(log) == REACH_FRAMES
    assert log.extra["source_config"]["controller"] == REACH["controller"]


def check_rerun(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    assert "re-run matches the recording bit for bit" in result.stdout
    assert "DIFFERS" not in result.stdout


def check_export(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    assert result.stdout.strip() == "wrote edited.toml"
    edited = tomllib.loads((cwd / "edited.toml").read_text(encoding="utf-8"))
    for section in ("skeleton", "initial", "controller"):
        assert edited[section] == REACH[section]
    assert edited["task"]["target"] == REACH["task"]["target"]
    assert edited["simulator"]["dt"] == REACH["simulator"]["dt"]


def check_plot(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    assert result.stdout.strip() == "wrote reach.png"
    assert (cwd / "reach.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def check_export_data(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    assert result.stdout.strip() == f"wrote reach.csv ({REACH_FRAMES} rows, 13 columns)"
    header = (cwd / "reach.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header.startswith("time,q1,q2,dq1,dq2,tau1,tau2,tip_x,tip_y")


def check_mpc_run(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    _assert_reach_summary(result.stdout, "mpc")


def check_validate(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    files = sorted(glob.glob("examples/*.toml", root_dir=cwd))
    assert files, "the README's glob matches no example"
    for name in files:
        assert re.search(
            rf"^{re.escape(name)}: ok \(task \w+, controller \w+\)$", result.stdout, re.M
        )
    assert f"all {len(files)} files are valid" in result.stdout


def check_plugins(result: subprocess.CompletedProcess[str], cwd: Path) -> None:
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["PLUGIN", "DISTRIBUTION", "VERSION", "PROVIDES"]
    listed = {line.split()[1] for line in lines[1:] if line.strip()}
    expected = {
        "skelarm-tasks-reaching",
        "skelarm-tasks-tracking",
        "skelarm-ctrl-classic",
        "skelarm-ctrl-reaching",
        "skelarm-ctrl-mpc",
        "skelarm-gui",
    }
    assert expected <= listed
    assert "FAILED" not in result.stdout


@attrs.frozen
class Expected:
    """How to run one README command and what it must do."""

    check: Check
    plugins: Sequence[str] | None = None
    after: tuple[str, ...] = ()  # commands whose files this one reads


SAVE = "uv run skelarm run examples/reach.toml --save reach.sklog.npz"
CHECKS: dict[str, Expected] = {
    "uv run skelarm run examples/reach.toml": Expected(check_run, REACHING),
    SAVE: Expected(check_run_save, REACHING),
    "uv run skelarm rerun reach.sklog.npz --check": Expected(check_rerun, REACHING, (SAVE,)),
    "uv run skelarm export-config reach.sklog.npz -o edited.toml": Expected(
        check_export, REACHING, (SAVE,)
    ),
    "uv run skelarm plot reach.sklog.npz -o reach.png": Expected(check_plot, REACHING, (SAVE,)),
    "uv run skelarm export-data reach.sklog.npz -o reach.csv": Expected(
        check_export_data, REACHING, (SAVE,)
    ),
    "uv run skelarm run examples/reach.toml --controller examples/controllers/mpc.toml": Expected(
        check_mpc_run, REACHING
    ),
    "uv run skelarm validate examples/*.toml": Expected(check_validate),
    "uv run skelarm plugins": Expected(check_plugins),
}

SKIPS = {
    "uv run --group dev pytest": "runs this very test suite (it would recurse)",
    "uv run skelarm-gui": "opens an interactive Qt window (GUI); headless runs are tested here",
}


def skip_reason(command: str) -> str | None:
    """Why ``command`` is not run here, or None."""
    for prefix, reason in SKIPS.items():
        if command == prefix or command.startswith(prefix + " "):
            return reason
    return None


def expand_globs(argv: Sequence[str], cwd: Path) -> list[str]:
    """Expand shell wildcards against ``cwd``, as ``sh`` would (a pattern matching nothing stays)."""
    out: list[str] = []
    for arg in argv:
        matches = sorted(glob.glob(arg, root_dir=cwd)) if any(c in arg for c in "*?[") else []
        out.extend(matches or [arg])
    return out


# --------------------------------------------------------------------------------------
# The session
# --------------------------------------------------------------------------------------
class ReadmeSession:
    """The README's commands, all started at once in one working directory; a command
    that reads another's output (``Expected.after``) waits for it first."""

    def __init__(self, cwd: Path, run_command: Callable[..., Any], pool: Executor) -> None:
        self.cwd = cwd
        self.futures: dict[str, Future[subprocess.CompletedProcess[str]]] = {}
        for command in COMMANDS:  # README order: whatever a command waits for is already queued
            if skip_reason(command) is None and command not in self.futures:
                self.futures[command] = pool.submit(self._run, command, run_command)

    def _run(
        self, command: str, run_command: Callable[..., Any]
    ) -> subprocess.CompletedProcess[str]:
        expected = CHECKS[command]
        for earlier in expected.after:
            self.futures[earlier].result()
        argv = expand_globs(shlex.split(command), self.cwd)
        result: subprocess.CompletedProcess[str] = run_command(
            argv, cwd=self.cwd, plugins=expected.plugins
        )
        return result

    def result(self, command: str) -> subprocess.CompletedProcess[str]:
        """The finished run of ``command``."""
        return self.futures[command].result()


@pytest.fixture(scope="module")
def session(
    module_workdir: Path, run_command: Callable[..., Any], command_pool: Executor
) -> ReadmeSession:
    return ReadmeSession(module_workdir, run_command, command_pool)


def test_readme_has_commands_and_every_one_is_checked_or_skipped() -> None:
    assert len(COMMANDS) >= len(CHECKS)
    unaccounted = [c for c in COMMANDS if c not in CHECKS and skip_reason(c) is None]
    assert not unaccounted, f"README commands without a check here: {unaccounted}"
    missing = [c for c in CHECKS if c not in COMMANDS]
    assert not missing, f"checks for commands no longer in the README: {missing}"


@pytest.mark.parametrize("index", range(len(COMMANDS)), ids=COMMANDS)
def test_readme_command_works_as_written(index: int, session: ReadmeSession) -> None:
    command = COMMANDS[index]
    reason = skip_reason(command)
    if reason is not None:
        pytest.skip(f"{command!r}: {reason}")
    result = session.result(command)
    assert result.returncode == 0, f"{command} exited {result.returncode}:\n{result.stderr}"
    assert "Traceback" not in result.stderr
    CHECKS[command].check(result, session.cwd)


def test_readme_python_snippet_runs(
    plugins: Registry,
    workdir: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    (snippet,) = fenced_blocks("python")
    monkeypatch.chdir(workdir)
    exec(compile(snippet, str(README), "exec"), {"__name__": "readme_snippet"})
    printed = capsys.readouterr().out
    assert "'controller_type': 'computed_torque'" in printed
    saved = StateLog.load(workdir / "reach.sklog.npz")
    assert len(saved) == REACH_FRAMES
    # What it printed is the final tip of the run it saved.
    tip = [float(v) for v in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", printed.split("]")[0])]
    np.testing.assert_allclose(tip, saved["tip"][-1], rtol=1e-6)


def test_readme_python_snippet_matches_the_command_line_run(
    plugins: Registry, workdir: Path, session: ReadmeSession
) -> None:
    # `skelarm run --save` (a subprocess) and the API give the same run, bit for bit.
    assert session.result(SAVE).returncode == 0
    from_cli = StateLog.load(session.cwd / "reach.sklog.npz")
    from_api = run_scenario(load_scenario(workdir / "examples" / "reach.toml"))
    for name in from_cli.channels:
        np.testing.assert_array_equal(from_api[name], from_cli[name], err_msg=name)


# --------------------------------------------------------------------------------------
# docs/cli.md
# --------------------------------------------------------------------------------------
CLI_DOCS = REPO / "docs" / "cli.md"


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [
        option
        for action in parser._actions
        for option in action.option_strings
        if option not in ("-h", "--help")
    ]


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_cli_docs_cover_every_skelarm_subcommand_and_flag(skelarm_registry: Any) -> None:
    from skelarm.cli import build_parser

    registry = skelarm_registry(*REACHING, "tasks_tracking", "gui", "study")
    text = CLI_DOCS.read_text(encoding="utf-8")
    subcommands = _subcommands(build_parser(registry))
    assert {"run", "rerun", "export-config", "validate", "plugins", "info", "gui", "study"} <= set(
        subcommands
    )
    missing = []
    for name, sub in subcommands.items():
        section = f"`skelarm {name}`"
        if section not in text:
            missing.append(section)
        missing += [f"skelarm {name} {opt}" for opt in _options(sub) if f"`{opt}" not in text]
    assert not missing, f"docs/cli.md does not document: {missing}"


def test_cli_docs_cover_every_seed_script_flag() -> None:
    from skelarm.seedcli import build_simulator_parser

    text = CLI_DOCS.read_text(encoding="utf-8")
    parser = build_simulator_parser("multi_target_simulator.py", "", active=True)
    missing = [opt for opt in _options(parser) if f"`{opt}" not in text]
    assert not missing, f"docs/cli.md does not document the seed-script flags {missing}"
    for script in sorted((REPO / "tools").glob("*.py")):
        assert f"tools/{script.name}" in text, f"docs/cli.md does not mention tools/{script.name}"
