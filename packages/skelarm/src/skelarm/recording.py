"""The run log: `StateLog`, frames of named float64 channels, and the ``.sklog.npz`` file.

A `StateLog` holds one row per simulation frame for each named channel (``time``,
``q``, ``dq``, ``tau`` and whatever the controller logs). A channel's per-frame shape
is fixed by its first frame: a scalar, ``(n,)``, ``(2,)``, ``(k, m)``… Alongside the
numbers a log carries channel metadata (unit, label, column names), the robot
geometry (`Skeleton.to_dict`), who wrote it (``producer``), when (``created_at``,
ISO-8601 UTC) and a free-form ``extra`` mapping (the embedded config, run parameters,
provenance).

File format (``.sklog.npz``, schema version 1)
------------------------------------------------
An ordinary, uncompressed numpy ``.npz`` archive (a zip of ``.npy`` members), readable
with plain numpy and no skelarm::

    import numpy as np, tomllib
    with np.load("run.sklog.npz", allow_pickle=False) as npz:
        meta = tomllib.loads(npz["__skelarm_metadata__"].tobytes().decode("utf-8"))
        q = npz["q"]                      # float64, shape (frames, n)

Members:

* one ``<channel>.npy`` per channel: a float64 array of shape ``(frames, *shape)``;
* ``__skelarm_metadata__.npy``: a 1-D ``uint8`` array holding UTF-8 TOML text::

      schema_version = 1                  # int; readers refuse newer versions
      producer = "skelarm"
      created_at = "2025-01-01T12:00:00+00:00"
      frames = 1001                       # rows of every channel array

      [[channel]]                         # one table per channel, in log order
      name = "q"
      unit = "rad"
      label = "joint angles"
      columns = ["q1", "q2"]              # may be empty
      shape = [2]                         # per-frame shape ([] for a scalar)

      [geometry]                          # optional: Skeleton.to_dict() (SI, radians)
      base_length = 0.0
      q = [0.0, 0.0]
      ...
      [extra]                             # free-form, TOML data only
      ...

Nothing in the file is pickled and `StateLog.load` reads it with
``allow_pickle=False``, so loading a log never executes code. ``extra`` is stored as
TOML, hence limited to strings, numbers, booleans, datetimes, lists and tables:
numpy scalars and arrays are converted to plain numbers and (nested) lists on save,
tuples to lists, paths to strings, and **keys whose value is None are dropped** (TOML
has no null; None inside a list is rejected). Saves go through `skelarm.saving.save_file`:
atomic (a temporary file in the target directory, flushed, fsynced and renamed over the
target, so a crash leaves either the old file or the new one), regular files only, and
an existing file is replaced only when it is a skelarm log.

Older schema versions are upgraded on load through `MIGRATIONS`; a file from a newer
schema fails with a `LogFormatError` saying so.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import tomllib
import zipfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path, PurePath
from typing import IO, TYPE_CHECKING, Any

import attrs
import numpy as np
import tomli_w
from numpy.typing import ArrayLike, NDArray

from skelarm import tomlio
from skelarm.model import ArmModel, Skeleton
from skelarm.saving import LOG, save_file

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "METADATA_KEY",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "ChannelInfo",
    "LogFormatError",
    "StateLog",
]

FloatArray = NDArray[np.float64]

SCHEMA_VERSION = 1
"""The log schema this version of skelarm writes (and the newest it reads)."""

METADATA_KEY = "__skelarm_metadata__"
"""Name of the archive member that holds the TOML metadata (not a valid channel name)."""

_INITIAL_CAPACITY = 64

RawArrays = Mapping[str, Any]
Migration = Callable[[dict[str, Any], RawArrays], tuple[dict[str, Any], RawArrays]]

MIGRATIONS: dict[int, Migration] = {}
"""Upgrades from older schemas: ``MIGRATIONS[v]`` turns a version-``v`` file into ``v + 1``.

