"""The ``skelarm`` subcommands that hand runs to other tools: ``examples``, ``export-data``, ``plot``.

::

    skelarm examples                       # list the example scenarios that ship with skelarm
    skelarm examples --copy my-examples    # copy them out to edit and run
    skelarm export-data reach.sklog.npz -o reach.csv
    skelarm plot reach.sklog.npz -o reach.png --channels q tau

Each handler returns the exit code and prints its own errors (exit 2 for bad input,
a missing optional dependency included). Files are written atomically.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from skelarm.examples import example_names, examples_dir
from skelarm.logdata import FORMATS, MissingExtraError, table_columns, write_bytes, write_table
from skelarm.plugins import Registry
from skelarm.recording import LogFormatError, StateLog
from skelarm.saving import CONFIG

__all__ = ["COMMANDS", "add_commands"]

EXIT_OK = 0
EXIT_USAGE = 2

COMMANDS = ("examples", "export-data", "plot")
"""The names of the subcommands this module adds."""

Subparser = Callable[..., argparse.ArgumentParser]


def _fail(message: str) -> int:
    print(message, file=sys.stderr)
    return EXIT_USAGE


def _load(path: Path) -> StateLog:
    return StateLog.load(path)


def _cmd_examples(args: argparse.Namespace, registry: Registry) -> int:
    names = example_names()
    if args.copy is None:
        print(f"# {len(names)} examples in {examples_dir()}")
        for name in names:
            print(name)
        return EXIT_OK
    source = examples_dir()
    destination: Path = args.copy
    clashes = [
        name
        for name in names
        if (destination / name).exists()
        and (destination / name).read_bytes() != (source / name).read_bytes()
    ]
    if clashes:
        return _fail(
            f"{destination} already has different files named {', '.join(clashes)}: "
            "nothing copied; choose another directory or move those files away"
        )
    for name in names:
        target = destination / name
        target.parent.mkdir(parents=True, exist_ok=True)
        # Any existing file there has these very bytes (checked above): replacing is safe.
        write_bytes(target, (source / name).read_bytes(), CONFIG, force=True)
    print(f"copied {len(names)} examples to {destination}")
    print(f"try: skelarm run {destination / 'reach.toml'}")
    return EXIT_OK


def _cmd_export_data(args: argparse.Namespace, registry: Registry) -> int:
    try:
        log = _load(args.log)
        path = write_table(log, args.output)
    except (LogFormatError, MissingExtraError, ValueError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"cannot write {args.output}: {exc}")
    print(f"wrote {path} ({len(log)} rows, {len(table_columns(log))} columns)")
    return EXIT_OK


def _split_channels(values: list[str] | None) -> list[str] | None:
    if values is None:
        return None
    return [name for value in values for name in value.split(",") if name]


def _cmd_plot(args: argparse.Namespace, registry: Registry) -> int:
    from skelarm.plotting import plot_log, save_plot

    try:
        log = _load(args.log)
        figure = plot_log(log, _split_channels(args.channels), title=args.title, registry=registry)
        path = save_plot(figure, args.output, dpi=args.dpi)
    except (LogFormatError, MissingExtraError, ValueError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"cannot write {args.output}: {exc}")
    print(f"wrote {path}")
    return EXIT_OK


def add_commands(subparsers: Any, subparser: Subparser) -> None:
    """Add ``examples``, ``export-data`` and ``plot`` through the CLI's ``subparser`` factory
    (``subparser(subparsers, name, help, example, handler, exits=...)``)."""
    examples = subparser(
        subparsers,
        "examples",
        "list the example scenarios that ship with skelarm, or copy them to a directory",
        "skelarm examples --copy my-examples && skelarm run my-examples/reach.toml",
        _cmd_examples,
        exits="0 ok, 2 bad usage, or DIR holds a different file of an example's name "
        "(nothing is copied)",
    )
    examples.add_argument(
        "--copy",
        type=Path,
        metavar="DIR",
        help="copy every example into DIR (refuses to replace a different file)",
    )

    export = subparser(
        subparsers,
        "export-data",
        "write a log's channels as a table: CSV or Parquet, one column per channel column",
        "skelarm export-data reach.sklog.npz -o reach.csv",
        _cmd_export_data,
        exits="0 written, 2 bad usage, a file that is not a skelarm log, an unknown "
        "suffix or a missing pandas/pyarrow",
    )
    export.add_argument("log", metavar="LOG", type=Path, help="a .sklog.npz file")
    export.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FILE",
        help=f"the table to write; the suffix picks the format ({', '.join(FORMATS)}; "
        'Parquet needs pip install "skelarm[data]")',
    )

    plot = subparser(
        subparsers,
        "plot",
        "draw a log: the tip path with the task overlay beside channels over time",
        "skelarm plot reach.sklog.npz -o reach.png --channels q tau",
        _cmd_plot,
        exits="0 written, 2 bad usage, a file that is not a skelarm log, an unknown "
        "channel or suffix, or a missing matplotlib",
    )
    plot.add_argument("log", metavar="LOG", type=Path, help="a .sklog.npz file")
    plot.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="FIG",
        help='the figure to write: .png, .svg or .pdf (needs pip install "skelarm[plot]")',
    )
    plot.add_argument(
        "--channels",
        nargs="+",
        metavar="NAME",
        help="channels to plot over time, space- or comma-separated (default: q dq tau)",
    )
    plot.add_argument("--title", metavar="TEXT", help="figure title (default: task and controller)")
    plot.add_argument("--dpi", type=int, default=120, help="resolution of a PNG (default 120)")
