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
    from skelarm_gui.cli import add_scenario_arguments

    parser.add_argument("scenario", help="scenario TOML file (a robot-only file opens the sandbox)")
    add_scenario_arguments(parser)


def _run(args: argparse.Namespace) -> int:
    from skelarm_gui.cli import simulator_main

    argv = [args.scenario]
    for flag in ("task", "controller", "initial", "save", "duration"):
        value = getattr(args, flag, None)
        if value is not None:
            argv += [f"--{flag}", str(value)]
    if args.pose is not None:
        argv += ["--pose", ",".join(str(v) for v in args.pose)]
    for flag in ("no_joint_limits", "show_com", "no_record"):
        if getattr(args, flag, False):
            argv.append("--" + flag.replace("_", "-"))
    argv += ["--speed", str(args.speed)]
    return simulator_main(argv, prog="skelarm gui")


@skelarm.hookimpl
def skelarm_commands() -> list[CommandSpec]:
    """``skelarm gui``: open the interactive simulator of a scenario."""
    return [
        CommandSpec(
            "gui", "open the interactive simulator of a scenario (skelarm-gui)", _configure, _run
        )
    ]