Each takes the parsed metadata document and a read-only mapping of the archive's
arrays (read lazily) and returns both for the next version, with ``schema_version``
updated. Version 1 is the first schema, so the table is empty for now.
"""


class LogFormatError(ValueError):
    """A file is not a readable skelarm log; the message names the file and the problem."""


@attrs.frozen
class ChannelInfo:
    """Descriptive metadata of one channel.

    Attributes:
        unit: SI unit of the values (``"rad"``, ``"N*m"``…), empty when unitless.
        label: human-readable name for plots.
        columns: names of the entries along the last axis (``("q1", "q2")``), may be empty.
    """

    unit: str = attrs.field(default="", converter=str)
    label: str = attrs.field(default="", converter=str)
    columns: tuple[str, ...] = attrs.field(
        default=(), converter=lambda names: tuple(str(name) for name in names)
    )


def _check_channel_name(name: object) -> str:
    if not isinstance(name, str) or not name:
        raise ValueError(f"a channel name must be a non-empty string, got {name!r}")
    if name == METADATA_KEY:
        raise ValueError(f"{name!r} is reserved for the log metadata, not a channel name")
    # Names become zip member names: no path separators, no control characters.
    if "/" in name or "\\" in name or not name.isprintable():
        raise ValueError(f"{name!r} cannot be a channel name (a slash or a control character)")
    return name


def _ordered(names: Iterable[str]) -> list[str]:
    """Channel order: ``time`` first when present, then the order given."""
    names = list(names)
    if "time" in names:
        names.remove("time")
        names.insert(0, "time")
    return names


def _conversion_error(name: str, value: object, exc: Exception) -> ValueError:
    return ValueError(f"channel {name!r}: cannot store {value!r} as float64 ({exc})")


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class StateLog:
    """Frames of named float64 channels plus the metadata needed to replay a run.

    Recording appends rows into preallocated buffers that double in capacity when
    full, so `record` costs a few array assignments per frame; reading a channel
    returns a read-only view of the recorded rows (no copy, nothing cached).

    Attributes:
        geometry: the robot as `Skeleton.to_dict` data, or None.
        extra: free-form TOML-serialisable data (mutable; on `save` numpy values become
            plain numbers/lists and entries whose value is None are dropped).
        producer: who wrote the log (``"skelarm"``, a tool name…).
        created_at: creation time, ISO-8601 UTC.
        schema_version: the schema of the in-memory log (loaded logs are upgraded).
    """

    def __init__(
        self,
        *,
        geometry: Mapping[str, Any] | Skeleton | ArmModel | None = None,
        producer: str = "skelarm",
        extra: Mapping[str, Any] | None = None,
        created_at: str | None = None,
    ) -> None:
        if isinstance(geometry, Skeleton | ArmModel):
            geometry = geometry.to_dict()
        self.geometry: dict[str, Any] | None = (
            None if geometry is None else tomlio.copy_data(dict(geometry))
        )
        self.extra: dict[str, Any] = {} if extra is None else tomlio.copy_data(dict(extra))
        self.producer: str = str(producer)
        self.created_at: str = _utc_now() if created_at is None else str(created_at)
        self.schema_version: int = SCHEMA_VERSION
        self.path: Path | None = None
        """The file this log was loaded from or last saved to (None: only in memory)."""
        self._infos: dict[str, ChannelInfo] = {}
        self._order: list[str] = []
        self._shapes: dict[str, tuple[int, ...]] = {}
        self._buffers: dict[str, FloatArray] = {}
        self._len = 0
        self._capacity = 0

    # -- metadata ----------------------------------------------------------------------
    def declare(
        self, name: str, *, unit: str = "", label: str = "", columns: Sequence[str] = ()
    ) -> None:
        """Set a channel's unit, label and column names (before or after recording it).

        Declaring does not create the channel: the first recorded frame does. Infos of
        channels that are never recorded are not saved.
        """
        if isinstance(columns, str):
            raise TypeError(f"columns of channel {name!r} must be a sequence of names, not a str")
        self._infos[_check_channel_name(name)] = ChannelInfo(unit, label, columns)

    def info(self, name: str) -> ChannelInfo:
        """The declared metadata of a channel (empty `ChannelInfo` when never declared)."""
        if name in self._infos:
            return self._infos[name]
        if name in self._shapes:
            return ChannelInfo()
        raise self._unknown(name)

    # -- recording ---------------------------------------------------------------------
    def record(self, frame: Mapping[str, ArrayLike]) -> None:
        """Append one frame: a value for every channel, each in that channel's shape.

        The first frame fixes the channel set and shapes. A later frame with a missing
        or extra channel, or a value of another shape, raises ValueError naming the
        channel and records nothing.
        """
        if not self._shapes:
            self._start(frame)
        elif len(frame) != len(self._shapes):
            raise self._mismatch(frame)
        n = self._len
        if n == self._capacity:
            self._grow()
        buffers = self._buffers
        shapes = self._shapes
        for name, value in frame.items():
            try:
                shape = shapes[name]
                row = np.asarray(value, dtype=np.float64)
            except KeyError:
                raise self._mismatch(frame) from None
            except (TypeError, ValueError) as exc:
                raise _conversion_error(name, value, exc) from exc
            if row.shape != shape:
                raise ValueError(
                    f"channel {name!r}: frame {n} has shape {row.shape}, "
                    f"the channel has per-frame shape {shape}"
                )
            # A partly written frame is harmless: rows >= _len are not data yet.
            buffers[name][n] = row
        self._len = n + 1

    def append(self, **channels: ArrayLike) -> None:
        """Append one frame given as keyword arguments (same as ``record(channels)``)."""
        self.record(channels)

    def _start(self, frame: Mapping[str, ArrayLike]) -> None:
        if not frame:
            raise ValueError("a frame needs at least one channel")
        shapes: dict[str, tuple[int, ...]] = {}
        for name, value in frame.items():
            _check_channel_name(name)
            try:
                shapes[name] = np.shape(np.asarray(value, dtype=np.float64))
            except (TypeError, ValueError) as exc:
                raise _conversion_error(name, value, exc) from exc
        self._order = _ordered(shapes)
        self._shapes = {name: shapes[name] for name in self._order}
        self._buffers = {name: np.empty((0, *shape)) for name, shape in self._shapes.items()}
        self._capacity = 0

    def _grow(self) -> None:
        capacity = max(_INITIAL_CAPACITY, 2 * self._capacity)
        for name, old in self._buffers.items():
            new = np.empty((capacity, *self._shapes[name]))
            new[: self._len] = old[: self._len]
            self._buffers[name] = new
        self._capacity = capacity

    def _mismatch(self, frame: Mapping[str, Any]) -> ValueError:
        missing = [name for name in self._order if name not in frame]
        unknown = [name for name in frame if name not in self._shapes]
        parts = []
        if missing:
            parts.append("missing channel(s) " + ", ".join(map(repr, missing)))
        if unknown:
            parts.append("unknown channel(s) " + ", ".join(map(repr, unknown)))
        return ValueError(
            f"frame {self._len}: {'; '.join(parts)} (the log records {', '.join(self._order)})"
        )

    # -- reading -----------------------------------------------------------------------
    def __len__(self) -> int:
        """Number of recorded frames."""
        return self._len

    @property
    def channels(self) -> tuple[str, ...]:
        """Channel names in log order (``time`` first when present)."""
        return tuple(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._shapes

    def __getitem__(self, name: str) -> FloatArray:
        """The recorded rows of a channel, shape ``(frames, *shape)``, as a read-only view."""
        try:
            buffer = self._buffers[name]
        except KeyError:
            raise self._unknown(name) from None
        view = buffer[: self._len]
        view.flags.writeable = False
        return view

    def channel(self, name: str) -> FloatArray:
        """Same as ``log[name]``."""
        return self[name]

    @property
    def time(self) -> FloatArray:
        """The ``time`` channel (s)."""
        return self["time"]

    def _unknown(self, name: object) -> KeyError:
        available = ", ".join(self._order) or "none"
        return KeyError(f"no channel {name!r} in the log (available: {available})")

    def frame(self, i: int) -> dict[str, FloatArray]:
        """Frame ``i`` (negative counts from the end) as a dict of copies."""
        if not -self._len <= i < self._len:
            raise IndexError(f"frame {i} out of range for a log of {self._len} frames")
        return {name: np.array(self._buffers[name][i % self._len]) for name in self._order}

    def skeleton(self, frame: int | None = None) -> Skeleton:
        """Rebuild the robot from the embedded geometry.

        Without ``frame`` the skeleton has the state stored in the geometry (the initial
        pose); with one it is posed exactly (no clamping) at that frame's ``q`` and
        ``dq`` (zero velocity when the log has no ``dq``).
        """
        if self.geometry is None:
            raise ValueError("the log has no embedded geometry to rebuild a skeleton from")
        skeleton = Skeleton.from_dict(self.geometry)
        if frame is not None:
            q = np.array(self["q"][frame])
            dq = np.array(self["dq"][frame]) if "dq" in self else np.zeros_like(q)
            if q.shape != (skeleton.num_joints,) or dq.shape != q.shape:
                raise ValueError(
                    f"channels q/dq have shape {q.shape}/{dq.shape}, "
                    f"the geometry has {skeleton.num_joints} joints"
                )
            skeleton.set_state(q, dq)
        return skeleton

    def channels_equal(self, other: StateLog, names: Iterable[str] | None = None) -> bool:
        """Whether channels are bit-for-bit identical (so NaN equals the same NaN).

        Without ``names`` both logs must have the same channels and frame count. A name
        present in only one log makes the result False; a name in neither is a KeyError.
        """
        if names is None:
            if set(self.channels) != set(other.channels):
                return False
            names = self.channels
        for name in names:
            if name not in self and name not in other:
                raise self._unknown(name)
            if name not in self or name not in other:
                return False
            a, b = self[name], other[name]
            if a.shape != b.shape:
                return False
            # Compare the bytes, not the values: NaN payloads and -0.0 must match too.
            if np.ascontiguousarray(a).tobytes() != np.ascontiguousarray(b).tobytes():
                return False
        return True

    # -- copies ------------------------------------------------------------------------
    def _with_metadata(self) -> StateLog:
        other = StateLog(
            geometry=self.geometry,
            producer=self.producer,
            extra=self.extra,
            created_at=self.created_at,
        )
        other._infos = dict(self._infos)
        return other

    def _adopt(self, arrays: Mapping[str, FloatArray], frames: int) -> None:
        """Take ownership of per-channel arrays of ``frames`` rows (already float64)."""
        self._order = _ordered(arrays)
        self._shapes = {name: arrays[name].shape[1:] for name in self._order}
        self._buffers = {name: arrays[name] for name in self._order}
        self._len = self._capacity = frames

    def to_pandas(self) -> pd.DataFrame:
        """The log as a `pandas.DataFrame`: one row per frame, one column per channel column.

        Columns are named like ``time``, ``q1``, ``dq2``, ``tau1``, ``tip_x`` (the rules
        are in `skelarm.logdata`); ``df.attrs["units"]`` maps each column to its unit.
        Needs pandas: ``pip install "skelarm[data]"``.
        """
        from skelarm.logdata import to_pandas

        return to_pandas(self)

    def truncated(self, n: int) -> StateLog:
        """A copy holding the first ``n`` frames (0 <= n <= len), with the same metadata."""
        if not 0 <= n <= self._len:
            raise ValueError(f"cannot keep {n} frames of a log of {self._len}")
        other = self._with_metadata()
        if self._shapes:
            other._adopt({name: self._buffers[name][:n].copy() for name in self._order}, n)
        return other

    @classmethod
    def from_channels(cls, channels: Mapping[str, ArrayLike], **kwargs: Any) -> StateLog:
        """Build a log from whole channels, each of shape ``(frames, *shape)`` (copied).

        Keyword arguments are those of `StateLog` (geometry, producer, extra, created_at).
        """
        log = cls(**kwargs)
        if not channels:
            return log
        arrays: dict[str, FloatArray] = {}
        for name, values in channels.items():
            _check_channel_name(name)
            try:
                array = np.array(values, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise _conversion_error(name, values, exc) from exc
            if array.ndim == 0:
                raise ValueError(f"channel {name!r} needs a leading frame axis, got a scalar")
            arrays[name] = array
        counts = {name: array.shape[0] for name, array in arrays.items()}
        if len(set(counts.values())) > 1:
            detail = ", ".join(f"{name!r}: {count}" for name, count in counts.items())
            raise ValueError(f"channels have unequal frame counts ({detail})")
        log._adopt(arrays, next(iter(counts.values())))
        return log

    # -- files -------------------------------------------------------------------------
    def _metadata(self) -> dict[str, Any]:
        document: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "producer": self.producer,
            "created_at": self.created_at,
            "frames": self._len,
            "channel": [
                {
                    "name": name,
                    "unit": info.unit,
                    "label": info.label,
                    "columns": list(info.columns),
                    "shape": list(self._shapes[name]),
                }
                for name in self._order
                for info in [self.info(name)]
            ],
        }
        if self.geometry is not None:
            document["geometry"] = _toml_data(self.geometry, "geometry")
        document["extra"] = _toml_data(self.extra, "extra")
        return document

    def save(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the log to ``path`` atomically and return the path written.

        The save follows `skelarm.saving.save_file`: only a regular file is written (a
        symlink is followed to one), and an existing file is replaced only when it is a
        skelarm log, or with ``force``.

        Raises:
            TypeError/ValueError: ``extra`` or ``geometry`` holds something TOML cannot
                store (before touching the disk).
            SaveRefusedError: the path is a special file or an existing non-log.
            OSError: the write failed (the old file is untouched).
        """
        text = tomli_w.dumps(self._metadata())
        arrays: dict[str, np.ndarray] = {
            name: np.ascontiguousarray(self[name]) for name in self._order
        }
        arrays[METADATA_KEY] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
        written = save_file(path, lambda stream: _write_archive(stream, arrays), LOG, force=force)
        self.path = written
        return written

    @classmethod
    def load(cls, path: str | Path) -> StateLog:
        """Read a ``.sklog.npz`` file (never unpickling, never executing anything).

        Raises:
            LogFormatError: the file is missing, unreadable, corrupt, truncated, not a
                skelarm log, inconsistent, or written by a newer schema.
        """
        source = str(path)
        try:
            with open(path, "rb") as handle:
                magic = handle.read(6)
        except OSError as exc:
            raise LogFormatError(f"{source}: cannot read the log ({exc.strerror or exc})") from exc
        # Decide what the file is before numpy does: for anything that is not an archive,
        # np.load's own message talks about pickles, which is the wrong advice here.
        if magic.startswith(b"\x93NUMPY"):
            raise _not_a_log(source, "a single .npy array, not an .npz archive")
        if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06")):
            raise _not_a_log(source, "not an .npz archive")
        try:
            archive = _Archive(path, source)
        except OSError as exc:
            raise LogFormatError(f"{source}: cannot read the log ({exc.strerror or exc})") from exc
        with archive:
            log = cls._from_archive(archive, source)
        log.path = Path(path)
        return log

    @classmethod
    def _from_archive(cls, archive: _Archive, source: str) -> StateLog:
        metadata = _parse_metadata(archive.read(METADATA_KEY, "metadata"), source)
        version = metadata["schema_version"]
        arrays: RawArrays = _LazyMembers(archive)
        while version < SCHEMA_VERSION:
            metadata, arrays = MIGRATIONS[version](metadata, arrays)
            version = metadata["schema_version"]
        return cls._from_current_schema(metadata, arrays, source)

    @classmethod
    def _from_current_schema(cls, meta: dict[str, Any], arrays: RawArrays, source: str) -> StateLog:
        def bad(reason: str) -> LogFormatError:
            return _not_a_log(source, reason)

        for key, kind in (("producer", str), ("created_at", str), ("frames", int)):
            if key not in meta:
                raise bad(f"metadata has no {key!r}")
            if not isinstance(meta[key], kind) or isinstance(meta[key], bool):
                raise bad(f"metadata {key!r} must be a {kind.__name__}, got {meta[key]!r}")
        frames = meta["frames"]
        if frames < 0:
            raise bad(f"metadata 'frames' must be >= 0, got {frames}")
        entries = meta.get("channel", [])
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise bad("metadata 'channel' must be an array of tables")
        for key in ("geometry", "extra"):
            if key in meta and not isinstance(meta[key], dict):
                raise bad(f"metadata {key!r} must be a table")
        if "geometry" in meta:
            try:
                Skeleton.from_dict(meta["geometry"])
            except (KeyError, TypeError, ValueError) as exc:
                raise bad(f"metadata 'geometry' is not a robot description ({exc!r})") from exc

        infos: dict[str, ChannelInfo] = {}
        channels: dict[str, FloatArray] = {}
        for index, entry in enumerate(entries):
            name = entry.get("name")
            try:
                _check_channel_name(name)
            except ValueError as exc:
                raise bad(f"channel[{index}]: {exc}") from None
            if name in channels:
                raise bad(f"channel {name!r} is listed twice")
            shape = entry.get("shape")
            if not isinstance(shape, list) or not all(
                isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape
            ):
                raise bad(f"channel {name!r}: 'shape' must be a list of sizes, got {shape!r}")
            fields = {key: entry.get(key, default) for key, default in _INFO_DEFAULTS.items()}
            if not all(isinstance(fields[key], str) for key in ("unit", "label")) or not (
                isinstance(fields["columns"], list)
                and all(isinstance(c, str) for c in fields["columns"])
            ):
                raise bad(f"channel {name!r}: unit/label must be strings, columns a list of them")
            if name not in arrays:
                raise bad(f"channel {name!r} is named in the metadata but has no array")
            array = arrays[name]
            if not isinstance(array, np.ndarray):
                raise bad(f"channel {name!r} is not a numpy array")
            if array.dtype.kind != "f" or array.dtype.itemsize > 8:
                raise bad(f"channel {name!r} has dtype {array.dtype}, expected float64")
            if array.shape[:1] != (frames,):
                rows = array.shape[0] if array.ndim else "no"
                raise bad(
                    f"channel {name!r} has {rows} frames, the metadata says {frames} "
                    "(channels of unequal length)"
                )
            if list(array.shape[1:]) != shape:
                raise bad(
                    f"channel {name!r} has per-frame shape {array.shape[1:]}, "
                    f"the metadata says {tuple(shape)}"
                )
            # Narrower floats widen exactly; the result owns its memory and is native-endian.
            channels[name] = np.array(array, dtype=np.float64)
            if fields != _INFO_DEFAULTS:
                infos[name] = ChannelInfo(**fields)

        log = cls(
            geometry=meta.get("geometry"),
            producer=meta["producer"],
            extra=meta.get("extra", {}),
            created_at=meta["created_at"],
        )
        log._infos = infos
        if channels:
            log._adopt(channels, frames)
        return log

    def __repr__(self) -> str:
        return f"StateLog(frames={self._len}, channels={list(self._order)})"


