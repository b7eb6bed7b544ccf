"""Record a trajectory by dragging the arm's tip: the teach recorder.

    uv run python tools/trajectory_recorder.py robot.toml                  # --mode ik
    uv run python tools/trajectory_recorder.py robot.toml --mode dynamics --output teach.sklog.npz
    uv run python tools/trajectory_recorder.py robot.toml --sample-rate 50 --duration 10

Record, drag the tip with the left button, Stop, Save. The saved log is a `file` for
the trajectory_tracking / joint_trajectory_tracking tasks. Needs skelarm-gui.
A thin wrapper over `skelarm_gui.recorder.main`.
"""

import sys

if __name__ == "__main__":
    try:
        from skelarm_gui.recorder import main
    except ImportError as exc:
        print(f"trajectory_recorder.py needs skelarm-gui (PySide6): {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(prog="trajectory_recorder.py"))
