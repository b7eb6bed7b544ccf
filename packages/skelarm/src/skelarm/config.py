"""Reading config files: one cattrs converter, `ConfigError` with key paths.

Every table of a scenario file is structured into a frozen attrs class through the
same converter (`structure`). The field types below (`Finite`, `Positive`, …) carry
the validation, so a wrong value is reported at its own key path, and *every*
problem of a file is collected before the error is raised.

Plugins use the same machinery for their own tables: declare an attrs class whose
fields use these types and call ``structure(table, MyParams, path=("controller",))``.
"""

from __future__ import annotations

import functools
import math
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NewType, TypeVar

import attrs
import cattrs
import numpy as np
from cattrs.errors import (
    ClassValidationError,
    ForbiddenExtraKeysError,
    IterableValidationError,
    IterableValidationNote,
)

from skelarm import tomlio
from skelarm.model import ArmModel, Skeleton

__all__ = [
    "INTEGRATORS",
    "LIMIT_MODELS",
    "MAX_DEPTH",
    "MAX_LENGTH",
    "MAX_LINKS",
    "MAX_LOG_VALUES",
    "MAX_PROBLEMS",
    "MAX_STEPS",
    "ConfigError",
    "Finite",
    "Gain",
    "InitialConfig",
    "IntegratorName",
    "LimitModel",
    "LinkConfig",
    "NonNegative",
    "Positive",
    "PositiveGain",
    "Problem",
    "SimulatorConfig",
    "SkeletonConfig",
    "Vec2",
    "apply_initial_config",
    "converter",
    "expand_gain",
    "format_path",
    "load_toml",
    "nesting_error",
    "run_length_problems",
    "skeleton_from_config",
    "structure",
    "values_per_step",
]

KeyPath = tuple[str | int, ...]

SECTIONS = ("skeleton", "initial", "task", "simulator", "controller")
"""The top-level tables of a scenario file."""

INJECTED_CONTROLLER_KEYS = ("dt", "gravity", "friction")
"""Keys the kernel copies from ``[simulator]`` into every controller's params."""

# Bounds that keep a config from exhausting memory or time before anything runs. Each
# is far beyond any real arm or run, and each is reported as a `Problem` at its key.
MAX_STEPS = 2_000_000
"""Most integration steps in one run (``duration / dt``): 4000 s at dt = 2 ms."""
MAX_LOG_VALUES = 100_000_000
"""Most numbers one run may record (frames × values per frame, about 800 MB)."""
MAX_LINKS = 1000
"""Most links in ``[skeleton]``."""
MAX_LENGTH = 1000.0
"""Longest link or base (m); lengths beyond it break the solvers' tolerances."""
MAX_DEPTH = 32
"""Deepest nesting of tables and arrays in a config or log metadata."""
MAX_PROBLEMS = 100
"""Most problems one `ConfigError` keeps; the rest are counted (``ConfigError.more``)."""


# --------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------
def format_path(path: KeyPath) -> str:
    """Render a key path the way a TOML user reads it.

    ``("skeleton", "link", 1, "mass")`` → ``[skeleton.link][1].mass``;
    ``("initial", "q")`` → ``[initial].q``; ``("base_length",)`` → ``base_length``.
    """
    if not path:
        return "(file)"
    if len(path) == 1 and path[0] in SECTIONS:
        return f"[{path[0]}]"
    # A path ending in an index names a table (``[skeleton.link][1]``); otherwise the
    # last name is a key inside the table given by everything before it.
    head: KeyPath
    tail: KeyPath
    if isinstance(path[-1], int):
        head, tail = path, ()
    else:
        last_name = max(i for i, p in enumerate(path) if isinstance(p, str))
        head, tail = path[:last_name], path[last_name:]
    out, names = "", []
    for token in head:
        if isinstance(token, str):
            names.append(token)
        else:
            if names:
                out += "[" + ".".join(names) + "]"
                names = []
            out += f"[{token}]"
    if names:
        out += "[" + ".".join(names) + "]"
    for i, token in enumerate(tail):
        if isinstance(token, str):
            out += f".{token}" if (out or i) else token
        else:
            out += f"[{token}]"
    return out