_INFO_DEFAULTS: dict[str, Any] = {"unit": "", "label": "", "columns": []}


# --------------------------------------------------------------------------------------
# Reading helpers
# --------------------------------------------------------------------------------------
def _not_a_log(source: str, reason: str | BaseException) -> LogFormatError:
    if isinstance(reason, BaseException):
        reason = str(reason) or type(reason).__name__
    return LogFormatError(f"{source}: not a skelarm log ({reason})")


MAX_METADATA_BYTES = 16 * 2**20
"""Largest metadata member a log may have (its TOML text)."""
MAX_MEMBERS = 10_000
"""Most members (channels + metadata) a log archive may have."""
MAX_METADATA_DEPTH = 32
"""Deepest nesting of tables and arrays in the metadata."""


class _Archive:
    """A log's zip archive, checked before any member is read.

    The format is uncompressed, so every member must be stored (a compressed member is
    refused: inflating one is how a 1 MB file asks for gigabytes), each member's declared
    size must fit in the file, and an array's header must declare no more bytes than its
    member holds. Reading therefore never allocates more than the file's size.
    """

    def __init__(self, path: str | Path, source: str) -> None:
        self.source = source
        size = os.stat(path).st_size
        try:
            self._zip = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as exc:
            raise _not_a_log(source, exc) from exc
        try:
            self.members = self._check(self._zip.infolist(), size)
        except BaseException:
            self._zip.close()
            raise

    def _check(self, infos: list[zipfile.ZipInfo], size: int) -> dict[str, zipfile.ZipInfo]:
        if len(infos) > MAX_MEMBERS:
            raise _not_a_log(self.source, f"{len(infos)} members, at most {MAX_MEMBERS}")
        members: dict[str, zipfile.ZipInfo] = {}
        total = 0
        for info in infos:
            if not info.filename.endswith(".npy"):
                continue  # np.savez writes only .npy members; anything else is not ours
            name = info.filename[: -len(".npy")]
            if name in members:
                raise _not_a_log(self.source, f"member {info.filename!r} appears twice")
            if info.compress_type != zipfile.ZIP_STORED:
                raise _not_a_log(
                    self.source,
                    f"member {info.filename!r} is compressed; skelarm logs are uncompressed",
                )
            if info.file_size != info.compress_size:
                raise _not_a_log(self.source, f"member {info.filename!r} has inconsistent sizes")
            total += info.file_size
            if total > size:
                raise _not_a_log(
                    self.source,
                    f"its members declare {total} bytes, more than the file's {size}",
                )
            members[name] = info
        metadata = members.get(METADATA_KEY)
        if metadata is not None and metadata.file_size > MAX_METADATA_BYTES:
            raise _not_a_log(
                self.source,
                f"metadata of {metadata.file_size} bytes, at most {MAX_METADATA_BYTES}",
            )
        return members

    def __enter__(self) -> _Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self._zip.close()

    def read(self, name: str, what: str) -> NDArray[Any]:
        """Member ``name`` as an array (a `LogFormatError` for anything wrong with it)."""
        info = self.members.get(name)
        if info is None:
            raise _not_a_log(self.source, f"no {what} member {name!r}")
        try:
            with self._zip.open(info) as stream:
                return _read_npy(stream, info.file_size)
        except LogFormatError:
            raise
        except Exception as exc:
            # CRC errors, truncated members, absurd headers: numpy and zipfile raise
            # many exception types for a corrupt member; all mean the same here.
            raise _not_a_log(self.source, f"{what} {name!r} is unreadable: {exc}") from exc


