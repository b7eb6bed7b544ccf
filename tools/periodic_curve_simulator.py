"""Trace a closed curve with the arm's tip: the periodic-curve simulator.

    uv run python tools/periodic_curve_simulator.py examples/ellipse.toml                         # GUI
    uv run python tools/periodic_curve_simulator.py examples/ellipse.toml --save ellipse.sklog.npz  # headless

Flags: --controller FILE, --task FILE, --initial FILE, --pose 20,45 (degrees),
--no-joint-limits, --duration S, --save LOG. The GUI needs skelarm-gui.
A thin wrapper over `skelarm.seedcli.run_simulator_script`.
"""

import sys

from skelarm.seedcli import run_simulator_script

if __name__ == "__main__":
    sys.exit(
        run_simulator_script(
            prog="periodic_curve_simulator.py",
            example="examples/ellipse.toml",
            description="Simulate a periodic-curve scenario (the tip traces a closed curve): "
            "open the interactive simulator, or run headless with --save LOG.",
        )
    )
