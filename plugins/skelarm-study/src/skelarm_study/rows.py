"""One result row per run: varied values, status, the plugins' metrics, the final state.

Columns (in this order in the table):

* ``run`` — the run's number (0-based; the repeats of a variant are adjacent);
* one column per varied key path, named by it (``controller.kp``), holding the value
  (a list for a vector value such as ``task.target.pos``);
* ``repeat`` — only when the study has ``repeats > 1``;
* ``status`` — ``ok``, ``diverged at t = … s`` or ``error: …``;
* every metric the run's metric plugins compute, named as ``skelarm run`` prints them
  (``reach.final_tip_error``); empty for a run that did not finish;
* ``final.q1`` … ``final.qn``, ``final.dq1`` … ``final.dqn``, ``final.tip_x``,
  ``final.tip_y`` — the last recorded frame (for a diverged run, the last finite one).

Rows are plain Python values (floats, ints, bools, strings, lists, None), so a row
survives JSON, pickle and Parquet unchanged and a table gathered from a cluster is
the table a local run gives.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skelarm.recording import StateLog

__all__ = [
    "OK",
    "final_columns",
    "final_columns_of",
    "final_state",
    "make_row",
    "plain",
    "status_diverged",
    "status_error",
]

OK = "ok"


def status_diverged(time: float) -> str:
    """The status of a run that diverged at ``time`` (s)."""
    return f"diverged at t = {time:.6g} s"


def status_error(exc: BaseException) -> str:
    """The status of a run that failed with ``exc``."""
    return f"error: {type(exc).__name__}: {exc}"


_PLAIN = frozenset({float, int, bool, str, type(None)})


def plain(value: Any) -> Any:
    """Numbers and arrays as plain Python floats, ints, bools and lists."""
    if type(value) in _PLAIN:  # what the batched metrics give (a study's rows hold ~20 a run)
        return value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def final_state(log: StateLog) -> dict[str, float]:
    """``final.q1``…, ``final.dq1``…, ``final.tip_x``, ``final.tip_y`` of the last frame."""
    if len(log) == 0:
        return {}
    return final_columns(log["q"][-1], log["dq"][-1], log["tip"][-1])


def final_columns(q: ArrayLike, dq: ArrayLike, tip: ArrayLike) -> dict[str, float]:
    """The final-state columns of a last frame (q, q̇, tip)."""
    values = [
        *np.asarray(q, dtype=np.float64).reshape(-1).tolist(),
        *np.asarray(dq, dtype=np.float64).reshape(-1).tolist(),
        *np.asarray(tip, dtype=np.float64).reshape(2).tolist(),
    ]
    return dict(zip(_final_names(np.size(q), np.size(dq)), values, strict=True))


def final_columns_of(q: np.ndarray, dq: np.ndarray, tip: np.ndarray) -> list[dict[str, float]]:
    """`final_columns` of many last frames at once: row ``i`` of ``q``, ``dq`` (m, n)
    and ``tip`` (m, 2) is frame ``i`` (the same floats, one conversion per array)."""
    names = _final_names(q.shape[1], dq.shape[1])
    rows = zip(q.tolist(), dq.tolist(), tip.tolist(), strict=True)
    return [dict(zip(names, [*a, *b, *c], strict=True)) for a, b, c in rows]


@functools.cache
def _final_names(joints: int, rates: int) -> tuple[str, ...]:
    # Made once per joint count: a study makes a row per run.
    return (
        *(f"final.q{i + 1}" for i in range(joints)),
        *(f"final.dq{i + 1}" for i in range(rates)),
        "final.tip_x",
        "final.tip_y",
    )


def make_row(
    run: int,
    values: Mapping[str, Any],
    repeat: int | None,
    status: str,
    metrics: Mapping[str, Mapping[str, Any]] | str | None,
    final: Mapping[str, float],
) -> dict[str, Any]:
    """The row of one run: ``metrics`` are its metric sets ({set: {name: value}}, only
    for a finished run), or the status of a failed metric plugin; ``final`` its
    final-state columns (`final_columns`, empty without a frame)."""
    row: dict[str, Any] = {"run": run, **{k: plain(v) for k, v in values.items()}}
    if repeat is not None:
        row["repeat"] = repeat
    row["status"] = status
    if isinstance(metrics, str):
        row["status"] = metrics
    elif metrics is not None:
        for group, named in metrics.items():
            for name, value in named.items():
                row[f"{group}.{name}"] = value
    row.update(final)
    return row


def column_order(study_keys: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """run, key paths, repeat, status, metrics (first-seen order), final state."""
    # The rows' distinct key layouts, in first-seen order (a study's rows have a few:
    # finished, diverged, failed): the names are met in the same order as over every
    # row, at a fraction of the lookups.
    layouts = dict.fromkeys(tuple(row) for row in rows)
    head = ["run", *study_keys]
    if any("repeat" in layout for layout in layouts):
        head.append("repeat")
    head.append("status")
    seen: dict[str, None] = {}
    finals: dict[str, None] = {}
    for layout in layouts:
        for name in layout:
            if name in head:
                continue
            (finals if name.startswith("final.") else seen).setdefault(name, None)
    return [*head, *seen, *sorted(finals, key=_final_key)]


def _final_key(name: str) -> tuple[int, int, str]:
    tail = name.removeprefix("final.")
    for rank, prefix in enumerate(("q", "dq")):
        number = tail.removeprefix(prefix)
        if number != tail and number.isdigit():
            return (rank, int(number), "")
    return (2, 0, tail)


def is_missing(value: Any) -> bool:
    """None or NaN (an empty cell)."""
    return value is None or (isinstance(value, float) and math.isnan(value))