@attrs.frozen
class Problem:
    """One thing wrong with a config: where (key path) and what; ``source`` names the
    file when it is not the error's own (e.g. an override file)."""

    path: KeyPath
    message: str
    source: str | None = None

    def __str__(self) -> str:
        return f"{format_path(self.path)} {self.message}"


class ConfigError(ValueError):
    """A config file (or mapping) is malformed. Lists every problem found.

    ``str(error)`` gives one line per problem, each prefixed with the source file:
    ``reach.toml: [skeleton.link][1].mass must be >= 0, got -1.0``.
    """

    def __init__(
        self, problems: Iterable[Problem] | str, source: str | None = None, *, more: int = 0
    ):
        if isinstance(problems, str):
            problems = [Problem((), problems)]
        problems = list(problems)
        # Keep the first `MAX_PROBLEMS`; the rest are only counted (``more``).
        self.more = more + max(0, len(problems) - MAX_PROBLEMS)
        self.problems: tuple[Problem, ...] = tuple(problems[:MAX_PROBLEMS])
        self.source = source
        super().__init__(str(self))

    def __str__(self) -> str:
        lines = []
        for problem in self.problems:
            source = problem.source or self.source
            text = str(problem) if problem.path else problem.message
            lines.append(f"{source}: {text}" if source else text)
        if self.more:
            prefix = f"{self.source}: " if self.source else ""
            lines.append(f"{prefix}... and {self.more} more problems (fix the ones above first)")
        return "\n".join(lines)

    def with_source(self, source: str | None) -> ConfigError:
        """The same problems, attributed to ``source`` (unless already attributed)."""
        if self.source or not source:
            return self
        return ConfigError(self.problems, source, more=self.more)

    def under(self, prefix: KeyPath) -> ConfigError:
        """The same problems with their key paths nested under ``prefix``."""
        return ConfigError(
            [Problem(prefix + p.path, p.message, p.source) for p in self.problems],
            self.source,
            more=self.more,
        )


class _ValueProblem(ValueError):
    """Raised by a field hook; its text is the user-facing message."""


