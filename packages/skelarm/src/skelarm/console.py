"""The ``skelarm`` console script: answers ``--version`` at once, else runs `skelarm.cli`.

``skelarm --version`` must not pay for numpy, the plugin registry (which imports every
plugin) or numba; `skelarm.cli` imports all of those, so this module stands in front of it.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``skelarm`` command (see `skelarm.cli.main`); returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["--version"]:
        # The kernel's and every installed plugin's version, from package metadata only.
        from skelarm.about import version_text

        print(version_text())
        return 0
    from skelarm.cli import main as cli_main

    return cli_main(args)
