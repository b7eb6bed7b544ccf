"""Pictures of a study: a metric over a 1-D sweep (line) or a 2-D grid (heatmap), as PNG.

Needs matplotlib (``pip install skelarm-study[plot]``). Runs that did not finish
(status other than ``ok``) are left out (a gap in the line, an empty cell); repeats of
a variant are averaged. Vector values (``task.target.pos``) are categories, labelled
by their text.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from skelarm_study.studyfile import Study

__all__ = ["check_plot_available", "plot_study", "varied_columns"]


def check_plot_available() -> None:
    """Raise ImportError with the install hint when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'skelarm-study[plot]'") from None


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
    table: pd.DataFrame, metric: str, path: str | Path, *, study: Study | None = None
) -> Path:
    """Draw ``metric`` over the study's varied values to the PNG ``path``; returns it."""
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
        ax.set_xlabel(keys[0])
        ax.set_ylabel(metric)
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
        ax.set_xlabel(keys[1])
        ax.set_ylabel(keys[0])
        fig.colorbar(image, ax=ax, label=metric)
        if grid.size <= 100:
            finite = grid[np.isfinite(grid)]
            middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(len(rows)):
                for j in range(len(cols)):
                    if np.isfinite(grid[i, j]):
                        colour = "black" if grid[i, j] > middle else "white"
                        ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", color=colour)
    title = study.source if study is not None else table.attrs.get("study", "study")
    ax.set_title(f"{metric}\n{Path(str(title)).name}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
