"""Writing a user's file safely: atomic, regular files only, never over someone else's file.

Every command that writes a file (``run --save``, ``export-config``, ``export-data``,
``plot``, the GUI's video export, `StateLog.save`) goes through `save_file`:

* **Regular files only.** A FIFO, device, socket or directory at the path is refused
  (renaming over ``/dev/full`` would replace the device node). A symlink is followed to
  the regular file it names, which is replaced (the link stays); a dangling link, or one
  to a special file, is refused.
* **Only over its own kind.** An existing file is replaced only when ``kind`` recognises
  it (a log over a log, a figure over a figure); anything else is refused unless the
  caller passes ``force=True`` (e.g. ``--force``). `CONFIG` recognises nothing, so an
  existing scenario file is only ever replaced with ``force``.
* **Atomic.** The bytes go to a temporary file next to the target, are flushed and
  fsynced, then renamed over it, so a crash leaves the old file or the complete new one.
  Temporaries are named ``.<name>.skelarm-tmp-<pid>-<random>``; one left by a killed
  process (its pid no longer running) is removed by the next save to the same name.
* **Permissions as the user expects.** A replaced file keeps its mode; a new file gets
  ``0o666`` minus the umask, like ``open(path, "w")``.

Refusals raise `SaveRefusedError` (an OSError) whose message names the path, says what
is there and what to do. Other failures (no such directory, disk full, permission
denied) are the usual OSError, after the temporary file is removed.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

import attrs

__all__ = [
    "CONFIG",
    "FIGURE",
    "LOG",
    "TABLE",
    "TEMP_MARKER",
    "VIDEO",
    "FileKind",
    "SaveRefusedError",
    "free_path",
    "remove_stale_temporaries",
    "save_bytes",
    "save_file",
    "save_text",
]

TEMP_MARKER = ".skelarm-tmp-"
"""Part of every temporary file name, so a stray one is recognisable (and cleanable)."""

_SNIFF_BYTES = 4096


class SaveRefusedError(OSError):
    """A save would replace something it must not; the message says what to do instead.

    An OSError (like FileExistsError), so code that reports failed writes reports it too.
    """


@attrs.frozen
class FileKind:
    """What a command writes, and how to recognise an existing file of that kind.

    Attributes:
        name: what the file is, for messages (``"skelarm run log"``, ``"figure"``).
        recognise: whether an existing regular file is of this kind (and so may be
            replaced); it gets the path and must only read a bounded prefix.
        refusal: why an existing file it does not recognise is kept, for the message
            (default: it "is not a <name>"); a kind that recognises nothing says why.
    """

    name: str
    recognise: Callable[[Path], bool]
    refusal: str | None = None


def _head(path: Path, size: int = _SNIFF_BYTES) -> bytes:
    try:
        with open(path, "rb") as handle:
            return handle.read(size)
    except OSError:
        return b""


def _is_log(path: Path) -> bool:
    if not _head(path, 4).startswith(b"PK\x03\x04"):
        return False
    try:
        with zipfile.ZipFile(path) as archive:
            return "__skelarm_metadata__.npy" in archive.namelist()
    except (OSError, zipfile.BadZipFile, ValueError):
        return False


def _is_figure(path: Path) -> bool:
    head = _head(path)
    if head.startswith((b"\x89PNG\r\n\x1a\n", b"%PDF-", b"\xff\xd8\xff", b"%!PS")):
        return True
    # SVG is text: an XML prolog or comment may precede the <svg element.
    return b"<svg" in head and head.lstrip().startswith(b"<")


def _is_video(path: Path) -> bool:
    head = _head(path, 12)
    return (
        head.startswith((b"GIF87a", b"GIF89a", b"\x1a\x45\xdf\xa3"))  # GIF, WebM/Matroska
        or head[4:8] == b"ftyp"  # MP4 / MOV
        or (head.startswith(b"RIFF") and head[8:12] in (b"AVI ", b"WEBP"))
    )


_CSV_HEADER = re.compile(rb"[A-Za-z_][\w.\[\]-]*(,[A-Za-z_][\w.\[\]-]*)*\r?\n")


def _is_table(path: Path) -> bool:
    head = _head(path)
    if head.startswith(b"PAR1"):  # Parquet
        return True
    # A CSV of named numeric columns: a header line of identifiers, then numbers.
    line_end = head.find(b"\n")
    if line_end < 0 or _CSV_HEADER.fullmatch(head[: line_end + 1]) is None:
        return False
    body = head[line_end + 1 :].split(b"\n", 1)[0].strip()
    return not body or all(_is_number(cell) for cell in body.split(b","))


def _is_number(cell: bytes) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


LOG = FileKind("skelarm run log", _is_log)
"""A ``.sklog.npz`` (a zip holding ``__skelarm_metadata__.npy``)."""
FIGURE = FileKind("figure", _is_figure)
"""PNG, PDF, SVG, JPEG or PostScript."""
VIDEO = FileKind("video", _is_video)
"""GIF, MP4/MOV, WebM/Matroska, AVI or animated WebP."""
TABLE = FileKind("data table", _is_table)
"""Parquet, or a CSV whose first line names its columns and whose rows are numbers."""

CONFIG = FileKind(
    "scenario file",
    lambda path: False,
    refusal="a scenario file may hold hand edits and is never replaced",
)
"""Hand-edited TOML: never replaced without ``force``."""


def _describe(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device file"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _target(path: Path, kind: FileKind, force: bool, force_hint: str) -> tuple[Path, int | None]:
    """The regular file to write (the symlink's target for a link) and its mode if it exists."""
    target = path
    if path.is_symlink():
        target = Path(os.path.realpath(path))
        if not target.exists():
            raise SaveRefusedError(
                f"cannot save to {path}: it is a symbolic link to {target}, which does not "
                "exist; choose another path or fix the link"
            )
    try:
        info = os.stat(target)
    except FileNotFoundError:
        return target, None
    via = f" (the target of the link {path})" if target != path else ""
    if not stat.S_ISREG(info.st_mode):
        raise SaveRefusedError(
            f"cannot save to {target}{via}: it is {_describe(info.st_mode)}; "
            "skelarm writes only regular files, choose another path"
        )
    if not force and not kind.recognise(target):
        what = kind.refusal or f"is not a {kind.name}"
        raise SaveRefusedError(
            f"refusing to replace {target}{via}: it exists and {what}; "
            f"choose another path or remove the file first{force_hint}"
        )
    return target, stat.S_IMODE(info.st_mode)


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_TEMP_PID = re.compile(re.escape(TEMP_MARKER) + r"(\d+)-[0-9a-f]+$")


def _pid_running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's live process (or we cannot tell): leave its file
    return True


def remove_stale_temporaries(target: Path) -> list[Path]:
    """Delete temporaries of ``target`` left by processes that no longer run; returns them."""
    removed = []
    prefix = f".{target.name}{TEMP_MARKER}"
    with contextlib.suppress(OSError):
        for entry in os.scandir(target.parent):
            if not entry.name.startswith(prefix):
                continue
            match = _TEMP_PID.search(entry.name)
            if match is None or _pid_running(int(match.group(1))):
                continue
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


def save_file(
    path: str | os.PathLike[str],
    write: Callable[[IO[bytes]], object],
    kind: FileKind,
    *,
    force: bool = False,
    force_hint: str = "",
) -> Path:
    """Write a file through ``write(stream)``, atomically and only where it is safe.

    Args:
        path: the file the user named.
        write: writes the whole content to a binary stream.
        kind: what is written; an existing file is replaced only if ``kind`` recognises it.
        force: replace an existing regular file of any kind.
        force_hint: appended to a refusal, e.g. ``" (or pass --force)"``.

    Returns:
        The path written (the link's target when ``path`` is a symlink).

    Raises:
        SaveRefusedError: the path is a special file, a dangling link, or an existing file
            of another kind (without ``force``); nothing was written.
        OSError: the write itself failed; the old file (if any) is untouched.
    """
    path = Path(path)
    target, mode = _target(path, kind, force, force_hint)
    directory = target.parent
    remove_stale_temporaries(target)
    temp = directory / f".{target.name}{TEMP_MARKER}{os.getpid()}-{secrets.token_hex(4)}"
    fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temp, mode if mode is not None else 0o666 & ~_current_umask())
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise
    _fsync_directory(directory)
    return target


