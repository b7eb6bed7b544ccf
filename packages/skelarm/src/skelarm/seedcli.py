"""The argument handling shared by the seed scripts in ``tools/`` (and the GUI).

Every per-task simulator script takes the same arguments::

    SCENARIO               the scenario TOML
    --save LOG             run headless and save the run log (.sklog.npz)
    --controller FILE      replace [controller] (by its [controller] table, or the whole file)
    --task FILE            replace [task]
    --initial FILE         replace [initial]
    --pose 20,45           start pose in degrees (wins over everything else)
    --no-joint-limits      joint limits do not act as hard stops ([simulator].enforce_limits = false)
    --duration S           run / motion length in s ([task].duration = S)
    --show-com, --speed X, --paused, --no-record   window options (ignored with --save)

Every override ends up in the scenario config, so the saved log embeds it and
``rerun``/``export`` reproduce the run. Without ``--save`` the script opens the
interactive simulator of ``skelarm-gui`` (``skelarm_gui.launch(scenario)``) when that
distribution is installed, and otherwise says that it is needed.

Exit codes: 0 success; 1 the simulation diverged (the frames so far are still saved
with ``--save``); 2 bad input (a `ConfigError`: one line per problem, naming the file
and key) or a missing GUI.

``tools/export_config.py`` is `export_config_main`.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import attrs

from skelarm.config import ConfigError, load_toml
from skelarm.plugins import Registry, get_registry
from skelarm.recording import LogFormatError, StateLog
from skelarm.saving import free_path
from skelarm.scenario import (
    Scenario,
    apply_overrides,
    export_scenario_toml,
    run_metrics,
    run_scenario,
    scenario_from_config,
)
from skelarm.simulate import SimulationError
from skelarm.task import with_active_target

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_DIVERGED",
    "GUI_MISSING_MESSAGE",
    "add_scenario_arguments",
    "add_simulator_arguments",
    "add_view_arguments",
    "build_simulator_parser",
    "export_config_main",
    "format_metrics",
    "parse_pose",
    "run_headless",
    "run_simulator_args",
    "run_simulator_script",
    "scenario_from_args",
    "simulator_epilog",
    "warnings_to_stderr",
]

EXIT_DIVERGED = 1
EXIT_BAD_INPUT = 2

GUI_MISSING_MESSAGE = (
    "the interactive simulator needs skelarm-gui: pip install skelarm-gui "
    "(or pass --save LOG to run headless)"
)


# --------------------------------------------------------------------------------------
# Arguments
# --------------------------------------------------------------------------------------
def parse_pose(text: str) -> list[float]:
    """``"20,45"`` → [20.0, 45.0] (degrees); an argparse ``type``."""
    try:
        values = [float(part) for part in text.replace(" ", "").split(",") if part != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected joint angles in degrees separated by commas, e.g. 20,45; got {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected at least one joint angle, got {text!r}")
    return values


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a duration in seconds, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(
            f"the duration must be a positive number of seconds, got {text!r}"
        )
    return value


def _index(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a target index (0, 1, …), got {text!r}"
        ) from None


def _positive_factor(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a speed factor, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"the speed must be a positive number, got {text!r}")
    return value


def add_scenario_arguments(
    parser: argparse.ArgumentParser,
    *,
    active: bool = False,
    controlled: bool = True,
    metavar: str = "SCENARIO",
) -> None:
    """Add the scenario file and its override flags to ``parser``.

    Always ``--initial``, ``--pose``, ``--no-joint-limits``; with ``controlled`` also
    ``--controller``, ``--task`` and ``--duration``; with ``active`` also ``--active``.
    """
    parser.add_argument("scenario", metavar=metavar, type=Path, help="scenario TOML file")
    if controlled:
        parser.add_argument(
            "--controller",
            metavar="FILE",
            type=Path,
            help="replace the [controller] table by this file's (or by the whole file)",
        )
        parser.add_argument(
            "--task", metavar="FILE", type=Path, help="replace the [task] table by this file's"
        )
    parser.add_argument(
        "--initial", metavar="FILE", type=Path, help="replace the [initial] table by this file's"
    )
    parser.add_argument(
        "--pose", metavar="DEG,DEG", type=parse_pose, help="start pose in degrees, e.g. 20,45"
    )
    parser.add_argument(
        "--no-joint-limits",
        action="store_true",
        help="joint limits are not hard stops in the dynamics (they still bound posing and IK)",
    )
    if controlled:
        parser.add_argument(
            "--duration",
            metavar="S",
            type=_positive_seconds,
            help="run (and motion) length in seconds",
        )
    if active:
        parser.add_argument(
            "--active",
            metavar="I",
            type=_index,
            help="the target to reach first, as [task].active: 0-based, so 0 is the first "
            "target (the window's target 1, key 1)",
        )


def add_view_arguments(parser: argparse.ArgumentParser, *, record: bool = True) -> None:
    """The window options: ``--show-com``, ``--speed``, ``--paused`` (and ``--no-record``)."""
    parser.add_argument("--show-com", action="store_true", help="draw the link centres of mass")
    parser.add_argument(
        "--speed",
        metavar="X",
        type=_positive_factor,
        default=1.0,
        help="simulation speed relative to real time (default 1)",
    )
    parser.add_argument(
        "--paused", action="store_true", help="open the window paused (Space starts the run)"
    )
    if record:
        parser.add_argument(
            "--no-record", action="store_true", help="start the simulator with Record off"
        )


def add_simulator_arguments(parser: argparse.ArgumentParser, *, active: bool = False) -> None:
    """Everything a per-task simulator takes: the scenario flags, the window options, ``--save``."""
    add_scenario_arguments(parser, active=active)
    add_view_arguments(parser)
    parser.add_argument(
        "--save",
        metavar="LOG",
        type=Path,
        help="run headless and save the run log (.sklog.npz) instead of opening the GUI",
    )


def simulator_epilog(prog: str, example: str = "examples/reach.toml") -> str:
    """The examples and exit codes ending a simulator command's ``--help`` (a seed script,
    ``skelarm-gui``, ``skelarm gui``); show it with `argparse.RawDescriptionHelpFormatter`."""
    return (
        "examples:\n"
        f"  {prog} {example}                          # the interactive simulator\n"
        f"  {prog} {example} --save run.sklog.npz     # headless, keep the log\n"
        f"  {prog} {example} --pose 20,45 --controller examples/controllers/joint_pd.toml\n\n"
        "exit codes: 0 ok, 1 the simulation diverged (frames so far saved), 2 bad input."
    )


def build_simulator_parser(
    prog: str, description: str, *, active: bool = False, example: str = "examples/reach.toml"
) -> argparse.ArgumentParser:
    """The parser of a per-task simulator script (see `add_simulator_arguments`)."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description=description,
        epilog=simulator_epilog(prog, example),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_simulator_arguments(parser, active=active)
    return parser


