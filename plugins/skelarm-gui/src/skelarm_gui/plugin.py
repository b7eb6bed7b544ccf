"""The skelarm-gui plugin: adds ``skelarm gui SCENARIO`` to the kernel command line.

Importing this module does not import Qt (the kernel loads every plugin at start-up);
the window code is imported only when the command runs.
"""

from __future__ import annotations

import argparse

import skelarm
from skelarm import CommandSpec

__all__ = ["skelarm_commands"]


def _configure(parser: argparse.ArgumentParser) -> None:
    from skelarm.seedcli import add_simulator_arguments, simulator_epilog

    add_simulator_arguments(parser, active=True)
    parser.epilog = simulator_epilog("skelarm gui")
    parser.formatter_class = argparse.RawDescriptionHelpFormatter


def _run(args: argparse.Namespace) -> int:
    from skelarm.seedcli import run_simulator_args

    return run_simulator_args(args)


@skelarm.hookimpl
def skelarm_commands() -> list[CommandSpec]:
    """``skelarm gui``: open the interactive simulator of a scenario."""
    return [
        CommandSpec(
            "gui", "open the interactive simulator of a scenario (skelarm-gui)", _configure, _run
        )
    ]
