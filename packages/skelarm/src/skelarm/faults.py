"""Faults of plugin code: `PluginError` names the plugin whose code raised.

The kernel calls plugin code (task hooks, reference builders, curves, controller
builders, commands). A `ConfigError` from it is the user's input being wrong; any other
exception is a fault of the plugin, reported by `PluginError` with the module that
raised (the innermost frame outside the kernel), so the user knows whom to ask.
"""

from __future__ import annotations

import traceback
from pathlib import Path

__all__ = ["PluginError", "culprit"]

_KERNEL_DIR = Path(__file__).resolve().parent


class PluginError(RuntimeError):
    """Plugin code raised something other than a `ConfigError`.

    Attributes:
        plugin: the module whose code raised (``skelarm_ctrl_mpc.solver``), or "unknown".
        doing: what the kernel had asked it to do ("loading the scenario").
    """

    def __init__(self, doing: str, exc: BaseException, *, source: str | None = None):
        self.plugin = culprit(exc)
        self.doing = doing
        where = f"{source}: " if source else ""
        super().__init__(
            f"{where}plugin code failed while {doing}: {type(exc).__name__}: {exc} "
            f"(raised in {self.plugin}; this is a bug in that plugin, not in your input)"
        )


def culprit(exc: BaseException) -> str:
    """The module of the innermost traceback frame outside the skelarm kernel."""
    name = "unknown"
    for frame in traceback.extract_tb(exc.__traceback__):
        path = Path(frame.filename).resolve()
        if _KERNEL_DIR in path.parents:
            continue
        name = _module_name(path)
    return name


def _module_name(path: Path) -> str:
    # Walk up while the folder is a package, so the name reads skelarm_x.module.
    parts = [path.stem]
    folder = path.parent
    while (folder / "__init__.py").exists():
        parts.insert(0, folder.name)
        folder = folder.parent
    return ".".join(parts)
