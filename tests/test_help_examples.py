"""Every command's ``--help`` ends with examples a user can copy.

The commands are every ``skelarm`` subcommand the installed plugins add (``gui``,
``study``…) as well as the built-in ones, the ``skelarm-gui`` subcommands, and every
script under ``tools/``: the help of each is produced in this process, as the console
scripts produce it, and must hold an ``example:``/``examples:`` section whose lines
start with the command's own name, and state the command's exit codes.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import runpy
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TOOLS = sorted((REPO / "tools").glob("*.py"))


def _examples(help_text: str) -> list[str]:
    """The example lines of a help text (the indented lines after ``example(s):``)."""
    match = re.search(r"^examples?:\n((?:  .*\n?)+)", help_text, re.MULTILINE)
    return [line.strip() for line in match.group(1).splitlines()] if match else []


def _exit_codes(help_text: str) -> list[str]:
    """The exit codes a help text states (``exit codes: 0 ok, 2 bad usage…``)."""
    match = re.search(r"^exit (?:codes|status):(.*(?:\n  .*)*)", help_text, re.M | re.I)
    return re.findall(r"(?:^|[\s,])(\d+)\s", match.group(1) + " ") if match else []


def _skelarm_help_texts() -> dict[str, str]:
    """``{subcommand: its --help}`` with every installed plugin, taken when collected
    (the tests themselves run with a per-test registry)."""
    from skelarm.cli import build_parser
    from skelarm.plugins import get_registry

    parser = build_parser(get_registry())
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {name: sub.format_help() for name, sub in action.choices.items()}


SKELARM_HELP = _skelarm_help_texts()


def test_the_skelarm_help_has_examples() -> None:
    from skelarm.cli import build_parser
    from skelarm.plugins import get_registry

    help_text = build_parser(get_registry()).format_help()
    assert _examples(help_text)
    assert _exit_codes(help_text) == ["0", "1", "2", "130"]


def test_the_plugin_subcommands_are_among_them() -> None:
    assert {"gui", "study"} <= set(SKELARM_HELP)


@pytest.mark.parametrize("name", sorted(SKELARM_HELP))
def test_every_skelarm_subcommand_help_has_examples(name: str) -> None:
    examples = _examples(SKELARM_HELP[name])
    assert examples, f"`skelarm {name} --help` shows no examples"
    assert all(line.startswith(("skelarm ", "SKELARM_")) for line in examples), examples
    codes = _exit_codes(SKELARM_HELP[name])
    assert {"0", "2"} <= set(codes), f"`skelarm {name} --help` states no exit codes"


@pytest.mark.parametrize("sub", ["play", "record", "inspect", "sandbox"])
def test_every_skelarm_gui_subcommand_help_has_examples(sub: str) -> None:
    pytest.importorskip("skelarm_gui")
    from skelarm_gui.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        try:
            code = main([sub, "--help"])
        except SystemExit as exc:
            code = exc.code
    assert code in (0, None)
    examples = _examples(out.getvalue())
    assert examples, f"`skelarm-gui {sub} --help` shows no examples"
    assert all(line.startswith(f"skelarm-gui {sub} ") for line in examples), examples
    assert {"0", "2"} <= set(_exit_codes(out.getvalue())), f"`skelarm-gui {sub} --help`"


def test_the_skelarm_gui_overview_states_the_exit_codes() -> None:
    pytest.importorskip("skelarm_gui")
    from skelarm_gui.cli import USAGE

    assert _exit_codes(USAGE) == ["0", "1", "2", "130"]


@pytest.mark.parametrize("script", TOOLS, ids=lambda p: p.name)
def test_every_tools_script_help_has_examples(script: Path) -> None:
    pytest.importorskip("skelarm_gui")
    saved = sys.argv
    sys.argv = [script.name, "--help"]
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
            runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = saved
    assert done.value.code in (0, None)
    examples = _examples(out.getvalue())
    assert examples, f"`{script.name} --help` shows no examples"
    assert all(script.name in line for line in examples), examples
    assert {"0", "2"} <= set(_exit_codes(out.getvalue())), f"`{script.name} --help`"
