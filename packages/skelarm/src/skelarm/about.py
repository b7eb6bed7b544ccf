"""What ``skelarm --version`` prints: the kernel's version and every installed plugin's.

Read from package metadata only (the ``skelarm`` entry-point group), so answering
loads no plugin and compiles nothing.
"""

from __future__ import annotations

import importlib.metadata

__all__ = ["installed_plugins", "version_text"]


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def installed_plugins() -> list[tuple[str, str, str]]:
    """``(distribution, version, entry-point name)`` of every installed plugin, sorted."""
    rows = set()
    for entry in importlib.metadata.entry_points(group="skelarm"):
        dist = entry.dist
        name = dist.name if dist is not None else "?"
        version = dist.version if dist is not None else "unknown"
        rows.add((name, version, entry.name))
    return sorted(rows)


def version_text() -> str:
    """``skelarm X.Y.Z`` then one line per installed plugin (distribution, version, name)."""
    lines = [f"skelarm {_version('skelarm')}"]
    plugins = installed_plugins()
    if plugins:
        lines.append("plugins:")
        width = max(len(name) for name, _, _ in plugins)
        lines += [f"  {name:<{width}}  {version}  ({entry})" for name, version, entry in plugins]
    else:
        lines.append("plugins: none installed")
    return "\n".join(lines)
