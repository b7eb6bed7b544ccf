"""Render the documentation screenshots of every skelarm-gui window into docs/images/.

    QT_QPA_PLATFORM=offscreen uv run python plugins/skelarm-gui/scripts/make_screenshots.py

Uses the installed plugins and the scenarios in examples/; each window is advanced a
fixed number of plant steps (no timer), so the pictures are reproducible.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np
from PySide6.QtWidgets import QWidget

from skelarm import load_scenario, run_scenario, scenario_from_config
from skelarm_gui.inspector import KinematicsInspector
from skelarm_gui.player import PlayerWindow
from skelarm_gui.sandbox import DynamicsSandbox
from skelarm_gui.scene import ensure_application
from skelarm_gui.simulator import SimulatorWindow

# The pictures are all this script keeps: closing must not ask about the recordings.
SimulatorWindow.confirm_close = lambda self: "discard"  # type: ignore[method-assign]

ROOT = Path(__file__).resolve().parents[3]
IMAGES = ROOT / "docs" / "images"


def _save(window: QWidget, name: str) -> None:
    window.show()
    ensure_application().processEvents()
    path = IMAGES / name
    window.grab().save(str(path))
    print(f"wrote {path.relative_to(ROOT)}")
    window.close()


def _simulator(
    scenario: str,
    name: str,
    steps: int,
    *,
    drag: tuple[float, float] | None = None,
    link: int | None = None,
    key: int | None = None,
    show_com: bool = False,
    size: tuple[int, int] | None = None,
    zoom: float | None = None,
    help_panel: bool = False,
) -> None:
    window = SimulatorWindow(load_scenario(ROOT / scenario), autostart=False, show_com=show_com)
    window.set_running(False)
    window.set_running(True)
    ticks = steps // 8  # like the 60 Hz timer at 1x speed: 8 plant steps of 2 ms per tick
    for k in range(ticks):
        if k == ticks // 2:
            if key is not None:
                window.retarget(key)
            if drag is not None:
                sk = window.session.skeleton
                # Grab the tip (or the middle of link ``link``) and pull it by ``drag``.
                ends = [*sk.joint_positions, sk.tip]
                at = sk.tip if link is None else 0.5 * (ends[link] + ends[link + 1])
                window.session.grab(at, 0.01)
                window.session.drag(at + np.asarray(drag))
        window.advance(8)
    if size is not None:
        window.resize(*size)
    if zoom is not None:
        window.show()
        target = window.session.overlay.targets[0].pos
        window.view.zoom(zoom, window.view.screen_at(target))
    if help_panel:
        window.toggle_help()
    _save(window, name)


def main() -> int:
    """Write every screenshot."""
    ensure_application()
    IMAGES.mkdir(parents=True, exist_ok=True)
    _simulator("examples/reach.toml", "simulator_reaching.png", 700, drag=(0.25, -0.3))
    _simulator("examples/reach.toml", "simulator_link_push.png", 700, drag=(0.3, -0.2), link=0)
    _simulator("examples/reach.toml", "simulator_zoomed.png", 1200, zoom=12.0)
    _simulator("examples/multi_target.toml", "simulator_help.png", 200, help_panel=True)
    # 640x420 on target 3 after the task's end: the HUD leaves the corner the target is in.
    _simulator(
        "examples/multi_target.toml", "simulator_small_window.png", 2200, key=2, size=(640, 420)
    )
    _simulator("examples/multi_target.toml", "simulator_multi_target.png", 1200, key=1)
    _simulator("examples/ellipse.toml", "simulator_periodic_curve.png", 1500, show_com=True)
    _simulator("examples/track_recorded.toml", "simulator_trajectory_tracking.png", 800)
    robot = load_scenario(ROOT / "examples/reach_four_joint.toml")
    vertical = {**robot.config, "simulator": {"gravity": [0.0, -9.81], "friction": 0.2}}
    sandbox = DynamicsSandbox(
        scenario_from_config(vertical, source=robot.source, controlled=False), autostart=False
    )
    sandbox.set_running(True)
    for k in range(150):
        if k == 100:
            tip = sandbox.session.skeleton.tip
            sandbox.session.grab(tip, 0.01)
            sandbox.session.drag(tip + np.array([0.2, 0.15]))
        sandbox.advance(8)
    _save(sandbox, "sandbox.png")
    player = PlayerWindow(
        run_scenario(load_scenario(ROOT / "examples/multi_target.toml"), duration=2.0),
        autoplay=False,
        name="multi_target.sklog.npz",
    )
    player.seek_time(1.2)
    player.toggle_help()
    _save(player, "player_help.png")
    inspector = KinematicsInspector(load_scenario(ROOT / "examples/reach_four_joint.toml"))
    inspector.solve_ik([0.9, 0.7])
    _save(inspector, "inspector.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
