"""Reach one of several targets: the multi-target simulator (switch targets live in the GUI).

    uv run python tools/multi_target_simulator.py examples/multi_target.toml                    # GUI
    uv run python tools/multi_target_simulator.py examples/multi_target.toml --active 2 --save mt.sklog.npz

Flags: --controller FILE, --task FILE, --initial FILE, --pose 20,45 (degrees),
--no-joint-limits, --duration S, --active I (target index), --save LOG.
A thin wrapper over `skelarm.seedcli.run_simulator_script`.
"""

import sys

from skelarm.seedcli import run_simulator_script

if __name__ == "__main__":
    sys.exit(
        run_simulator_script(
            prog="multi_target_simulator.py",
            description="Simulate a multi-target reaching scenario: open the interactive "
            "simulator, or run headless with --save LOG.",
            active=True,
            example="examples/multi_target.toml",
        )
    )
