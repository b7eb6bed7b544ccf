"""Pictures of a study: a metric over a 1-D sweep (line) or a 2-D grid (heatmap), as PNG.

Needs matplotlib (``pip install skelarm-study[plot]``). Runs that did not finish
(status other than ``ok``) are left out (a gap in the line, an empty cell); repeats of
a variant are averaged. Vector values (``task.target.pos``) are categories, labelled
by their text. Axes are labelled with the column names and their units where they
are known: the kernel's keys and the final state (``simulator.dt (s)``,
``final.tip_x (m)``) and the metrics of a set that declares them
(`skelarm.specs.MetricSpec.metrics`: ``reach.final_tip_error (m)``); a plugin's gain,
or a metric of a set that declares none, is labelled by its name alone.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from skelarm.config import ConfigError
from skelarm.plugins import Registry, get_registry
from skelarm.simulate import base_channels
from skelarm_study.studyfile import Study

__all__ = ["check_plot", "check_plot_available", "plot_study", "unit_of", "varied_columns"]

_CHANNELS = base_channels(1)
UNITS = {
    r"skeleton\.base_length": "m",
    r"skeleton\.link\.\d+\.(length|com(\.\d+)?)": "m",
    r"skeleton\.link\.\d+\.mass": "kg",
    r"skeleton\.link\.\d+\.inertia": "kg·m²",
    r"initial\.q(\.\d+)?": "deg",
    r"initial\.dq(\.\d+)?": "deg/s",
    r"simulator\.dt": "s",
    r"simulator\.gravity(\.\d+)?": "m/s²",
    r"task\.duration": "s",
    r"task\.target(\.pos(\.\d+)?)?": "m",
    r"task\.target\.tolerance": "m",
    r"final\.q\d+": _CHANNELS["q"].unit,
    r"final\.dq\d+": _CHANNELS["dq"].unit,
    r"final\.tip_[xy]": _CHANNELS["tip"].unit,
}
"""The units of the kernel's config keys (as docs/scenario.md gives them; angles in a
file are degrees) and of the final-state columns (the log channels' units)."""


def check_plot_available() -> None:
    """Raise ImportError with the install hint when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'skelarm-study[plot]'") from None


def unit_of(column: str, registry: Registry | None = None) -> str:
    """The unit of a results column: a kernel key's or a final-state column's, or a
    metric's that its set declares in ``registry`` ("" when none is known, or the
    quantity has none: a ratio, a count, a boolean)."""
    for pattern, unit in UNITS.items():
        if re.fullmatch(pattern, column):
            return unit
    if registry is not None:
        group, _, name = column.partition(".")
        declared = registry.declared_metrics(group) if name else None
        if declared is not None:
            return declared.get(name, "")
    return ""


def _axis_label(column: str, registry: Registry | None = None) -> str:
    unit = unit_of(column, registry)
    return f"{column} ({unit})" if unit else column


def _listed(group: str, declared: Mapping[str, str]) -> str:
    """``final_tip_error (m), reached, …``: a set's declared metrics with their units."""
    return ", ".join(f"{group}.{n} ({u})" if u else f"{group}.{n}" for n, u in declared.items())


def _task_types(study: Study) -> set[str] | None:
    """The task types the study's runs have (None: not known before the runs are built)."""
    task = study.base.get("task")
    kinds: set[Any] = set()
    if "task.type" in study.keys:
        kinds = {values.get("task.type") for values in study.variants}
    elif isinstance(task, Mapping):
        kinds = {task.get("type")}
    if not kinds or not all(isinstance(kind, str) for kind in kinds):
        return None
    return {str(kind) for kind in kinds}


def check_plot(study: Study, metric: str, registry: Registry) -> None:
    """Refuse, before a study runs, a ``--plot`` it cannot draw: a study that is not a
    1-D sweep or a 2-D grid, or a column that is no key path, final state or metric:
    no metric set's, a set that applies to none of the study's task types, or a name
    the set does not declare (a set that declares none: its names are known only once
    the runs computed them)."""
    count = len(study.keys)
    if count not in (1, 2):
        raise ConfigError(
            f"--plot {metric}: a plot shows a 1-D sweep or a 2-D grid; "
            f"this study varies {count} key(s)",
            study.source,
        )
    group, _, name = metric.partition(".")
    if metric in study.keys or re.fullmatch(r"final\.(q\d+|dq\d+|tip_[xy])", metric):
        return
    spec = registry.metrics.get(group) if name else None
    if spec is None:
        sets = ", ".join(f"{s}.…" for s in sorted(registry.metrics))
        guess = _guess(group, list(registry.metrics))
        if not name:  # a metric's name without its set: the sets that declare it
            owners = [
                f"{s}.{metric}"
                for s in sorted(registry.metrics)
                if metric in (registry.declared_metrics(s) or {})
            ]
            guess = f" (did you mean {' or '.join(owners)}?)" if owners else ""
        raise ConfigError(
            f"--plot {metric}: no such column{guess}; a metric column is named SET.METRIC "
            f"as `skelarm run` prints it (the metric sets: {sets}), or final.q1, "
            "final.tip_x, …",
            study.source,
        )
    kinds = _task_types(study)
    if spec.task_types is not None and kinds is not None and not kinds & set(spec.task_types):
        raise ConfigError(
            f"--plot {metric}: the metric set {group!r} is computed for task types "
            f"{', '.join(spec.task_types)}, and this study's runs are "
            f"{', '.join(sorted(kinds))}",
            study.source,
        )
    declared = registry.declared_metrics(group)
    if declared is not None and name not in declared:
        raise ConfigError(
            f"--plot {metric}: the metric set {group!r} has no metric {name!r}"
            f"{_guess(name, list(declared), group + '.')}; its metrics: "
            f"{_listed(group, declared)}",
            study.source,
        )


