"""The example scenarios that ship with skelarm, by name.

The kernel's wheel carries the repository's ``examples/`` scenario files (the TOML
files, the override files under ``controllers/`` and ``tasks/``, the study files
under ``studies/`` (for ``skelarm study``, from skelarm-study) and the recorded
reference logs under ``data/``), so a script or a pip user can run them without a
checkout::

    from skelarm import load_scenario, run_scenario
    from skelarm.examples import example_path

    log = run_scenario(load_scenario(example_path("reach.toml")))

``skelarm examples`` lists them and ``skelarm examples --copy DIR`` copies them out
to edit. Names are paths relative to the examples directory, with ``/`` separators
(``"reach.toml"``, ``"controllers/mpc.toml"``).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PATTERNS", "example_names", "example_path", "examples_dir"]

PATTERNS = (
    "*.toml",
    "controllers/*.toml",
    "tasks/*.toml",
    "initial/*.toml",
    "robots/*.toml",
    "studies/*.toml",
    "data/*.sklog.npz",
)
"""Which files of the examples directory are examples (the build hook ships the same)."""

_HERE = Path(__file__).resolve().parent


def examples_dir() -> Path:
    """The directory holding the examples.

    Inside an installed wheel that is this package's directory; in a source checkout
    (an editable install, where the wheel's copy does not exist) it is the
    repository's ``examples/``, the one the README's commands use.
    """
    if (_HERE / "reach.toml").is_file():
        return _HERE
    checkout = _HERE.parents[4] / "examples"
    if (checkout / "reach.toml").is_file():
        return checkout
    raise FileNotFoundError(
        f"no example scenarios next to {_HERE}: this skelarm installation is incomplete"
    )


def example_names() -> tuple[str, ...]:
    """Every example's name (its path under `examples_dir`, ``/``-separated), sorted."""
    root = examples_dir()
    names = {path.relative_to(root).as_posix() for p in PATTERNS for path in root.glob(p)}
    return tuple(sorted(names))


def example_path(name: str) -> Path:
    """The path of the example ``name`` (e.g. ``"reach.toml"``, ``"controllers/mpc.toml"``).

    Raises:
        KeyError: no example has that name; the message lists the valid names.
    """
    names = example_names()
    if name not in names:
        raise KeyError(f"no example named {name!r}; the examples are: {', '.join(names)}")
    return examples_dir() / name
