"""Whether Qt's X11 platform plugin can load, checked before any `QApplication` exists.

Qt's xcb plugin needs system libraries that a pip-installed PySide6 does not bring
(``libxcb-cursor0`` is the usual one since Qt 6.5). Without them Qt prints "could not
load the Qt platform plugin … Reinstalling the application may fix this problem" and
aborts (exit 134) — the user reinstalls skelarm and nothing changes.
`missing_xcb_libraries` loads the plugin the way Qt would and names what is missing,
so the windows can say which system package to install and exit 2 instead.
A ``DISPLAY`` that is set but does not answer (an X server that stopped, a stale
``DISPLAY`` in an SSH session) makes Qt abort the same way; `can_connect` asks the X
server first.
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

__all__ = [
    "can_connect",
    "missing_xcb_libraries",
    "package_of",
    "release_probe",
    "uses_xcb",
    "x_display_problem",
    "xcb_plugin",
    "xcb_problem",
]

_PACKAGES = {  # Debian/Ubuntu names that the general rule below does not produce
    "libglib-2.0.so.0": "libglib2.0-0",
    "libGL.so.1": "libgl1",
    "libEGL.so.1": "libegl1",
    "libOpenGL.so.0": "libopengl0",
    "libX11.so.6": "libx11-6",
}


def package_of(soname: str) -> str:
    """The Debian/Ubuntu package that ships ``soname`` (by the library packaging rule:
    ``libxcb-cursor.so.0`` → ``libxcb-cursor0``, ``libxkbcommon-x11.so.0`` →
    ``libxkbcommon-x11-0``)."""
    if soname in _PACKAGES:
        return _PACKAGES[soname]
    match = re.fullmatch(r"(lib.+?)\.so\.(\d+)(?:\..*)?", soname)
    if match is None:
        return soname
    name, major = match.group(1).lower(), match.group(2)
    return f"{name}-{major}" if name[-1].isdigit() else f"{name}{major}"


def uses_xcb() -> bool:
    """Whether a window would open through Qt's xcb plugin: Linux, ``QT_QPA_PLATFORM``
    unset (or ``xcb``) and an X display without a Wayland session."""
    if not sys.platform.startswith("linux"):
        return False
    chosen = os.environ.get("QT_QPA_PLATFORM", "")
    if chosen:
        return chosen.split(":", 1)[0] == "xcb"
    return bool(os.environ.get("DISPLAY")) and not os.environ.get("WAYLAND_DISPLAY")


def xcb_plugin() -> Path | None:
    """The ``libqxcb.so`` Qt would load: from ``QT_QPA_PLATFORM_PLUGIN_PATH`` first, then
    PySide6's own plugins; None when there is none."""
    folders = [Path(p) for p in os.environ.get("QT_QPA_PLATFORM_PLUGIN_PATH", "").split(":") if p]
    try:
        from PySide6.QtCore import QLibraryInfo

        plugins = QLibraryInfo.path(QLibraryInfo.LibraryPath.PluginsPath)
        folders.append(Path(plugins) / "platforms")
    except ImportError:  # pragma: no cover - PySide6 is a dependency
        pass
    for folder in folders:
        candidate = folder / "libqxcb.so"
        if candidate.is_file():
            return candidate
    return None


def missing_xcb_libraries(plugin: Path) -> list[str]:
    """The shared libraries ``plugin`` (or the libraries it needs) cannot find; empty
    when it loads. All of them when ``ldd`` is there to list them, else the first."""
    try:
        ctypes.CDLL(str(plugin))
    except OSError as exc:
        first = re.match(r"([^:\s]+\.so[.\d]*): cannot open shared object", str(exc))
        found = _ldd_missing(plugin)
        if found:
            return found
        return [first.group(1)] if first else [str(exc)]
    return []


def _ldd_missing(plugin: Path) -> list[str]:
    ldd = shutil.which("ldd")
    if ldd is None:
        return []
    try:
        out = subprocess.run(
            [ldd, str(plugin)], capture_output=True, text=True, timeout=20, check=False
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return sorted(set(re.findall(r"^\s*(\S+) => not found", out, flags=re.MULTILINE)))


def xcb_problem(prog: str = "skelarm-gui") -> str | None:
    """A message naming the missing system libraries and the packages to install, when a
    window would open through Qt's xcb plugin and that plugin cannot load; else None."""
    if not uses_xcb():
        return None
    plugin = xcb_plugin()
    if plugin is None:
        return None  # not a PySide6 layout we know: let Qt speak
    missing = missing_xcb_libraries(plugin)
    if not missing:
        return None
    packages = " ".join(dict.fromkeys(package_of(name) for name in missing))
    return (
        f"{prog}: the windows cannot open: Qt's X11 (xcb) platform plugin needs system "
        f"libraries that are not installed: {', '.join(missing)}.\n"
        f"Install them (Debian/Ubuntu): sudo apt-get install {packages}\n"
        "(elsewhere: the packages that provide those files; reinstalling skelarm does "
        "not help.)\n"
        "Without a window:\n"
        "  skelarm run SCENARIO.toml                      # simulate and print the metrics\n"
        "  skelarm-gui play run.sklog.npz --export run.mp4  # a video of a log\n"
        "  QT_QPA_PLATFORM=offscreen skelarm-gui ...      # the window drawn off screen"
    )


_HELD: list[tuple[ctypes.CDLL, int]] = []
"""Successful probe connections, open until Qt has its own (`release_probe`)."""


def can_connect(display: str) -> bool | None:
    """Whether the X server of ``display`` accepts a connection (libxcb's own
    ``xcb_connect``, as Qt's plugin uses); None when libxcb cannot be loaded.

    A connection that works is kept open until `release_probe`: closed just before Qt
    opened its own, it made Qt's fail ("could not connect to display", then Qt's
    abort) in about half the starts on a loaded machine under Xvfb.
    """
    try:
        xcb = ctypes.CDLL("libxcb.so.1")
    except OSError:
        return None
    xcb.xcb_connect.restype = ctypes.c_void_p
    xcb.xcb_connect.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
    xcb.xcb_connection_has_error.argtypes = [ctypes.c_void_p]
    xcb.xcb_disconnect.argtypes = [ctypes.c_void_p]
    connection = xcb.xcb_connect(display.encode(), None)
    if int(xcb.xcb_connection_has_error(connection)) != 0:
        xcb.xcb_disconnect(connection)
        return False
    _HELD.append((xcb, connection))
    return True


def release_probe() -> None:
    """Close the connections `can_connect` kept (once Qt is connected)."""
    while _HELD:
        xcb, connection = _HELD.pop()
        xcb.xcb_disconnect(connection)


def x_display_problem(prog: str = "skelarm-gui") -> str | None:
    """A message when a window would open on an X display that does not answer; else None."""
    display = os.environ.get("DISPLAY", "")
    if not uses_xcb() or not display or can_connect(display) is not False:
        return None
    return (
        f"{prog}: cannot connect to the X display {display!r}: DISPLAY is set, but no X "
        "server accepts a connection there (it is not running, or refuses this user).\n"
        "Start it, fix DISPLAY, or over SSH log in again with `ssh -X`.\n"
        "Without a window:\n"
        "  skelarm run SCENARIO.toml                      # simulate and print the metrics\n"
        "  skelarm-gui play run.sklog.npz --export run.mp4  # a video of a log\n"
        "  QT_QPA_PLATFORM=offscreen skelarm-gui ...      # the window drawn off screen"
    )
