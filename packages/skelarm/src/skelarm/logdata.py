"""A run log as a flat table: one column per channel column, for pandas, CSV and Parquet.

Column names (`table_columns`):

* a scalar channel keeps its name (``time``);
* a channel whose columns are the joint names ``q1 … qn`` (``q``, ``dq``, ``tau``,
  ``q_ref``…) gives ``<channel><i>``: ``q1``, ``dq2``, ``tau1``, ``q_ref2``;
* a channel with other column names gives ``<channel>_<column>``: ``tip_x``, ``tip_y``;
* a channel without column names gives ``<channel><i>`` (1-based), and a channel of
  per-frame shape ``(k, m)`` gives ``<channel>_<i>_<column or j>``.

`StateLog.to_pandas` returns that table as a `pandas.DataFrame` (pandas is the
``skelarm[data]`` extra); `write_table` writes it as CSV (no extra needed) or as
Parquet (pyarrow, the same extra), atomically.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from skelarm.recording import StateLog
from skelarm.saving import TABLE, FileKind, save_bytes, save_file

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["FORMATS", "MissingExtraError", "table_columns", "to_pandas", "write_table"]

FORMATS = {".csv": "CSV", ".parquet": "Parquet"}
"""The file formats `write_table` writes, by file suffix."""


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message says what to install."""


def require(module: str, extra: str, purpose: str) -> Any:
    """Import ``module`` or raise `MissingExtraError` naming the extra that provides it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(
            f"{purpose} needs {module}, which is not installed: "
            f'pip install "skelarm[{extra}]" (in a uv checkout: uv run --group dev …)'
        ) from None


def write_bytes(path: Path, payload: bytes, kind: FileKind = TABLE, *, force: bool = False) -> None:
    """Write ``payload`` to ``path`` through the kernel's one safe-save helper
    (`skelarm.saving.save_bytes`: atomic, regular files only, and an existing file is
    replaced only when it is of ``kind``, or with ``force``)."""
    save_bytes(path, payload, kind, force=force)


def _joint_names(columns: tuple[str, ...]) -> bool:
    return bool(columns) and columns == tuple(f"q{i + 1}" for i in range(len(columns)))


def _channel_columns(name: str, shape: tuple[int, ...], columns: tuple[str, ...]) -> Iterator[str]:
    if not shape:
        yield name
        return
    last = columns if len(columns) == shape[-1] else ()
    if len(shape) == 1:
        for i in range(shape[0]):
            if not last or _joint_names(last):
                yield f"{name}{i + 1}"
            else:
                yield f"{name}_{last[i]}"
        return
    for index in np.ndindex(*shape):
        *lead, j = index
        tail = last[j] if last else str(j + 1)
        yield "_".join([name, *(str(i + 1) for i in lead), tail])


def table_columns(log: StateLog) -> list[tuple[str, str, int]]:
    """``(column name, channel, flat index within the channel's frame)`` for every column.

    Raises:
        ValueError: two channels would give the same column name (the message names both).
    """
    out: list[tuple[str, str, int]] = []
    owner: dict[str, str] = {}
    for channel in log.channels:
        shape = tuple(log[channel].shape[1:])
        for flat, column in enumerate(_channel_columns(channel, shape, log.info(channel).columns)):
            if column in owner:
                raise ValueError(
                    f"channels {owner[column]!r} and {channel!r} both give the column {column!r}"
                )
            owner[column] = channel
            out.append((column, channel, flat))
    return out


def _table(log: StateLog) -> tuple[list[str], NDArray[np.float64]]:
    columns = table_columns(log)
    data = np.empty((len(log), len(columns)))
    flat = {channel: log[channel].reshape(len(log), -1) for channel in log.channels}
    for k, (_, channel, index) in enumerate(columns):
        data[:, k] = flat[channel][:, index]
    return [name for name, _, _ in columns], data


def to_pandas(log: StateLog) -> pd.DataFrame:
    """The log as a `pandas.DataFrame`: one row per frame, one float64 column per channel column.

    ``df.attrs["units"]`` maps each column to its channel's unit. Needs pandas
    (``pip install "skelarm[data]"``).
    """
    pandas = require("pandas", "data", "StateLog.to_pandas()")
    names, data = _table(log)
    frame = pandas.DataFrame(data, columns=names)
    frame.attrs["units"] = {name: log.info(channel).unit for name, channel, _ in table_columns(log)}
    return frame


def _csv_bytes(log: StateLog) -> bytes:
    names, data = _table(log)
    text = io.StringIO()
    # repr-exact floats: a CSV read back gives the logged numbers bit for bit.
    text.write(",".join(names) + "\n")
    for row in data:
        text.write(",".join(repr(float(v)) for v in row) + "\n")
    return text.getvalue().encode("utf-8")


def write_table(log: StateLog, path: str | Path) -> Path:
    """Write the log's table to ``path`` as CSV or Parquet (chosen by the suffix), atomically.

    CSV has a header row of column names and full-precision numbers. Parquet keeps
    each column as float64 and stores the units as column metadata; it needs pyarrow
    (``pip install "skelarm[data]"``).

    Raises:
        ValueError: the suffix is neither ``.csv`` nor ``.parquet``.
        MissingExtraError: Parquet without pyarrow.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(
            f"{path}: cannot tell the format from the suffix {path.suffix!r}; "
            f"use {' or '.join(FORMATS)}"
        )
    if suffix == ".csv":
        write_bytes(path, _csv_bytes(log))
        return path
    pyarrow = require("pyarrow", "data", "Parquet export")
    parquet = require("pyarrow.parquet", "data", "Parquet export")
    names, data = _table(log)
    units = {name: log.info(channel).unit for name, channel, _ in table_columns(log)}
    fields = [
        pyarrow.field(name, pyarrow.float64(), metadata={"unit": units[name]}) for name in names
    ]
    table = pyarrow.Table.from_arrays(
        [pyarrow.array(data[:, k]) for k in range(len(names))], schema=pyarrow.schema(fields)
    )
    save_file(path, lambda stream: parquet.write_table(table, stream), TABLE)
    return path