def _describe(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


# --------------------------------------------------------------------------------------
# Field types and the converter
# --------------------------------------------------------------------------------------
Finite = NewType("Finite", float)
"""A finite real number (int or float in TOML; not a bool, not a string, not NaN)."""
Positive = NewType("Positive", float)
"""A finite number > 0."""
NonNegative = NewType("NonNegative", float)
"""A finite number >= 0."""
Vec2 = NewType("Vec2", tuple)
"""Two finite numbers ``[x, y]``."""
Gain = NewType("Gain", object)
"""A non-negative gain: one number for every joint, or a list with one per joint."""
PositiveGain = NewType("PositiveGain", object)
"""A `Gain` whose values are all > 0 (a bound such as a torque limit)."""
FiniteList = NewType("FiniteList", tuple)
"""A list of finite numbers."""
IntegratorName = NewType("IntegratorName", str)
"""One of `INTEGRATORS`."""
LimitModel = NewType("LimitModel", str)
"""One of `LIMIT_MODELS`."""

INTEGRATORS = ("semi_implicit_euler", "rk4")
"""``[simulator].integrator`` values (`skelarm.integrators` implements them)."""
LIMIT_MODELS = ("clamp", "constraint")
"""``[simulator].limits`` values: how an enforced joint limit acts."""


def _is_finite(value: int | float) -> bool:
    """`math.isfinite`, an int too large for a float (TOML integers have no bound)
    counting as not finite instead of raising OverflowError."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _shown(value: Any) -> str:
    """A value for a message: an int of hundreds of digits by its size."""
    if type(value) is int and not _is_finite(value):
        return f"an integer of {len(str(abs(value)))} digits (beyond a float's range)"
    return repr(value)


def _finite(value: Any, _: Any = None) -> float:
    if type(value) is float and math.isfinite(value):
        return value  # the usual case, exact type only: float() of a float is itself
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _ValueProblem(f"must be a number, got {_describe(value)}")
    if not _is_finite(value):
        raise _ValueProblem(f"must be finite, got {_shown(value)}")
    return float(value)


def _positive(value: Any, _: Any = None) -> float:
    number = _finite(value)
    if number <= 0:
        raise _ValueProblem(f"must be > 0, got {number!r}")
    return number


def _non_negative(value: Any, _: Any = None) -> float:
    number = _finite(value)
    if number < 0:
        raise _ValueProblem(f"must be >= 0, got {number!r}")
    return number


_NUMBER_TYPES = frozenset({int, float})


def _finite_list(value: Any, _: Any = None) -> tuple[float, ...]:
    # The usual case first, with exact type tests only (a study parses a few lists
    # per variant; the ABC checks below cost most of such a list's parse): a list or
    # tuple of finite ints and floats, which the general path accepts as the same.
    kind = type(value)
    if (
        (kind is list or kind is tuple)
        and _NUMBER_TYPES.issuperset(map(type, value))
        and all(map(_is_finite, value))
    ):
        return tuple(map(float, value))
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence):
        raise _ValueProblem(f"must be a list of numbers, got {_describe(value)}")
    bad = [i for i, v in enumerate(value) if isinstance(v, bool) or not isinstance(v, int | float)]
    if bad:
        raise _ValueProblem(
            f"must be a list of numbers, item {bad[0]} is {_describe(value[bad[0]])}"
        )
    if not all(_is_finite(v) for v in value):
        shown = ", ".join(_shown(v) for v in value)
        raise _ValueProblem(f"must contain only finite numbers, got [{shown}]")
    return tuple(float(v) for v in value)


def _vec2(value: Any, _: Any = None) -> tuple[float, float]:
    items = _finite_list(value)
    if len(items) != 2:
        raise _ValueProblem(f"must be two numbers [x, y], got {list(value)!r}")
    return items[0], items[1]


def _gain(value: Any, _: Any = None) -> float | tuple[float, ...]:
    if type(value) is float:  # the usual case first: no ABC check (a study parses two a run)
        return _non_negative(value)
    if isinstance(value, Sequence) and not isinstance(value, str | bytes):
        items = _finite_list(value)
        if any(v < 0 for v in items):
            raise _ValueProblem(f"must be >= 0, got {list(items)!r}")
        return items
    return _non_negative(value)


def _positive_gain(value: Any, _: Any = None) -> float | tuple[float, ...]:
    if type(value) is float:
        return _positive(value)
    if isinstance(value, Sequence) and not isinstance(value, str | bytes):
        items = _finite_list(value)
        if any(v <= 0 for v in items):
            raise _ValueProblem(f"must be > 0, got {list(items)!r}")
        return items
    return _positive(value)


def _strict_bool(value: Any, _: Any = None) -> bool:
    if not isinstance(value, bool):
        raise _ValueProblem(f"must be true or false, got {_describe(value)}")
    return value


def _strict_str(value: Any, _: Any = None) -> str:
    if not isinstance(value, str):
        raise _ValueProblem(f"must be a string, got {_describe(value)}")
    return value


def _strict_int(value: Any, _: Any = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _ValueProblem(f"must be an integer, got {_describe(value)}")
    return value


def _one_of(names: tuple[str, ...]) -> Any:
    def hook(value: Any, _: Any = None) -> str:
        if not isinstance(value, str) or value not in names:
            valid = ", ".join(repr(name) for name in names)
            raise _ValueProblem(f"must be one of {valid}, got {_describe(value)}")
        return value

    return hook


def _make_converter() -> cattrs.Converter:
    conv = cattrs.Converter(detailed_validation=True, forbid_extra_keys=True)
    for tp, hook in [
        (Finite, _finite),
        (Positive, _positive),
        (NonNegative, _non_negative),
        (Vec2, _vec2),
        (Gain, _gain),
        (PositiveGain, _positive_gain),
        (FiniteList, _finite_list),
        (IntegratorName, _one_of(INTEGRATORS)),
        (LimitModel, _one_of(LIMIT_MODELS)),
        (float, _finite),
        (bool, _strict_bool),
        (str, _strict_str),
        (int, _strict_int),
    ]:
        conv.register_structure_hook(tp, hook)
    conv.register_structure_hook_factory(_is_optional, functools.partial(_optional_hook, conv))
    return conv


def _is_optional(tp: Any) -> bool:
    """Whether ``tp`` is ``X | None`` (`typing.Optional`), as cattrs tells it."""
    if typing.get_origin(tp) not in (typing.Union, types.UnionType):
        return False
    args = typing.get_args(tp)
    return len(args) == 2 and type(None) in args


def _optional_hook(conv: cattrs.Converter, union: Any) -> Any:
    """The hook of ``X | None``: None as it is, anything else by X's hook, as cattrs's
    own optional hook does, with X's hook looked up once (when the class using the type
    is first structured, as cattrs looks up the hooks of its other fields) instead of
    on every call (a study structures a few optional fields a run)."""
    args = union.__args__
    other = args[0] if args[1] is type(None) else args[1]
    hook = conv.get_structure_hook(other)

    def structure_optional(value: Any, _: Any = None) -> Any:
        return None if value is None else hook(value, other)

    return structure_optional


converter = _make_converter()
"""The one cattrs converter every config table goes through."""

T = TypeVar("T")


def _problems_from(exc: BaseException, path: KeyPath) -> list[Problem]:
    """Flatten a cattrs validation tree into `Problem`s with key paths."""
    if isinstance(exc, IterableValidationError | ClassValidationError):
        problems: list[Problem] = []
        with_notes, without = exc.group_exceptions()
        for sub, note in with_notes:
            step: str | int = note.index if isinstance(note, IterableValidationNote) else note.name
            problems += _problems_from(sub, (*path, step))
        for sub in without:
            problems += _problems_from(sub, path)
        return problems
    if isinstance(exc, ConfigError):
        return [Problem(path + p.path, p.message, p.source) for p in exc.problems]
    if isinstance(exc, ForbiddenExtraKeysError):
        names = ", ".join(repr(k) for k in sorted(exc.extra_fields))
        valid = ""
        if exc.cl is not None and attrs.has(exc.cl):
            # Keys the kernel injects into [controller] params are not the user's to set.
            hidden = INJECTED_CONTROLLER_KEYS if path[:1] == ("controller",) else ()
            allowed = [a.name for a in attrs.fields(exc.cl) if a.name not in hidden]
            valid = " (valid keys: " + ", ".join(allowed) + ")"
        plural = "keys" if len(exc.extra_fields) > 1 else "key"
        return [Problem(path, f"has unknown {plural} {names}{valid}")]
    if isinstance(exc, KeyError):
        return [Problem(path, "is required")]
    if isinstance(exc, _ValueProblem):
        return [Problem(path, str(exc))]
    if isinstance(exc, AttributeError | TypeError) and not path:
        return [Problem(path, f"must be a table, got {exc}")]
    if isinstance(exc, AttributeError) and "items" in str(exc):
        return [Problem(path, "must be a table")]
    if isinstance(exc, TypeError | ValueError):
        return [Problem(path, f"is invalid: {exc}")]
    raise exc


def structure(data: Any, cls: type[T], *, path: KeyPath = (), source: str | None = None) -> T:
    """Structure ``data`` into ``cls`` through the shared converter.

    Raises `ConfigError` naming every bad key under ``path``.
    """
    if attrs.has(cls) and not isinstance(data, Mapping):
        raise ConfigError([Problem(path, f"must be a table, got {_describe(data)}")], source)
    try:
        return converter.structure(data, cls)
    except (ClassValidationError, IterableValidationError, _ValueProblem, ConfigError) as exc:
        raise ConfigError(_problems_from(exc, path), source) from None


def expand_gain(
    value: Gain | PositiveGain | float | Sequence[float], n: int, path: KeyPath
) -> np.ndarray:
    """A scalar or per-joint gain as an array of shape (n,); a wrong length is a `ConfigError`."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return np.array([float(array)] * n)  # as np.full, in a third of its time
    if array.shape != (n,):
        raise ConfigError(
            [Problem(path, f"needs one value or {n} (one per joint), got {array.shape[0]}")]
        )
    return array.copy()


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing file or a syntax error is a `ConfigError` naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            data = tomllib.load(handle)
    except RecursionError:
        raise ConfigError(
            f"nests arrays or tables too deeply (at most {MAX_DEPTH} levels)", str(path)
        ) from None
    except FileNotFoundError:
        raise ConfigError("file not found", str(path)) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, expected a TOML file", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"is not valid TOML: {exc}", str(path)) from None
    except UnicodeDecodeError:
        raise ConfigError("is not valid TOML: not UTF-8 text", str(path)) from None
    deep = nesting_error(data, str(path))
    if deep is not None:
        raise deep
    return data


