"""The ``skelarm-gui`` console script: `skelarm_gui.cli.main` behind the Ctrl-C catch.

`skelarm_gui.cli` imports numpy and the kernel at module level (a third of a second), so
the script's entry point is this module, which imports nothing: a Ctrl-C during those
imports ends with one line and exit code 130 like one during the command.
"""

from __future__ import annotations

__all__ = ["main"]


def main() -> int:
    """Entry point of ``skelarm-gui`` (see `skelarm_gui.cli`)."""
    from skelarm.console import interruptible

    def command() -> int:
        from skelarm_gui.cli import main as cli_main

        return cli_main()

    return interruptible("skelarm-gui", command)
