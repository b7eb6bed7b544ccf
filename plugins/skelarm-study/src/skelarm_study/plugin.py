"""The skelarm plugin module of skelarm-study (entry point ``study``): ``skelarm study``.

Importing it imports neither pandas nor Dask (the kernel loads every plugin at
start-up); they are imported when the command runs.
"""

from __future__ import annotations

import argparse

import skelarm
from skelarm import CommandSpec

__all__ = ["skelarm_commands"]


def _configure(parser: argparse.ArgumentParser) -> None:
    from skelarm_study.cli import configure

    configure(parser)


def _run(args: argparse.Namespace) -> int:
    from skelarm_study.cli import run

    return run(args)


@skelarm.hookimpl
def skelarm_commands() -> list[CommandSpec]:
    """``skelarm study``: run a parameter study and write its results table."""
    return [
        CommandSpec(
            "study",
            "run a parameter study (grid, zip, random) and write one results row per run",
            _configure,
            _run,
        )
    ]