class _MemberError(ValueError):
    pass


def _read_npy(stream: IO[bytes], member_size: int) -> NDArray[Any]:
    """Read one ``.npy`` member, refusing object arrays and headers larger than the data."""
    fmt = np.lib.format
    version = fmt.read_magic(stream)
    if version == (1, 0):
        shape, fortran, dtype = fmt.read_array_header_1_0(stream)
    elif version == (2, 0):
        shape, fortran, dtype = fmt.read_array_header_2_0(stream)
    else:
        raise _MemberError(f".npy format version {version} is not supported")
    if dtype.hasobject:
        raise _MemberError("holds Python objects (a pickle); logs hold numbers only")
    count = math.prod(shape)  # exact: Python integers, no overflow
    nbytes = count * dtype.itemsize
    if nbytes > member_size:
        raise _MemberError(
            f"its header declares shape {shape} ({nbytes} bytes) in a member of {member_size}"
        )
    data = stream.read(nbytes)
    if len(data) != nbytes:
        raise _MemberError(f"truncated: {len(data)} of {nbytes} bytes")
    stream.read()  # to the end, so zipfile checks the member's CRC
    array = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C")


class _LazyMembers(Mapping[str, Any]):
    """The archive's arrays by name, read (and checked) only when asked for."""

    def __init__(self, archive: _Archive) -> None:
        self._archive = archive

    def __getitem__(self, key: str) -> Any:
        if key == METADATA_KEY or key not in self._archive.members:
            raise KeyError(key)
        return self._archive.read(key, "channel")

    def __contains__(self, key: object) -> bool:
        return key != METADATA_KEY and key in self._archive.members

    def __iter__(self) -> Iterator[str]:
        return (key for key in self._archive.members if key != METADATA_KEY)

    def __len__(self) -> int:
        return sum(1 for _ in self)


