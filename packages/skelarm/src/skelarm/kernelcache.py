"""numba's on-disk cache, kept from serving code compiled against older callees.

numba keys a cached function by the source of its own file only. But the machine
code it caches holds its callees too — every kernel it calls, inlined or linked in —
so after a callee's file changes (an upgraded skelarm under an unchanged plugin, an
edit in a checkout, a merge), the caller's cache entry still loads, silently running
the old callee. `guard` closes that gap for skelarm's kernels: the cache stamp of
every file that defines kernels in the kernel or in an installed skelarm plugin (a
distribution with ``skelarm`` entry points) also carries one fingerprint of all those
files' contents, so a change to any of them makes numba recompile them all once.
Files of other code keep numba's own rule.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
from collections.abc import Iterable
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

__all__ = ["MARKERS", "fingerprint", "guard", "kernel_files"]

MARKERS = (
    b"@kernel",
    b"@_jit",
    b"njit(",
    b"@compiled_function",
    b"@inline_function",
    b"@inline_kernel",
    b"@intrinsic",
    b"@lazyjit.kernel",
    b"@lazyjit.inline_kernel",
)
"""A file with none of these defines no kernel (and a kernel's callees are kernels)."""

_guarded = False


def kernel_files() -> dict[str, bytes]:
    """{absolute path: contents} of the Python files that define kernels, in the
    ``skelarm`` package and in every package a ``skelarm`` entry point names: the same
    set in every process of one installation, whatever it imports."""
    roots = {"skelarm"}
    with contextlib.suppress(Exception):  # broken metadata: the plugins report it
        roots |= {ep.module.split(".")[0] for ep in entry_points(group="skelarm")}
    files: dict[str, bytes] = {}
    for root in sorted(roots):
        try:
            spec = importlib.util.find_spec(root)
        except (ImportError, ValueError):
            continue
        for location in (spec.submodule_search_locations or []) if spec else []:
            for path in sorted(Path(location).rglob("*.py")):
                try:
                    text = path.read_bytes()
                except OSError:
                    continue
                if any(marker in text for marker in MARKERS):
                    files[os.path.abspath(path)] = text
    return files


def fingerprint(files: Iterable[tuple[str, bytes]]) -> str:
    """One digest of ``(path, contents)`` pairs (order-independent)."""
    digest = hashlib.sha256()
    for path, text in sorted(files):
        digest.update(path.encode())
        digest.update(b"\0")
        digest.update(hashlib.sha256(text).digest())
    return digest.hexdigest()


def guard() -> None:
    """Make numba's cache stamp of each of `kernel_files` carry their `fingerprint`
    (once per process, after numba is imported; nothing happens with a numba whose
    cache internals differ, which then keeps its own rule)."""
    global _guarded
    if _guarded:
        return
    _guarded = True
    try:
        from numba.core import caching

        mixin: Any = caching._SourceFileBackedLocatorMixin
        original = mixin.get_source_stamp
    except (ImportError, AttributeError):
        return
    files = kernel_files()
    stamp_of_all = fingerprint(files.items())

    def get_source_stamp(self: Any) -> Any:
        stamp = original(self)
        if os.path.abspath(getattr(self, "_py_file", "")) in files:
            return (stamp, stamp_of_all)
        return stamp

    get_source_stamp.__doc__ = original.__doc__
    mixin.get_source_stamp = get_source_stamp