def nesting_error(data: Any, source: str | None = None) -> ConfigError | None:
    """A `ConfigError` naming the first key path of ``data`` nested more than `MAX_DEPTH`
    tables/arrays deep, or None (iterative: any depth is checked without recursion)."""
    deep = tomlio.too_deep(data, MAX_DEPTH)
    if deep is None:
        return None
    return ConfigError(
        [Problem(deep, f"nests more than {MAX_DEPTH} levels of arrays or tables")], source
    )


# --------------------------------------------------------------------------------------
# Robot tables
# --------------------------------------------------------------------------------------
@attrs.frozen
class LinkConfig:
    """One ``[[skeleton.link]]``: length (m), mass (kg), inertia about the COM (kg·m²),
    COM offset in the link frame (m), joint limits (deg), optional initial angle (deg)."""

    length: Positive
    mass: NonNegative
    inertia: NonNegative
    com: Vec2 = Vec2((0.0, 0.0))
    limits: Vec2 = Vec2((-180.0, 180.0))
    q0: Finite | None = None


@attrs.frozen
class SkeletonConfig:
    """The ``[skeleton]`` table."""

    link: list[LinkConfig]
    base_length: NonNegative = NonNegative(0.0)


@attrs.frozen
class InitialConfig:
    """The ``[initial]`` table: joint angles (deg) and velocities (deg/s)."""

    q: FiniteList | None = None
    dq: FiniteList | None = None


