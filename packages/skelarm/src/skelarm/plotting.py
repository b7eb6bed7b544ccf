"""A one-figure summary of a run log: the tip path with the task overlay, and channels over time.

Left: the tip's path in the plane, the arm at the first and the last frame, and the
task overlay of the log's embedded config (`skelarm.overlays.log_overlay`): each
target as a ring of its tolerance radius (inactive candidates dashed), the planned
path or the curve to trace. Right: one panel per chosen channel against time, one line
per channel column, with the channel's unit.

Needs matplotlib (``pip install "skelarm[plot]"``); it draws on the non-interactive
Agg canvas, so no display is needed.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skelarm.logdata import require, table_columns, write_bytes
from skelarm.overlays import log_overlay
from skelarm.plugins import Registry
from skelarm.recording import StateLog
from skelarm.saving import FIGURE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["DEFAULT_CHANNELS", "FIGURE_FORMATS", "plot_log", "save_plot"]

DEFAULT_CHANNELS = ("q", "dq", "tau")
"""The channels plotted when none are chosen (those the log has)."""

FIGURE_FORMATS = (".png", ".svg", ".pdf")
"""The figure files `save_plot` writes, by suffix."""


def _choose(log: StateLog, channels: Sequence[str] | None) -> list[str]:
    if channels is None:
        return [name for name in DEFAULT_CHANNELS if name in log]
    unknown = [name for name in channels if name not in log or name == "time"]
    if unknown:
        available = ", ".join(name for name in log.channels if name != "time")
        raise ValueError(
            f"cannot plot {', '.join(map(repr, unknown))}: "
            f"not a channel of the log (available: {available})"
        )
    return list(channels)


def plot_log(
    log: StateLog,
    channels: Sequence[str] | None = None,
    *,
    title: str | None = None,
    registry: Registry | None = None,
) -> Figure:
    """Draw ``log`` as one figure (see the module docstring) and return it.

    Args:
        log: a run log with ``time`` (and ``tip`` for the path panel; ``q`` and the
            embedded geometry add the arm).
        channels: channel names for the time panels (default `DEFAULT_CHANNELS`).
        title: the figure title (default: the task type and the controller).
        registry: where the task type's overlay is looked up (default: installed plugins).

    Raises:
        ValueError: a chosen channel is not in the log, or the log has no ``time``.
        MissingExtraError: matplotlib is not installed.
    """
    require("matplotlib", "plot", "plotting a log")
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    if "time" not in log:
        raise ValueError("the log has no 'time' channel to plot against")
    chosen = _choose(log, channels)
    path_panel = "tip" in log
    rows = max(1, len(chosen))
    figure = Figure(
        figsize=(12.0 if path_panel else 8.0, max(4.5, 2.2 * rows)), layout="constrained"
    )
    grid = figure.add_gridspec(
        rows, 2 if path_panel else 1, width_ratios=[1, 1.3] if path_panel else None
    )

    if path_panel:
        # The path on top; below it a zoom on the active target and the legend.
        left = grid[:, 0].subgridspec(2, 2, height_ratios=[3.0, 1.3])
        _draw_path(
            figure.add_subplot(left[0, :]),
            (figure.add_subplot(left[1, 0]), figure.add_subplot(left[1, 1])),
            log,
            registry,
            Circle,
        )
    column_names: dict[str, list[tuple[str, int]]] = {}
    for name, channel, flat in table_columns(log):
        column_names.setdefault(channel, []).append((name, flat))
    time = log.time
    first = None
    for row, channel in enumerate(chosen):
        ax = figure.add_subplot(grid[row, -1], sharex=first)
        first = first or ax
        values = log[channel].reshape(len(log), -1)
        for name, flat in column_names[channel]:
            ax.plot(time, values[:, flat], label=name, linewidth=1.2)
        info = log.info(channel)
        label = info.label or channel
        ax.set_ylabel(f"{label} ({info.unit})" if info.unit else label)
        ax.grid(True, alpha=0.3)
        if len(column_names[channel]) > 1:
            ax.legend(loc="upper right", fontsize="small", ncols=min(4, len(column_names[channel])))
        if row < len(chosen) - 1:
            ax.tick_params(labelbottom=False)
    if first is not None:
        figure.axes[-1].set_xlabel("time (s)")
    figure.suptitle(title if title is not None else _default_title(log))
    return figure


def _draw_path(
    ax: Any, below: tuple[Any, Any], log: StateLog, registry: Registry | None, circle: Any
) -> None:
    zoom_ax, legend_ax = below
    tip = log["tip"]
    skeleton = None
    if log.geometry is not None and "q" in log:
        skeleton = log.skeleton(0)
        ax.plot(*skeleton.points.T, "o-", color="0.75", linewidth=2, label="arm at start")
        ax.plot(
            *log.skeleton(len(log) - 1).points.T,
            "o-",
            color="0.35",
            linewidth=2,
            label="arm at end",
        )
    if skeleton is not None:
        _, overlay, note = log_overlay(log, skeleton, registry)
        for path in overlay.paths:
            points = np.vstack([path.points, path.points[:1]]) if path.closed else path.points
            style = {"dashed": "--", "dotted": ":", "solid": "-"}.get(path.style, "--")
            ax.plot(
                points[:, 0],
                points[:, 1],
                style,
                color=path.color,
                linewidth=1,
                label=path.label,
                zorder=2,
            )
        several = len(overlay.targets) > 1
        for target in overlay.targets:
            _draw_target(ax, target, circle, several)
        if note:
            ax.text(0.02, 0.02, note, transform=ax.transAxes, fontsize="small", color="0.4")
        active = [t for t in overlay.targets if t.active and t.tolerance]
        if active:
            _zoom_on_target(ax, zoom_ax, tip, active[0], circle)
        else:
            zoom_ax.set_axis_off()
    else:
        zoom_ax.set_axis_off()
    ax.plot(tip[:, 0], tip[:, 1], color="tab:blue", linewidth=1.5, label="tip path", zorder=1.5)
    ax.plot(*tip[0], "o", color="tab:blue", markersize=4)
    ax.plot(*tip[-1], "s", color="tab:blue", markersize=4)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="tip path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    legend_ax.set_axis_off()
    handles, labels = ax.get_legend_handles_labels()
    legend_ax.legend(handles, labels, loc="center left", fontsize="small", frameon=False)


def _draw_target(ax: Any, target: Any, circle: Any, several: bool) -> None:
    style = "-" if target.active else "--"
    if target.tolerance:
        ring = circle(target.pos, target.tolerance, fill=False, color=target.color, linestyle=style)
        ax.add_patch(ring)
    label = target.label or "target"
    if several and target.active:
        label += " (active)"
    ax.plot(*target.pos, "+", color=target.color, markersize=12, label=label)


def _zoom_on_target(ax: Any, inset: Any, tip: Any, target: Any, circle: Any) -> None:
    """A close-up of the active target: its tolerance ring is too small to read at arm scale."""
    half = 3.0 * float(target.tolerance)
    cx, cy = target.pos
    inset.add_patch(circle(target.pos, target.tolerance, fill=False, color=target.color))
    inset.plot(*target.pos, "+", color=target.color, markersize=10)
    inset.plot(tip[:, 0], tip[:, 1], color="tab:blue", linewidth=1.2)
    inset.plot(*tip[-1], "s", color="tab:blue", markersize=4)
    inset.set(xlim=(cx - half, cx + half), ylim=(cy - half, cy + half), aspect="equal")
    inset.tick_params(labelsize="x-small")
    inset.grid(True, alpha=0.3)
    inset.set_title(f"±{half:g} m around {target.label or 'the target'}", fontsize="small")
    ax.indicate_inset_zoom(inset, edgecolor="0.5")


def _default_title(log: StateLog) -> str:
    config = log.extra.get("source_config", {})
    task = config.get("task", {}).get("type") if isinstance(config, dict) else None
    controller = config.get("controller", {}).get("type") if isinstance(config, dict) else None
    parts = [f"task {task}" if task else None, f"controller {controller}" if controller else None]
    duration = float(log.time[-1] - log.time[0]) if len(log) else 0.0
    return ", ".join(p for p in parts if p) + f" ({len(log)} frames, {duration:g} s)"


def save_plot(figure: Figure, path: str | Path, *, dpi: int = 120) -> Path:
    """Write ``figure`` to ``path`` (PNG, SVG or PDF by suffix), atomically.

    Raises:
        ValueError: another suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FIGURE_FORMATS:
        raise ValueError(
            f"{path}: cannot tell the figure format from the suffix {path.suffix!r}; "
            f"use {', '.join(FIGURE_FORMATS)}"
        )
    buffer = io.BytesIO()
    figure.savefig(buffer, format=suffix[1:], dpi=dpi)
    write_bytes(path, buffer.getvalue(), FIGURE)  # replaces only a figure
    return path
