"""The console scripts' front door: ``skelarm`` answers ``--version`` at once, else runs
`skelarm.cli`; every script ends a Ctrl-C with one line and exit code 130.

``skelarm --version`` must not pay for numpy, the plugin registry (which imports every
plugin) or numba; `skelarm.cli` imports all of those, so this module stands in front of it.
A Ctrl-C can arrive anywhere — while the plugins import, while argparse runs, mid-command —
so the catch is here, around the whole command, and not only around its handler.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

__all__ = ["EXIT_INTERRUPTED", "interrupted", "interruptible", "main"]

EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention for "ended by Ctrl-C"


def interrupted(prog: str) -> int:
    """Say on stderr that ``prog`` was interrupted; returns `EXIT_INTERRUPTED`."""
    print(f"{prog}: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def interruptible(prog: str, command: Callable[[], int]) -> int:
    """``command()``'s exit code, or 130 with ``prog: interrupted`` on stderr after a Ctrl-C."""
    try:
        return command()
    except KeyboardInterrupt:
        return interrupted(prog)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``skelarm`` command (see `skelarm.cli.main`); returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["--version"]:
        # The kernel's and every installed plugin's version, from package metadata only.
        from skelarm.about import version_text

        print(version_text())
        return 0

    def command() -> int:
        from skelarm.cli import main as cli_main

        return cli_main(args)

    return interruptible("skelarm", command)