@attrs.frozen
class SimulatorConfig:
    """The ``[simulator]`` table: step (s), hard stops, gravity (m/s²), viscous friction,
    an optional run length (s) that differs from the task's duration, the integrator
    and how enforced limits act (`skelarm.integrators`)."""

    dt: Positive = Positive(0.002)
    enforce_limits: bool = True
    gravity: Vec2 = Vec2((0.0, 0.0))
    friction: Gain = Gain(0.0)
    duration: Positive | None = None
    integrator: IntegratorName = IntegratorName("semi_implicit_euler")
    limits: LimitModel = LimitModel("clamp")


# Aliases accepted in a link table: alias -> (canonical key, index in the pair)
_LINK_ALIASES = {"rgx": ("com", 0), "rgy": ("com", 1), "qmin": ("limits", 0), "qmax": ("limits", 1)}
_LINK_DEFAULTS = {"com": [0.0, 0.0], "limits": [-180.0, 180.0]}


def _canonical_link(raw: Any, path: KeyPath, problems: list[Problem]) -> Any:
    if not isinstance(raw, Mapping):
        problems.append(Problem(path, f"must be a table, got {_describe(raw)}"))
        return {}
    link = dict(raw)
    for alias, (key, index) in _LINK_ALIASES.items():
        if alias not in link:
            continue
        if key in raw:
            problems.append(Problem((*path, alias), f"conflicts with '{key}': give one of them"))
            link.pop(alias)
            continue
        pair = link.get(key)
        if not isinstance(pair, list):
            pair = list(_LINK_DEFAULTS[key])
        pair[index] = link.pop(alias)
        link[key] = pair
    limits = link.get("limits")
    if (
        isinstance(limits, list)
        and len(limits) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in limits)
        and limits[0] >= limits[1]
    ):
        problems.append(
            Problem((*path, "limits"), f"must have min < max, got [{limits[0]}, {limits[1]}]")
        )
    return link