def _guess(word: str, names: Sequence[str], prefix: str = "") -> str:
    """`` (did you mean reach?)``, or nothing when no name is close."""
    close = difflib.get_close_matches(word, names, n=1)
    return f" (did you mean {prefix}{close[0]}?)" if close else ""


def _cell_format(values: np.ndarray) -> str:
    """The format spec of a heatmap's cell labels: the fewest significant digits (3 to
    8) that tell its distinct values apart, and one notation for every cell: ``g``, or
    ``e`` when any value would print with an exponent (``8.30e-05`` beside ``1.37e-04``,
    not ``8.3e-05`` beside ``0.000137``)."""
    finite = np.unique(values[np.isfinite(values)])
    digits = 8
    for tried in range(3, 9):
        if len({f"{v:.{tried}g}" for v in finite}) == len(finite):
            digits = tried
            break
    if any("e" in f"{v:.{digits}g}" for v in finite):
        return f".{digits - 1}e"
    return f".{digits}g"


def varied_columns(table: pd.DataFrame, study: Study | None = None) -> list[str]:
    """The key path columns of ``table`` (those between ``run`` and ``status``)."""
    if study is not None:
        return list(study.keys)
    columns = list(table.columns)
    return [c for c in columns[1 : columns.index("status")] if c != "repeat"]


def _label(value: Any) -> str:
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(f"{float(v):g}" for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _levels(values: Sequence[Any]) -> list[str]:
    seen: dict[str, None] = {}
    for value in values:
        seen.setdefault(_label(value), None)
    return list(seen)


def plot_study(
    table: pd.DataFrame,
    metric: str,
    path: str | Path,
    *,
    study: Study | None = None,
    registry: Registry | None = None,
) -> Path:
    """Draw ``metric`` over the study's varied values to the PNG ``path``; returns it.

    ``registry`` gives the metrics' declared units (default: the installed plugins')."""
    check_plot_available()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if metric not in table.columns:
        names = [c for c in table.columns if c not in ("run", "status", "repeat")]
        raise ValueError(f"no column {metric!r} in the results (columns: {', '.join(names)})")
    keys = varied_columns(table, study)
    if len(keys) not in (1, 2):
        raise ValueError(
            f"a plot shows a 1-D sweep or a 2-D grid; this study varies {len(keys)} key(s)"
        )
    registry = registry if registry is not None else get_registry()
    table = table.reset_index(drop=True)  # a filtered table: rows by position, not label
    frame = pd.DataFrame({k: [_label(v) for v in table[k]] for k in keys})
    ok = table["status"] == "ok"
    frame["value"] = pd.to_numeric(table[metric].where(ok), errors="coerce").astype(float)
    means = frame.groupby(keys, sort=False)["value"].mean()
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=100)
    if len(keys) == 1:
        levels = _levels(list(table[keys[0]]))
        numeric = all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in table[keys[0]]
        )
        x: Any = [float(v) for v in levels] if numeric else np.arange(len(levels))
        y = [means.get(level, np.nan) for level in levels]
        ax.plot(x, y, marker="o")
        if not numeric:
            ax.set_xticks(x, levels, rotation=30, ha="right")
        ax.set_xlabel(_axis_label(keys[0]))
        ax.set_ylabel(_axis_label(metric, registry))
        ax.grid(True, alpha=0.3)
    else:
        rows, cols = _levels(list(table[keys[0]])), _levels(list(table[keys[1]]))
        grid = np.full((len(rows), len(cols)), np.nan)
        for key, value in means.items():
            a, b = cast(tuple[str, str], key)  # a two-level group key
            grid[rows.index(a), cols.index(b)] = value
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(cols)), cols, rotation=30, ha="right")
        ax.set_yticks(range(len(rows)), rows)
        ax.set_xlabel(_axis_label(keys[1]))
        ax.set_ylabel(_axis_label(keys[0]))
        fig.colorbar(image, ax=ax, label=_axis_label(metric, registry))
        if grid.size <= 100:
            finite = grid[np.isfinite(grid)]
            middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            spec = _cell_format(grid)
            for i in range(len(rows)):
                for j in range(len(cols)):
                    if np.isfinite(grid[i, j]):
                        colour = "black" if grid[i, j] > middle else "white"
                        text = format(grid[i, j], spec)
                        ax.text(j, i, text, ha="center", va="center", color=colour)
    title = study.source if study is not None else table.attrs.get("study", "study")
    ax.set_title(f"{metric}\n{Path(str(title)).name}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
