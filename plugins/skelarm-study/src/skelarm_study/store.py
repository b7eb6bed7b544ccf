"""Where a study's results go: atomic chunk files while it runs, one table at the end.

While a study with an output file ``results.parquet`` runs, every finished chunk of
rows is written to ``results.parquet.parts/`` as its own file, atomically (written
to a temporary name, flushed to disk, renamed), so a study killed at any moment
leaves only whole chunks behind. ``--resume`` reads them back and runs only what is
missing; when every run is done the table is written (atomically too) and the parts
folder removed. A ``manifest.json`` in the folder holds the study's fingerprint, so
parts of another study are never mixed in.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import pandas as pd

from skelarm.config import ConfigError
from skelarm_study.rows import column_order
from skelarm_study.studyfile import Study

__all__ = ["FORMATS", "ResultStore", "read_table", "rows_to_table", "write_table"]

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


def write_table(table: pd.DataFrame, path: str | Path) -> Path:
    """Write ``table`` as Parquet or CSV (by the suffix), atomically."""
    path = Path(path)
    if path.suffix == ".parquet":
        _atomic_write(path, lambda handle: table.to_parquet(handle, index=False))
    elif path.suffix == ".csv":
        _atomic_write(path, lambda handle: handle.write(table.to_csv(index=False).encode()))
    else:
        raise ValueError(f"{path}: results are written as {' or '.join(FORMATS)}")
    return path


def read_table(path: str | Path) -> pd.DataFrame:
    """Read a results table written by `write_table`."""
    path = Path(path)
    return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)


class ResultStore:
    """The chunk files of one study's output (see the module docstring)."""

    def __init__(self, study: Study, output: str | Path) -> None:
        self.study = study
        self.output = Path(output)
        if self.output.suffix not in FORMATS:
            raise ConfigError(
                f"-o {self.output}: results are written as {' or '.join(FORMATS)} "
                "(by the file name's suffix)"
            )
        self.parts = self.output.with_name(self.output.name + ".parts")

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
        for part in sorted(self.parts.glob("part-*.json")):
            for row in json.loads(part.read_text())["rows"]:
                rows.setdefault(int(row["run"]), row)
        return rows

    def add(self, rows: list[dict[str, Any]]) -> None:
        """Write one finished chunk of rows (atomically)."""
        if not rows:
            return
        name = f"part-{rows[0]['run']:06d}-{uuid.uuid4().hex[:8]}.json"
        text = json.dumps({"rows": rows}, allow_nan=True).encode()
        _atomic_write(self.parts / name, lambda handle: handle.write(text))

    def finish(self, table: pd.DataFrame) -> Path:
        """Write the whole table and remove the parts."""
        write_table(table, self.output)
        shutil.rmtree(self.parts, ignore_errors=True)
        return self.output
