"""skelarm_gui: PySide6 windows for skelarm — scenario simulators, dynamics sandbox,
kinematics inspector (and the log player / teach recorder modules).

    skelarm-gui examples/reach.toml           # the simulator that fits the task
    skelarm-gui inspect robot.toml            # kinematics inspector
    skelarm-gui sandbox robot.toml            # dynamics sandbox
    skelarm-gui play run.sklog.npz            # log player

From Python: ``skelarm_gui.launch("examples/reach.toml", show_com=True, speed=0.5)``.

Shared rendering for every window and for offscreen export: `skelarm_gui.scene`
(`Scene`, `ViewBox`, `paint_scene`, `render_scene`) and `skelarm_gui.plots`
(`ChannelPlot`). Importing this package does not import Qt; its submodules do.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from skelarm import Scenario

__all__ = ["launch"]


def launch(
    scenario_or_path: Scenario | str | Path,
    *,
    show_com: bool = False,
    speed: float = 1.0,
    **overrides: Any,
) -> int:
    """Open the window that fits the scenario and run the Qt event loop; returns the exit code.

    ``overrides``: ``task``, ``controller``, ``initial`` (files or tables), ``pose``
    (degrees), ``enforce_limits``, ``registry``, ``record``, ``kind``
    (see `skelarm_gui.app.launch`).
    """
    from skelarm_gui.app import launch as _launch

    return _launch(scenario_or_path, show_com=show_com, speed=speed, **overrides)