def save_bytes(
    path: str | os.PathLike[str],
    data: bytes,
    kind: FileKind,
    *,
    force: bool = False,
    force_hint: str = "",
) -> Path:
    """`save_file` for content already in memory."""
    return save_file(
        path, lambda stream: stream.write(data), kind, force=force, force_hint=force_hint
    )


def save_text(
    path: str | os.PathLike[str],
    text: str,
    kind: FileKind,
    *,
    force: bool = False,
    force_hint: str = "",
) -> Path:
    """`save_file` for UTF-8 text."""
    return save_bytes(path, text.encode("utf-8"), kind, force=force, force_hint=force_hint)


def _fsync_directory(directory: Path) -> None:
    """Persist the rename itself (POSIX); best effort where directories cannot be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def free_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if nothing is there, else the first free ``stem-1.ext``, ``stem-2.ext``…

    For a default output the user did not name: a command picks a free name (and says
    which) rather than replace a file next to the input.
    """
    path = Path(path)
    if not os.path.lexists(path):
        return path
    suffixes = "".join(path.suffixes)
    stem = path.name[: len(path.name) - len(suffixes)] if suffixes else path.name
    for number in range(1, 10_000):
        candidate = path.with_name(f"{stem}-{number}{suffixes}")
        if not os.path.lexists(candidate):
            return candidate
    raise SaveRefusedError(f"no free file name like {path} (tried {stem}-1 … {stem}-9999)")