@contextmanager
def warnings_to_stderr() -> Iterator[None]:
    """Show warnings (e.g. a pose clamped into the joint limits) as one plain line each."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for item in caught:
                print(f"warning: {item.message}", file=sys.stderr)


def _with_key(config: dict[str, Any], section: str, key: str, value: Any) -> None:
    table = config.get(section, {})
    if isinstance(table, Mapping):
        config[section] = {**table, key: value}
    # A non-table section is left for scenario loading to report with its key path.


def scenario_from_args(args: argparse.Namespace, *, registry: Registry | None = None) -> Scenario:
    """Load ``args.scenario`` with every override of ``args`` in its config (an override
    file replaces the whole table it names; see `skelarm.scenario.apply_overrides`).

    A robot-only file loads too (for the viewers); running it needs ``[task]`` and
    ``[controller]``. Raises `ConfigError` (naming the file and key of each problem).
    """
    path = Path(args.scenario)
    config, sources = apply_overrides(
        load_toml(path),
        task=getattr(args, "task", None),
        controller=getattr(args, "controller", None),
        initial=args.initial,
        pose=args.pose,
    )
    if getattr(args, "duration", None) is not None:
        _with_key(config, "task", "duration", float(args.duration))
    if getattr(args, "active", None) is not None:
        config = with_active_target(config, args.active)
    if args.no_joint_limits:
        _with_key(config, "simulator", "enforce_limits", False)
    try:
        return scenario_from_config(
            config,
            source=str(path),
            base_dir=path.parent,
            registry=registry,
            controlled=False,
            sources=sources,
        )
    except ConfigError as exc:
        if getattr(args, "duration", None) is None:
            raise
        # The flag set [task].duration: a problem there is the flag's, not the file's.
        raise ConfigError(
            [
                attrs.evolve(p, source="--duration") if p.path == ("task", "duration") else p
                for p in exc.problems
            ],
            exc.source,
            more=exc.more,
        ) from None


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------
def format_metrics(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """One ``set.name = value`` line per metric (floats to 6 significant digits)."""
    lines = []
    for set_name, values in results.items():
        for name, value in values.items():
            text = f"{value:.6g}" if isinstance(value, float) else str(value)
            lines.append(f"{set_name}.{name} = {text}")
    return lines


def run_headless(scenario: Scenario, save: Path, *, out: Any = None) -> int:
    """Run ``scenario``, save its log to ``save``, print a summary and the metrics.

    Returns the exit code: 0, or `EXIT_DIVERGED` (the partial log is saved).
    """
    out = out or sys.stdout
    try:
        log = run_scenario(scenario)
    except SimulationError as exc:
        exc.log.save(save)
        print(f"error: {exc}", file=sys.stderr)
        print(f"saved the {len(exc.log)} frames recorded before that to {save}", file=sys.stderr)
        return EXIT_DIVERGED
    log.save(save)
    print(f"saved {len(log)} frames ({log.time[-1]:.6g} s) to {save}", file=out)
    try:
        metrics = run_metrics(log, registry=scenario.registry)
    except Exception as exc:  # a broken metric plugin must not lose the run
        print(f"warning: metrics unavailable: {exc}", file=sys.stderr)
    else:
        for line in format_metrics(metrics):
            print(line, file=out)
    return 0


def _launch_gui() -> Callable[..., Any] | None:
    try:
        import skelarm_gui  # type: ignore[import-not-found,unused-ignore]
    except ImportError:
        return None
    launch = getattr(skelarm_gui, "launch", None)
    return launch if callable(launch) else None


def run_simulator_script(
    argv: Sequence[str] | None = None,
    *,
    prog: str,
    description: str,
    active: bool = False,
    example: str = "examples/reach.toml",
    registry: Registry | None = None,
) -> int:
    """The whole of a per-task simulator script; returns its exit code."""
    parser = build_simulator_parser(prog, description, active=active, example=example)
    args = parser.parse_args(argv)
    return run_simulator_args(args, registry=registry)


def run_simulator_args(args: argparse.Namespace, *, registry: Registry | None = None) -> int:
    """Run parsed simulator arguments (`add_simulator_arguments`): headless with
    ``--save``, else the interactive simulator; returns the exit code."""
    for line in (registry or get_registry()).conflict_warnings():
        print(f"warning: {line}", file=sys.stderr)
    try:
        with warnings_to_stderr():
            scenario = scenario_from_args(args, registry=registry)
        if args.save is not None:
            return run_headless(scenario, args.save)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader of our output went away; the log is saved
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # e.g. --save into a directory that cannot be written
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    launch = _launch_gui()
    if launch is None:
        print(GUI_MISSING_MESSAGE, file=sys.stderr)
        return EXIT_BAD_INPUT
    result = launch(
        scenario,
        show_com=args.show_com,
        speed=args.speed,
        record=not getattr(args, "no_record", False),
        paused=bool(getattr(args, "paused", False)),
        # F5 in the window re-reads the scenario and override files.
        reload=lambda: scenario_from_args(args, registry=registry),
    )
    return int(result) if isinstance(result, int) else 0


def _default_output(log_path: Path) -> Path:
    name = log_path.name
    for suffix in (".sklog.npz", ".npz"):
        if name.endswith(suffix):
            return log_path.with_name(name[: -len(suffix)] + ".toml")
    return log_path.with_name(name + ".toml")


def export_config_main(argv: Sequence[str] | None = None) -> int:
    """``export_config.py run.sklog.npz --output edited.toml``: write a log's scenario as TOML."""
    parser = argparse.ArgumentParser(
        prog="export_config.py",
        description="Write the scenario embedded in a run log as an editable TOML file "
        "that reproduces the run.",
        epilog="examples:\n"
        "  export_config.py run.sklog.npz --output edited.toml\n"
        "  export_config.py run.sklog.npz            # writes run.toml, or run-1.toml… if taken\n"
        "\n"
        "exit codes: 0 written, 2 bad usage or bad input (not a skelarm log, no embedded\n"
        "  config, FILE exists without --force: nothing is written).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", metavar="LOG", type=Path, help="run log (.sklog.npz)")
    parser.add_argument(
        "--output",
        "-o",
        metavar="FILE",
        type=Path,
        help="TOML file to write (default: LOG with .toml, or the first free NAME-1.toml… "
        "when that exists)",
    )
    parser.add_argument(
        "--force", action="store_true", help="replace FILE if it exists (only with --output)"
    )
    args = parser.parse_args(argv)
    # A default name the user did not choose never replaces a file: take a free one.
    output = args.output or free_path(_default_output(args.log))
    if args.output is None and output != _default_output(args.log):
        print(
            f"note: {_default_output(args.log)} exists; writing {output} instead", file=sys.stderr
        )
    try:
        log = StateLog.load(args.log)
        export_scenario_toml(log, output, force=args.force and args.output is not None)
    except (LogFormatError, ConfigError, ValueError) as exc:
        message = str(exc)
        if isinstance(exc, ConfigError) and not exc.source:
            message = f"{args.log}: {message}"
        print(message, file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {output}")
    return 0
