"""Replay a run log, or export it as a video headless: the log player.

    uv run python tools/player.py run.sklog.npz                          # window
    uv run python tools/player.py run.sklog.npz --speed 0.5 --show-com
    uv run python tools/player.py run.sklog.npz --export out.mp4 --fps 30  # no window
    uv run python tools/player.py run.sklog.npz --export out.gif --fps 15 --size 480x384

Keys: Space play/pause, ←/→ one frame, Home/End. Needs skelarm-gui.
A thin wrapper over `skelarm_gui.player.main` (same as ``skelarm-gui play``).
"""

import sys

if __name__ == "__main__":
    try:
        from skelarm_gui.player import main
    except ImportError as exc:
        print(f"player.py needs skelarm-gui (PySide6, imageio): {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(prog="player.py"))
