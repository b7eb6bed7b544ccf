"""The ``skelarm-gui`` command.

::

    skelarm-gui SCENARIO [--task F] [--controller F] [--initial F] [--pose 20,45]
                         [--no-joint-limits] [--show-com] [--speed X] [--no-record]
                         [--save OUT.sklog.npz [--duration S]]        # headless, no window
    skelarm-gui play LOG [player options]       # the log player (skelarm_gui.player)
    skelarm-gui record ROBOT.toml [recorder options]  # the teach recorder (skelarm_gui.recorder)
    skelarm-gui inspect ROBOT.toml [--initial F] [--pose ...] [--show-com]
    skelarm-gui sandbox ROBOT.toml [--initial F] [--pose ...] [--no-joint-limits] [--show-com] [--speed X]
    skelarm-gui --version                       # this and the kernel's versions, the plugins

``SCENARIO`` opens the simulator (any controlled task type; a robot-only file opens
the sandbox). ``--save`` runs the scenario headless like ``skelarm run`` and writes
the log without importing Qt. This module imports Qt only when a window opens.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from skelarm import ConfigError, LogFormatError
from skelarm.seedcli import (
    add_scenario_arguments,
    add_view_arguments,
    run_simulator_script,
    scenario_from_args,
    warnings_to_stderr,
)

__all__ = ["main", "simulator_main"]

SUBCOMMANDS = ("play", "record", "inspect", "sandbox")

USAGE = """\
usage: skelarm-gui SCENARIO.toml [options]      open the interactive simulator
       skelarm-gui play LOG.sklog.npz [options]  replay a run log (or --export a video)
       skelarm-gui record ROBOT.toml [options]   teach recorder: drag the tip, save a reference
       skelarm-gui inspect ROBOT.toml            kinematics inspector (sliders, drag-to-IK)
       skelarm-gui sandbox ROBOT.toml            the arm under zero torque, to feel its dynamics

Simulator options (skelarm-gui SCENARIO.toml --help lists them all):
  --task F --controller F --initial F   override tables from other TOML files
  --pose 20,45          initial joint angles (degrees)
  --speed X             simulation speed relative to real time
  --paused              open paused (Space starts the run)
  --no-record           start with Record off
  --save OUT.sklog.npz  run headless (no window) and save the log

Examples:
  skelarm-gui examples/reach.toml
  skelarm-gui examples/multi_target.toml --paused --speed 0.5
  skelarm-gui play run.sklog.npz --export run.mp4
  skelarm-gui record examples/robots/two_link.toml --output teach.sklog.npz

Exit codes: 0 ok, 1 the simulation diverged (--save: frames so far saved),
  2 bad usage or bad input (one line per problem), 130 interrupted (Ctrl-C).

In a window, press ? or F1 for the keys and mouse actions."""


def _fail(message: str) -> int:
    print(f"skelarm-gui: {message}", file=sys.stderr)
    return 2


def simulator_main(
    argv: Sequence[str], *, prog: str = "skelarm-gui", description: str | None = None
) -> int:
    """``prog SCENARIO [flags]``: open the simulator, or with ``--save`` run headless.

    The same arguments and behaviour as the seed scripts in ``tools/``
    (`skelarm.seedcli`), with ``--active`` for multi-target scenarios.
    """
    return run_simulator_script(
        list(argv),
        prog=prog,
        description=description or "Open the interactive simulator of a scenario.",
        active=True,
    )


def _robot_main(argv: Sequence[str], kind: str) -> int:
    parser = argparse.ArgumentParser(
        prog=f"skelarm-gui {kind}",
        description={
            "inspect": "Kinematics inspector: joint sliders, click/drag the tip by IK.",
            "sandbox": "Dynamics sandbox: the arm under zero torque, with friction and energy readouts.",
        }[kind],
        epilog="examples:\n"
        f"  skelarm-gui {kind} examples/reach.toml\n"
        f"  skelarm-gui {kind} examples/reach_four_joint.toml --pose 20,45,30,10 --show-com\n"
        "\n"
        "exit codes: 0 ok (the window closed), 2 bad usage or bad input (a problem in the\n"
        "  robot file, no display), 130 interrupted (Ctrl-C).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scenario_arguments(parser, controlled=False, metavar="ROBOT")
    add_view_arguments(parser, record=False)
    args = parser.parse_args(list(argv))
    try:
        with warnings_to_stderr():  # "warning: FILE: …", not Python's source-line format
            scenario = scenario_from_args(args)
        from skelarm_gui.app import launch

        return launch(
            scenario,
            kind="inspector" if kind == "inspect" else "sandbox",
            show_com=args.show_com,
            speed=args.speed,
            paused=args.paused,
        )
    except ConfigError as exc:
        return _fail(str(exc))


def _play_main(argv: Sequence[str]) -> int:
    try:
        from skelarm_gui import player  # type: ignore[attr-defined,unused-ignore]
    except ImportError as exc:
        return _fail(f"the log player is not available in this installation ({exc})")
    try:
        return int(player.main(list(argv)))
    except (ConfigError, LogFormatError) as exc:
        return _fail(str(exc))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``skelarm-gui`` (see the module docstring)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["--version"]:
        from importlib.metadata import version

        from skelarm.about import version_text

        print(f"skelarm-gui {version('skelarm-gui')}\n{version_text()}")
        return 0
    if args and args[0] == "play":
        return _play_main(args[1:])
    if args and args[0] == "record":
        from skelarm_gui.recorder import main as recorder_main

        return recorder_main(args[1:], prog="skelarm-gui record")
    if args and args[0] in ("inspect", "sandbox"):
        return _robot_main(args[1:], args[0])
    if args and args[0] == "run":  # ``skelarm-gui run SCENARIO`` reads naturally too
        args = args[1:]
    if not args or args[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    if args[0].endswith(".npz"):
        return _fail(
            f"{args[0]} is a run log, not a scenario: replay it with `skelarm-gui play {args[0]}`"
        )
    return simulator_main(args)


if __name__ == "__main__":
    sys.exit(main())