def _skeleton_table(config: Mapping[str, Any]) -> tuple[Any, KeyPath]:
    if "skeleton" in config:
        return config["skeleton"], ("skeleton",)
    if "link" in config:  # the legacy flat layout
        return {k: config[k] for k in ("base_length", "link") if k in config}, ()
    raise ConfigError(
        [Problem(("skeleton",), "is required (a [skeleton] table with [[skeleton.link]] entries)")]
    )


def _outermost(problems: list[Problem]) -> list[Problem]:
    """Drop problems nested under (or equal to) a path already reported: one cause, one line."""
    # A set of reported paths, so each problem costs its depth, not the number kept.
    kept: list[Problem] = []
    reported: set[KeyPath] = set()
    for problem in problems:
        path = problem.path
        if not any(path[:depth] in reported for depth in range(len(path) + 1)):
            kept.append(problem)
            reported.add(path)
    return kept


def skeleton_config(config: Mapping[str, Any], *, source: str | None = None) -> SkeletonConfig:
    """Validate the robot table of a config; all problems in one `ConfigError`."""
    try:
        table, path = _skeleton_table(config)
    except ConfigError as exc:
        raise exc.with_source(source) from None
    problems: list[Problem] = []
    if isinstance(table, Mapping):
        table = dict(table)
        links = table.get("link")
        if isinstance(links, list) and len(links) > MAX_LINKS:
            # Checked before anything per link: a huge list is one problem, found at once.
            raise ConfigError(
                [Problem((*path, "link"), f"has {len(links)} links, at most {MAX_LINKS} allowed")],
                source,
            )
        if isinstance(links, list):
            table["link"] = [
                _canonical_link(link, (*path, "link", i), problems) for i, link in enumerate(links)
            ]
        elif links is not None:
            problems.append(
                Problem((*path, "link"), "must be an array of tables ([[skeleton.link]])")
            )
            table.pop("link")
    parsed: SkeletonConfig | None = None
    try:
        parsed = structure(table, SkeletonConfig, path=path)
    except ConfigError as exc:
        problems += exc.problems
    if parsed is not None and not parsed.link:
        problems.append(Problem((*path, "link"), "must list at least one link"))
    if parsed is not None:
        problems += _physical_problems(parsed, path)
    if problems:
        raise ConfigError(_outermost(problems), source)
    assert parsed is not None
    return parsed


def _physical_problems(parsed: SkeletonConfig, path: KeyPath) -> list[Problem]:
    """What the types cannot say: sizes the solvers handle, a mass matrix that inverts."""
    problems = []
    if parsed.base_length > MAX_LENGTH:
        problems.append(
            Problem(
                (*path, "base_length"), f"must be <= {MAX_LENGTH:g} m, got {parsed.base_length!r}"
            )
        )
    for i, link in enumerate(parsed.link):
        where = (*path, "link", i)
        if link.length > MAX_LENGTH:
            problems.append(
                Problem((*where, "length"), f"must be <= {MAX_LENGTH:g} m, got {link.length!r}")
            )
        if link.mass == 0 and link.inertia == 0:
            # Nothing for the joint to accelerate: the mass matrix would be singular.
            problems.append(
                Problem(where, "has zero mass and zero inertia; give it a mass or an inertia > 0")
            )
    return problems


def run_length_problems(
    duration: Any,
    dt: Any,
    values_per_step: int,
    *,
    duration_path: KeyPath,
    dt_path: KeyPath,
) -> list[Problem]:
    """Whether a run of ``duration`` s at step ``dt`` s is one skelarm will simulate.

    The one bound on run length, used by scenario loading, overrides and re-runs: at
    least one step shorter than the run, at most `MAX_STEPS` steps, and at most
    `MAX_LOG_VALUES` recorded numbers (``values_per_step`` per frame). Values that are
    not positive finite numbers are left to the type checks (no problem here).
    """
    if (
        type(duration) is float
        and type(dt) is float
        and math.isfinite(duration)
        and 0.0 < dt < duration
        and duration / dt * max(values_per_step, 1) <= MAX_LOG_VALUES
        and duration / dt <= MAX_STEPS
    ):
        return []  # the usual case, exact types only (a study checks three runs' worth a run)
    numbers = []
    for value in (duration, dt):
        if isinstance(value, bool) or not isinstance(value, int | float):
            return []
        if not (_is_finite(value) and value > 0):
            return []
        numbers.append(float(value))
    duration, dt = numbers
    if dt >= duration:
        return [
            Problem(dt_path, f"must be smaller than the run duration ({duration!r} s), got {dt!r}")
        ]
    steps = duration / dt
    if steps > MAX_STEPS:
        return [
            Problem(
                duration_path,
                f"is {duration:g} s at dt = {dt:g} s, {steps:.3g} steps; at most "
                f"{MAX_STEPS:,} steps per run (shorten the run or raise dt)",
            )
        ]
    if steps * max(values_per_step, 1) > MAX_LOG_VALUES:
        return [
            Problem(
                duration_path,
                f"is {duration:g} s at dt = {dt:g} s: the log would hold "
                f"{steps * values_per_step:.3g} numbers, at most {MAX_LOG_VALUES:,}",
            )
        ]
    return []


