"""Where a study's results go: atomic chunk files while it runs, one table at the end.

While a study with an output file ``results.parquet`` runs, every finished chunk of
rows is written to ``results.parquet.parts/`` as its own file, atomically (written
to a temporary name, flushed to disk, renamed), so a study killed at any moment
leaves only whole chunks behind. ``--resume`` reads them back and runs only what is
missing; when every run is done the table is written (atomically too) and the parts
folder removed. A ``manifest.json`` in the folder holds the study's fingerprint, so
parts of another study are never mixed in.

A chunk file (``part-RUN-ID.rows``) holds its rows by column: a column whose values
are all floats (or all ints, or all lists of as many floats) as the raw float64
(int64) values, any other as JSON. The rows read back are the rows written, value
for value and key order included (floats bit for bit, NaN too), at a fraction of
the cost of writing each float's digits: a chunk is written on the study's own
thread between its runs. The file ends with the SHA-256 of everything before it, so a
chunk damaged after it was written (a flipped bit in a raw value, which would still
parse) is refused, as is one cut short or holding runs the study does not have.
Chunks of earlier versions (``part-*.json``, and ``.rows`` without the digest) are
read as well; a chunk file that is none of these is refused, by name.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
import struct
import tempfile
import uuid
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd

from skelarm.config import ConfigError
from skelarm_study.rows import column_order
from skelarm_study.studyfile import Study

__all__ = [
    "FORMATS",
    "ResultStore",
    "decode_rows",
    "encode_rows",
    "read_table",
    "rows_to_table",
    "write_bytes",
    "write_table",
]

FORMATS = (".parquet", ".csv")


def rows_to_table(study: Study, rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The results table: one row per run, sorted by run, columns as in `skelarm_study.rows`."""
    ordered = sorted(rows, key=lambda row: row["run"])
    columns = column_order(study.keys, ordered)
    table = pd.DataFrame.from_records(ordered, columns=columns)
    table.attrs["study"] = study.source
    return table


def _atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (a temporary file, flushed, then renamed)."""
    path = Path(path)
    _atomic_write(path, lambda handle: handle.write(data))
    return path


def write_table(table: pd.DataFrame, path: str | Path) -> Path:
    """Write ``table`` as Parquet or CSV (by the suffix), atomically."""
    path = Path(path)
    if path.suffix == ".parquet":
        _atomic_write(path, lambda handle: table.to_parquet(handle, index=False))
    elif path.suffix == ".csv":
        text = _json_cells(table).to_csv(index=False)
        _atomic_write(path, lambda handle: handle.write(text.encode()))
    else:
        raise ValueError(f"{path}: results are written as {' or '.join(FORMATS)}")
    return path


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a results table written by `write_table`: the table it was, a vector value
    (``task.target.pos``) a list again and a table a dict (CSV holds them as JSON
    text, Parquet as arrays and structs)."""
    path = Path(path)
    if path.suffix == ".parquet":
        table = pd.read_parquet(path)
        for name in _other_columns(table):
            column = table[name]
            if any(isinstance(v, np.ndarray | dict) for v in column):
                table[name] = [_listed(v) for v in column]
        return table
    table = pd.read_csv(path)
    for name in _other_columns(table):
        texts = [v for v in table[name] if isinstance(v, str)]
        if not texts or len(texts) != table[name].notna().sum():
            continue
        if all(v[:1] + v[-1:] in ("[]", "{}") for v in texts):
            try:
                table[name] = [json.loads(v) if isinstance(v, str) else v for v in table[name]]
            except ValueError:
                continue  # text that only looks like a list
    return table


def _other_columns(table: pd.DataFrame) -> list[str]:
    """The columns that are neither numbers, bools nor times (text, lists, mixed)."""
    return [name for name in table.columns if table[name].dtype.kind not in "biufcmM"]


def _listed(value: Any) -> Any:
    """A Parquet cell as the plain value it was written from (arrays as lists, inside
    tables too: a varied ``skeleton.link``)."""
    if isinstance(value, np.ndarray | list):
        return [_listed(v) for v in value]
    if isinstance(value, dict):
        return {k: _listed(v) for k, v in value.items()}
    return value


