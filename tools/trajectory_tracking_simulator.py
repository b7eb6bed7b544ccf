"""Follow a recorded trajectory (tip path or joint angles): the trajectory-tracking simulator.

    uv run python tools/trajectory_tracking_simulator.py examples/track_recorded.toml                       # GUI
    uv run python tools/trajectory_tracking_simulator.py examples/track_recorded.toml --save track.sklog.npz  # headless
    uv run python tools/trajectory_tracking_simulator.py examples/track_recorded_joints.toml --save joints.sklog.npz

Flags: --controller FILE, --task FILE, --initial FILE, --pose 20,45 (degrees),
--no-joint-limits, --duration S, --save LOG. The GUI needs skelarm-gui.
A thin wrapper over `skelarm.seedcli.run_simulator_script`.
"""

import sys

from skelarm.seedcli import run_simulator_script

if __name__ == "__main__":
    sys.exit(
        run_simulator_script(
            prog="trajectory_tracking_simulator.py",
            example="examples/track_recorded.toml",
            description="Simulate a trajectory-tracking scenario (follow a recorded run): "
            "open the interactive simulator, or run headless with --save LOG.",
        )
    )
