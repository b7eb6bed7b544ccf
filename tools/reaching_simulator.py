"""Reach a target with an arm: the reaching simulator.

    uv run python tools/reaching_simulator.py examples/reach.toml                       # GUI
    uv run python tools/reaching_simulator.py examples/reach.toml --save reach.sklog.npz  # headless

Flags: --controller FILE, --task FILE, --initial FILE, --pose 20,45 (degrees),
--no-joint-limits, --duration S, --save LOG. The GUI needs skelarm-gui.
A thin wrapper over `skelarm.seedcli.run_simulator_script`.
"""

import sys

from skelarm.seedcli import run_simulator_script

if __name__ == "__main__":
    sys.exit(
        run_simulator_script(
            prog="reaching_simulator.py",
            description="Simulate a reaching scenario: open the interactive simulator, "
            "or run headless with --save LOG.",
        )
    )