def _json_cells(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with its list and table cells as JSON text (what `read_table` reads
    back), not Python's repr (``{'length': 1.0}``, which no CSV reader parses)."""
    out = table.copy()
    for name in _other_columns(table):
        if any(isinstance(v, list | dict) for v in table[name]):
            out[name] = [
                json.dumps(v, allow_nan=True) if isinstance(v, list | dict) else v
                for v in table[name]
            ]
    return out


class ResultStore:
    """The chunk files of one study's output (see the module docstring).

    ``background=True`` (what `run_study` asks): `add` encodes a chunk and leaves
    writing it (the write, the flush to disk, the rename) to a thread of the store's
    own, in order, so that the study's thread goes on with the next chunk meanwhile
    (a flush to disk is milliseconds of waiting: 3-10 ms measured on a VM's disk, a
    chunk every 256 runs). `wait` (which `finish` calls first) waits for them all and
    raises the first write that failed; an `add` after a failed write raises it too.
    Each chunk is still written atomically: a study killed at any moment leaves only
    whole chunks (only the ones still being written are lost, and run again by
    ``--resume``).
    """

    def __init__(self, study: Study, output: str | Path, *, background: bool = False) -> None:
        self.study = study
        self.output = Path(output)
        if self.output.suffix not in FORMATS:
            raise ConfigError(
                f"-o {self.output}: results are written as {' or '.join(FORMATS)} "
                "(by the file name's suffix)"
            )
        self.parts = self.output.with_name(self.output.name + ".parts")
        self.background = background
        self._writer: ThreadPoolExecutor | None = None
        self._writes: list[Future[None]] = []

    @property
    def interrupted(self) -> bool:
        """Whether parts of an unfinished run of a study are on disk."""
        return self.parts.is_dir()

    def start(self, *, resume: bool) -> dict[int, dict[str, Any]]:
        """Prepare the parts folder; with ``resume``, the rows already finished (by run)."""
        if self.interrupted and not resume:
            raise ConfigError(
                f"{self.parts} holds the results of an interrupted study: pass --resume to "
                "finish it, or delete that folder to start again",
                self.study.source,
            )
        if not self.interrupted:
            self.parts.mkdir(parents=True)
            manifest = {"study": self.study.source, "fingerprint": self.study.fingerprint}
            text = json.dumps(manifest, indent=2).encode()
            _atomic_write(self.parts / "manifest.json", lambda handle: handle.write(text))
            return {}
        return self._finished_rows()

    def _finished_rows(self) -> dict[int, dict[str, Any]]:
        manifest_path = self.parts / "manifest.json"
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, ValueError):
            manifest = {}
        if manifest.get("fingerprint") != self.study.fingerprint:
            raise ConfigError(
                f"{self.parts} holds results of a different study (or a changed one): "
                "delete it to start again",
                self.study.source,
            )
        rows: dict[int, dict[str, Any]] = {}
        for part in sorted(self.parts.glob("part-*")):
            if part.suffix not in (".json", CHUNK_SUFFIX):
                continue  # not a chunk (a temporary file is named ".part-…")
            for run, row in _chunk_rows(part):
                if not 0 <= run < len(self.study):
                    raise _unreadable(part, ValueError(f"it holds run {run}, not in this study"))
                rows.setdefault(run, row)
        return rows

    def add(self, rows: list[dict[str, Any]]) -> None:
        """Write one finished chunk of rows (atomically)."""
        if not rows:
            return
        name = f"part-{rows[0]['run']:06d}-{uuid.uuid4().hex[:8]}{CHUNK_SUFFIX}"
        data = encode_rows(rows)
        if not self.background:
            _atomic_write(self.parts / name, lambda handle: handle.write(data))
            return
        self._raise_failed(done_only=True)
        if self._writer is None:
            self._writer = ThreadPoolExecutor(1, thread_name_prefix="skelarm-study-chunks")
        path = self.parts / name
        self._writes.append(
            self._writer.submit(_atomic_write, path, lambda handle: handle.write(data))
        )

    def wait(self) -> None:
        """Wait until every chunk `add` handed to the writer is written (or failed: the
        first failure is raised), and stop the writer."""
        try:
            self._raise_failed(done_only=False)
        finally:
            if self._writer is not None:
                self._writer.shutdown(wait=True)
                self._writer = None

    def _raise_failed(self, *, done_only: bool) -> None:
        """Raise the first failed write of the chunks handed over (``done_only``: of
        those already written; otherwise waiting for each)."""
        for future in self._writes:
            if done_only and not future.done():
                break
            future.result()
        self._writes = [future for future in self._writes if not future.done()]

    def finish(self, table: pd.DataFrame) -> Path:
        """Write the whole table and remove the parts (the chunks still being written
        first waited for: `wait`)."""
        self.wait()
        write_table(table, self.output)
        shutil.rmtree(self.parts, ignore_errors=True)
        return self.output


# --------------------------------------------------------------------------------------
# Chunk files
# --------------------------------------------------------------------------------------
CHUNK_SUFFIX = ".rows"
CHUNK_MAGIC = b"skelarm-study-rows\n"
CHUNK_VERSION = 2
"""2: the SHA-256 of the file at its end; 1 (read too): without it."""
_LENGTH = struct.Struct("<Q")
_DIGEST = hashlib.sha256().digest_size


def _kind(values: list[Any]) -> str:
    """How a column's values are stored: "f8", "i8", "f8[]" (lists of as many
    floats), or "json". Exact types only (a bool is not an int, an int not a float),
    so that every value reads back as the very type it was."""
    # The types and lengths gathered in C (sets of `map`s), not tested value by value
    # in Python: a chunk's ~25 columns of 256 values each, between the study's chunks.
    kinds = set(map(type, values))
    if kinds == {float}:
        return "f8"
    if kinds == {int}:
        return "i8" if min(values) >= -(2**63) and max(values) < 2**63 else "json"
    if kinds == {list} and values[0]:
        width = len(values[0])
        if set(map(len, values)) == {width} and set(
            map(type, itertools.chain.from_iterable(values))
        ) == {float}:
            return "f8[]"
    return "json"


