"""The ``skelarm-gui`` command.

::

    skelarm-gui SCENARIO [--task F] [--controller F] [--initial F] [--pose 20,45]
                         [--no-joint-limits] [--show-com] [--speed X] [--no-record]
                         [--save OUT.sklog.npz [--duration S]]        # headless, no window
    skelarm-gui play LOG [player options]       # the log player (skelarm_gui.player)
    skelarm-gui inspect ROBOT.toml [--initial F] [--pose ...] [--show-com]
    skelarm-gui sandbox ROBOT.toml [--initial F] [--pose ...] [--no-joint-limits] [--show-com] [--speed X]

``SCENARIO`` opens the simulator (any controlled task type; a robot-only file opens
the sandbox). ``--save`` runs the scenario headless like ``skelarm run`` and writes
the log without importing Qt. This module imports Qt only when a window opens.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from skelarm import ConfigError, LogFormatError, Scenario, SimulationError, run_scenario

__all__ = ["add_scenario_arguments", "main", "parse_pose", "scenario_from_args", "simulator_main"]

SUBCOMMANDS = ("play", "inspect", "sandbox")


def parse_pose(text: str) -> list[float]:
    """``"20,45"`` → [20.0, 45.0] (degrees) for ``--pose``."""
    try:
        return [float(part) for part in text.replace(" ", "").split(",") if part]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--pose needs comma-separated angles in degrees, e.g. 20,45; got {text!r}"
        ) from None


def add_scenario_arguments(parser: argparse.ArgumentParser, *, controlled: bool = True) -> None:
    """The seed scripts' flags: ``--initial``, ``--pose``, ``--no-joint-limits``,
    ``--show-com``, ``--speed``; with ``controlled`` also ``--task``, ``--controller``,
    ``--save``, ``--duration``, ``--no-record``."""
    parser.add_argument("--initial", metavar="FILE", help="override [initial] from this TOML file")
    parser.add_argument(
        "--pose", type=parse_pose, metavar="A,B,…", help="initial joint angles (degrees)"
    )
    parser.add_argument(
        "--no-joint-limits",
        action="store_true",
        help="joint limits constrain only posing/IK, not the dynamics",
    )
    parser.add_argument("--show-com", action="store_true", help="draw the link centres of mass")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="simulation speed vs real time (default 1)"
    )
    if controlled:
        parser.add_argument("--task", metavar="FILE", help="override [task] from this TOML file")
        parser.add_argument(
            "--controller", metavar="FILE", help="override [controller] from this TOML file"
        )
        parser.add_argument(
            "--save",
            metavar="LOG",
            help="run headless (no window) and write the run log (.sklog.npz)",
        )
        parser.add_argument(
            "--duration", type=float, help="run length for --save (s; default [task].duration)"
        )
        parser.add_argument(
            "--no-record", action="store_true", help="start the simulator with Record off"
        )


def scenario_from_args(args: argparse.Namespace, path: str | Path) -> Scenario:
    """The scenario at ``path`` with the overrides given on the command line."""
    from skelarm_gui.app import prepare_scenario

    return prepare_scenario(
        path,
        task=getattr(args, "task", None),
        controller=getattr(args, "controller", None),
        initial=args.initial,
        pose=args.pose,
        enforce_limits=False if args.no_joint_limits else None,
    )


def _fail(message: str) -> int:
    print(f"skelarm-gui: {message}", file=sys.stderr)
    return 2


def simulator_main(
    argv: Sequence[str], *, prog: str = "skelarm-gui", description: str | None = None
) -> int:
    """``prog SCENARIO [flags]``: open the simulator, or with ``--save`` run headless.

    The seed scripts in ``tools/`` can call this directly with their own ``prog``.
    """
    parser = argparse.ArgumentParser(
        prog=prog, description=description or "Open the interactive simulator of a scenario."
    )
    parser.add_argument("scenario", help="scenario TOML file")
    add_scenario_arguments(parser)
    args = parser.parse_args(list(argv))
    try:
        scenario = scenario_from_args(args, args.scenario)
        if args.save:
            log = run_scenario(scenario, duration=args.duration)
            path = log.save(args.save)
            tip = log["tip"][-1]
            print(f"wrote {path} ({len(log)} frames, final tip ({tip[0]:.4f}, {tip[1]:.4f}) m)")
            return 0
        from skelarm_gui.app import launch

        return launch(scenario, show_com=args.show_com, speed=args.speed, record=not args.no_record)
    except ConfigError as exc:
        return _fail(str(exc))
    except SimulationError as exc:
        return _fail(str(exc))


def _robot_main(argv: Sequence[str], kind: str) -> int:
    parser = argparse.ArgumentParser(
        prog=f"skelarm-gui {kind}",
        description={
            "inspect": "Kinematics inspector: joint sliders, click/drag the tip by IK.",
            "sandbox": "Dynamics sandbox: the arm under zero torque, with friction and energy readouts.",
        }[kind],
    )
    parser.add_argument(
        "robot", help="robot TOML file ([skeleton], [initial], optional [simulator])"
    )
    add_scenario_arguments(parser, controlled=False)
    args = parser.parse_args(list(argv))
    try:
        scenario = scenario_from_args(args, args.robot)
        from skelarm_gui.app import launch

        return launch(
            scenario,
            kind="inspector" if kind == "inspect" else "sandbox",
            show_com=args.show_com,
            speed=args.speed,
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
    if args and args[0] == "play":
        return _play_main(args[1:])
    if args and args[0] in ("inspect", "sandbox"):
        return _robot_main(args[1:], args[0])
    if args and args[0] == "run":  # ``skelarm-gui run SCENARIO`` reads naturally too
        args = args[1:]
    if not args or args[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if args else 2
    return simulator_main(args)


if __name__ == "__main__":
    sys.exit(main())
