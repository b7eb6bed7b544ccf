"""Build hook: put the example scenarios into the kernel's wheel and sdist.

The examples live once, at the repository root (``examples/``), where the README's
commands use them. A wheel built from the repository takes them from there; a wheel
built from the sdist takes the sdist's copy (``examples/`` beside this file). Only
what a scenario needs ships: the TOML files (scenarios, override files, study
files) and the recorded reference logs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

# Keep in step with `skelarm.examples.PATTERNS` (a test compares the built wheel).
PATTERNS = (
    "*.toml",
    "controllers/*.toml",
    "tasks/*.toml",
    "initial/*.toml",
    "robots/*.toml",
    "studies/*.toml",
    "data/*.sklog.npz",
)


class ExamplesHook(BuildHookInterface):  # type: ignore[type-arg]
    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if version == "editable":  # a checkout reads the repository's examples/ directly
            return
        root = Path(self.root)
        source = root / "examples"
        if not source.is_dir():
            source = root.parent.parent / "examples"
        if not (source / "reach.toml").is_file():
            raise FileNotFoundError(f"the example scenarios are not at {source}")
        target = "examples" if self.target_name == "sdist" else "skelarm/examples"
        for pattern in PATTERNS:
            for path in sorted(source.glob(pattern)):
                build_data["force_include"][str(path)] = f"{target}/{path.relative_to(source)}"