def values_per_step(num_joints: int) -> int:
    """Numbers a run records per frame, estimated: time, q, dq, tau, tip and as many again
    for a controller's own channels (references, errors)."""
    return 2 * (1 + 3 * num_joints + 2)


def model_from_config(parsed: SkeletonConfig) -> ArmModel:
    """The `ArmModel` of a validated ``[skeleton]`` table (degrees → radians)."""
    links = parsed.link
    return ArmModel(
        base_length=parsed.base_length,
        lengths=[link.length for link in links],
        masses=[link.mass for link in links],
        inertias=[link.inertia for link in links],
        com=[link.com for link in links],
        limits=np.deg2rad([link.limits for link in links]),
    )


def initial_config(
    config: Mapping[str, Any], num_joints: int, *, source: str | None = None
) -> InitialConfig:
    """Validate the ``[initial]`` table against the joint count."""
    parsed = structure(config.get("initial", {}), InitialConfig, path=("initial",), source=source)
    problems = [
        Problem(("initial", key), f"needs {num_joints} values (one per joint), got {len(values)}")
        for key, values in (("q", parsed.q), ("dq", parsed.dq))
        if values is not None and len(values) != num_joints
    ]
    if problems:
        raise ConfigError(problems, source)
    return parsed


def apply_initial_config(
    skeleton: Skeleton, config: Mapping[str, Any], *, source: str | None = None
) -> None:
    """Pose ``skeleton`` from a config's ``[initial]`` table (degrees), clamping into limits."""
    initial = initial_config(config, skeleton.num_joints, source=source)
    if initial.q is not None:
        skeleton.set_pose(np.deg2rad(initial.q), source=f"{source or 'config'}: [initial].q")
    if initial.dq is not None:
        skeleton.dq = np.deg2rad(initial.dq)


def skeleton_from_config(config: Mapping[str, Any], *, source: str | None = None) -> Skeleton:
    """Build a posed `Skeleton` from ``[skeleton]`` (or the legacy layout) and ``[initial]``.

    Pose precedence: zeros < per-link ``q0`` < ``[initial].q``.
    """
    # Validate [skeleton] and [initial] together so a bad file reports everything at once.
    problems: list[Problem] = []
    parsed: SkeletonConfig | None = None
    try:
        parsed = skeleton_config(config, source=source)
        num_joints = len(parsed.link)
    except ConfigError as exc:
        problems += exc.problems
        table = config.get("skeleton", config)
        links = table.get("link") if isinstance(table, Mapping) else None
        num_joints = len(links) if isinstance(links, list) else -1
    if num_joints >= 0:
        try:
            initial_config(config, num_joints, source=source)
        except ConfigError as exc:
            problems += exc.problems
    if problems or parsed is None:
        raise ConfigError(problems, source)
    model = model_from_config(parsed)
    skeleton = Skeleton(model)
    q0 = [link.q0 if link.q0 is not None else 0.0 for link in parsed.link]
    if any(link.q0 is not None for link in parsed.link):
        skeleton.set_pose(np.deg2rad(q0), source=f"{source or 'config'}: [skeleton.link].q0")
    apply_initial_config(skeleton, config, source=source)
    return skeleton