def encode_rows(rows: list[dict[str, Any]]) -> bytes:
    """A chunk file's bytes for ``rows`` (see the module docstring): the magic line,
    the length of a JSON header, the header, the numeric columns' raw values, then
    the SHA-256 of all that."""
    layouts: dict[tuple[str, ...], list[int]] = {}
    for index, row in enumerate(rows):
        layouts.setdefault(tuple(row), []).append(index)
    blocks = []
    blobs: list[bytes] = []
    offset = 0
    for keys, members in layouts.items():
        columns: list[list[Any]] = []
        for key in keys:
            values = [rows[i][key] for i in members]
            kind = _kind(values)
            if kind == "json":
                columns.append([kind, values])
                continue
            blob = np.array(values, dtype="<i8" if kind == "i8" else "<f8").tobytes()
            columns.append([kind, offset, len(blob)])
            blobs.append(blob)
            offset += len(blob)
        blocks.append({"keys": list(keys), "rows": members, "columns": columns})
    header = json.dumps(
        {"version": CHUNK_VERSION, "count": len(rows), "blocks": blocks}, allow_nan=True
    ).encode()
    data = b"".join([CHUNK_MAGIC, _LENGTH.pack(len(header)), header, *blobs])
    return data + hashlib.sha256(data).digest()


def decode_rows(data: bytes, path: str | Path) -> list[dict[str, Any]]:
    """The rows of a chunk file's bytes (`encode_rows`), in the order written; a file
    that is not such a chunk is a `ConfigError` naming it."""
    try:
        if not data.startswith(CHUNK_MAGIC):
            raise ValueError("it is not a chunk of study rows")
        start = len(CHUNK_MAGIC) + _LENGTH.size
        (length,) = _LENGTH.unpack_from(data, len(CHUNK_MAGIC))
        header = json.loads(data[start : start + length])
        version = header.get("version")
        if version not in (1, CHUNK_VERSION):
            raise ValueError(f"it is of format {version!r}, not {CHUNK_VERSION}")
        end = len(data)
        if version == CHUNK_VERSION:
            end -= _DIGEST
            if end < start + length or hashlib.sha256(data[:end]).digest() != data[end:]:
                raise ValueError("its SHA-256 does not match its content: it was damaged")
        body = memoryview(data)[start + length : end]
        rows: list[dict[str, Any] | None] = [None] * int(header["count"])
        for block in header["blocks"]:
            members = block["rows"]
            if not all(type(i) is int and 0 <= i < len(rows) for i in members):
                raise ValueError("a block names rows that are not in it")
            built: list[dict[str, Any]] = [{} for _ in members]
            for key, column in zip(block["keys"], block["columns"], strict=True):
                values = _column(column, body, len(members))
                for row, value in zip(built, values, strict=True):
                    row[key] = value
            for index, row in zip(members, built, strict=True):
                rows[index] = row
        if any(row is None for row in rows):
            raise ValueError("some of its rows are missing")
    except (ValueError, KeyError, TypeError, IndexError, AttributeError, struct.error) as exc:
        raise _unreadable(path, exc) from None
    return rows  # type: ignore[return-value]


def _chunk_rows(part: Path) -> list[tuple[int, dict[str, Any]]]:
    """A chunk file's rows with their run numbers; a file that does not read as one is a
    `ConfigError` naming it (never a traceback: a resume reads whatever it finds)."""
    try:
        if part.suffix == ".json":  # a chunk of an earlier version
            chunk = json.loads(part.read_text())["rows"]
        else:
            chunk = decode_rows(part.read_bytes(), part)
        return [(int(row["run"]), row) for row in chunk]
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise _unreadable(part, exc) from None


def _unreadable(path: str | Path, exc: BaseException) -> ConfigError:
    return ConfigError(
        f"cannot read this chunk of results ({exc}): delete it to run its rows again "
        f"with --resume, or delete the folder {Path(path).parent} to start the study again",
        str(path),
    )


def _column(column: list[Any], body: memoryview, count: int) -> list[Any]:
    kind = column[0]
    if kind == "json":
        values = column[1]
        if not isinstance(values, list) or len(values) != count:
            raise ValueError("a column has the wrong number of values")
        return values
    offset, size = int(column[1]), int(column[2])
    if kind not in ("f8", "i8", "f8[]") or offset < 0 or offset + size > len(body):
        raise ValueError(f"a column of kind {kind!r} at {offset}+{size} is not in the file")
    array = np.frombuffer(body[offset : offset + size], dtype="<i8" if kind == "i8" else "<f8")
    if kind == "f8[]":
        if count == 0 or array.size % count:
            raise ValueError("a column of lists has the wrong number of values")
        array = array.reshape(count, array.size // count)
    elif array.size != count:
        raise ValueError("a column has the wrong number of values")
    return array.tolist()