def _parse_metadata(raw: Any, source: str) -> dict[str, Any]:
    def bad(reason: str) -> LogFormatError:
        return _not_a_log(source, reason)

    if not isinstance(raw, np.ndarray) or raw.dtype != np.uint8 or raw.ndim != 1:
        raise bad("the metadata member is not a 1-D uint8 array of TOML text")
    try:
        document = tomllib.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise bad(f"metadata is not valid TOML: {exc}") from exc
    except RecursionError:
        raise bad(f"metadata nests more than {MAX_METADATA_DEPTH} levels") from None
    deep = tomlio.too_deep(document, MAX_METADATA_DEPTH)
    if deep is not None:
        where = ".".join(str(part) for part in deep)
        raise bad(f"metadata nests more than {MAX_METADATA_DEPTH} levels (at {where})")
    version = document.get("schema_version")
    if version is None:
        raise bad("metadata has no 'schema_version'")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise bad(f"metadata 'schema_version' must be a positive integer, got {version!r}")
    if version > SCHEMA_VERSION:
        raise LogFormatError(
            f"{source}: written by a newer skelarm "
            f"(schema {version}; this version reads up to {SCHEMA_VERSION})"
        )
    return document


# --------------------------------------------------------------------------------------
# Writing helpers
# --------------------------------------------------------------------------------------
def _toml_data(value: Any, where: str) -> Any:
    """A TOML-serialisable copy of ``value``; ``where`` is its key path for errors.

    numpy scalars/arrays become Python numbers/lists, tuples lists, paths strings;
    mapping entries whose value is None are dropped (TOML has no null).
    """
    if isinstance(value, bool | int | float | str | _dt.datetime | _dt.date | _dt.time):
        if isinstance(value, str):
            return str(value)  # np.str_ → str
        return value
    if isinstance(value, np.generic | np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"{where}: cannot store a numpy array of dtype {value.dtype} in a log")
        return _toml_data(value.tolist(), where)
    if isinstance(value, Mapping):
        table: dict[str, Any] = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: keys must be strings, got {key!r}")
            if item is not None:
                table[key] = _toml_data(item, f"{where}.{key}")
        return table
    if isinstance(value, list | tuple):
        items = []
        for i, item in enumerate(value):
            if item is None:
                raise ValueError(
                    f"{where}[{i}]: None cannot be stored in a log list (TOML has no null)"
                )
            items.append(_toml_data(item, f"{where}[{i}]"))
        return items
    if isinstance(value, PurePath):
        return str(value)
    raise TypeError(
        f"{where}: cannot store {type(value).__name__} {value!r} in a log "
        "(TOML holds strings, numbers, booleans, datetimes, lists and tables)"
    )


def _write_archive(stream: IO[bytes], arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` as an uncompressed .npz archive to an open binary stream."""
    with zipfile.ZipFile(stream, mode="w", compression=zipfile.ZIP_STORED) as archive:
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", mode="w", force_zip64=True) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)
