"""Scenarios: one TOML file describing a whole controlled run, and its reproduction.

``load_scenario(path)`` reads ``[skeleton]``, ``[initial]``, ``[task]``,
``[simulator]`` and ``[controller]``, asks the registry for the task type and the
controller type, and reports every problem of the file in one `ConfigError`.
A `Scenario` is a plain data class — ``Scenario(skeleton, task, controller,
simulator, source_config)`` — so one built in code runs just the same.
``run_scenario`` simulates it and embeds in the log's ``extra``:

* ``source_config`` — the config exactly as loaded, with override files in place
  and reference samples inlined (so nothing outside the log is needed later);
  absent for a scenario built in code without one;
* ``run`` — the resolved duration, dt, grav_vec, enforce_limits, friction, integrator,
  limits, …;
* ``provenance`` — versions of skelarm, the plugin distributions used, numpy, numba.

``rerun_log`` rebuilds the scenario from a log and runs it again (bit-identical for
deterministic controllers); ``export_scenario_toml`` writes the embedded config back
out as an editable scenario file.

Override rule (``--task``, ``--controller``, ``--initial`` files): the override file
supplies the whole named table (its ``[section]`` table, or the whole file when it has
none); the base file's table is replaced, not merged key by key — only ``type`` is
kept from the base table when the override does not name one, so a ``--controller``
file setting only ``kd`` gets the controller's default ``kp``. A problem in it names
the override file; other tables in it are ignored with a warning. ``--pose`` sets
``[initial].q`` last.
"""

from __future__ import annotations

import copy
import functools
import importlib.metadata
import math
import tomllib
import warnings
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike

from skelarm import tomlio
from skelarm.config import (
    SECTIONS,
    ConfigError,
    Problem,
    SimulatorConfig,
    Vec2,
    load_toml,
    nesting_error,
    run_length_problems,
    skeleton_from_config,
    structure,
    values_per_step,
)
from skelarm.control import Controller
from skelarm.faults import PluginError, culprit
from skelarm.model import Skeleton
from skelarm.plainfields import set_plain
from skelarm.plugins import (
    Registry,
    build_controller,
    controller_types,
    get_registry,
    reference_builders,
    register_controller,
    register_reference_builder,
    register_task_type,
    task_types,
    use_registry,
)
from skelarm.recording import LogFormatError, StateLog
from skelarm.saving import CONFIG, save_text
from skelarm.simulate import ProgressCallback, simulate_controlled, step_count
from skelarm.task import (
    Simulator,
    Task,
    active_target_index,
    apply_active_target,
    multi_target_specs,
    parse_simulator,
    task_from_table,
)

__all__ = [
    "RunSettings",
    "Scenario",
    "SectionMemo",
    "Simulator",
    "Task",
    "active_target_index",
    "apply_active_target",
    "apply_overrides",
    "build_controller",
    "compare_logs",
    "controller_types",
    "export_scenario_toml",
    "load_reference_log",
    "load_scenario",
    "merge_overrides",
    "multi_target_specs",
    "reference_builders",
    "register_controller",
    "register_reference_builder",
    "register_task_type",
    "rerun_differences",
    "rerun_log",
    "rerun_standard",
    "resolve_run",
    "run_metadata",
    "run_metrics",
    "run_scenario",
    "scenario_from_config",
    "scenario_from_log",
    "task_from_log",
    "task_types",
]

LEGACY_KEYS = ("base_length", "link")
OVERRIDE_SECTIONS = ("task", "controller", "initial")
"""The tables an override file (``--task``/``--controller``/``--initial``) can supply."""
RUN_ARGUMENTS = ("duration", "dt", "enforce_limits", "friction", "integrator", "limits")
"""The ``run`` metadata keys `rerun_log` passes back to `run_scenario` as they are (older
logs lack the last two: their runs used the defaults), besides ``grav_vec``."""
SIMULATOR_DEFAULTS = {"integrator": "semi_implicit_euler", "limits": "clamp"}


@attrs.define(eq=False)
class Scenario:
    """A controlled run: the arm at its initial state, the task, the built controller,
    the simulator settings and (when it came from a file or mapping) the config.

    Attributes:
        skeleton: the arm, posed at its initial state.
        task: the parsed ``[task]`` (None only for a robot-only file).
        controller: the built controller (None only for a robot-only file).
        simulator: the ``[simulator]`` settings.
        source_config: the parsed combined config (``[skeleton]``, ``[initial]``,
            ``[task]``, ``[simulator]``, ``[controller]``; reference samples inlined),
            or None for a scenario built in code — which still runs; only re-run and
            export need a config.
        registry: the plugin registry it was loaded with (default: the default one).
        source: the file it came from, for messages.

    Picklable (to send to another process or a cluster) when it has a config: it travels
    as that config and is rebuilt there with that process's default registry, as
    `rerun_log` does.
    """

    skeleton: Skeleton
    task: Task | None
    controller: Controller | None
    simulator: Simulator = attrs.field(factory=Simulator)
    source_config: dict[str, Any] | None = None
    registry: Registry = attrs.field(factory=get_registry, kw_only=True, repr=False)
    source: str | None = attrs.field(default=None, kw_only=True)
    # The controller built from [controller] at load time, and whether a run took it:
    # a scenario's own controller is rebuilt for each later run so every run starts
    # clean; a controller the user put there is used as it is.
    _loaded: Controller | None = attrs.field(default=None, init=False, repr=False)
    _loaded_taken: bool = attrs.field(default=False, init=False, repr=False)

    @property
    def config(self) -> dict[str, Any]:
        """``source_config``, or an empty mapping for a scenario built in code."""
        return self.source_config if self.source_config is not None else {}

    @property
    def controller_config(self) -> dict[str, Any] | None:
        """The ``[controller]`` table of ``source_config`` (None without one)."""
        table = self.config.get("controller")
        return dict(table) if isinstance(table, Mapping) else None

    @property
    def controller_type(self) -> str | None:
        """The ``[controller].type``, if the scenario has a controller table."""
        table = self.controller_config
        return None if table is None else table.get("type")

    @property
    def controller_from_config(self) -> bool:
        """Whether ``controller`` is the one built from ``[controller]`` (re-runnable)."""
        return self.controller_config is not None and (
            self.controller is None or self.controller is self._loaded
        )

    def build_controller(
        self,
        dt: float | None = None,
        *,
        gravity: ArrayLike | None = None,
        friction: ArrayLike | None = None,
    ) -> Controller:
        """A fresh controller from ``[controller]`` for a plant with this ``dt``,
        ``gravity`` and ``friction`` (each defaulting to ``[simulator]``)."""
        table = self.controller_config  # a copy, made once (a study builds a thousand)
        if table is None:
            raise ConfigError(
                [Problem(("controller",), "is required for a controlled run")], self.source
            )
        if self.task is None:
            raise ConfigError([Problem(("task",), "is required for a controlled run")], self.source)
        sim = self.simulator
        try:
            with use_registry(self.registry):
                return build_controller(
                    table,
                    skeleton=self.skeleton.clone(),
                    task=self.task,
                    dt=sim.dt if dt is None else dt,
                    gravity=sim.gravity if gravity is None else gravity,
                    friction=sim.friction if friction is None else friction,
                    registry=self.registry,
                )
        except ConfigError as exc:
            raise exc.with_source(self.source) from None
        except Exception as exc:
            if culprit(exc) == "unknown":
                raise
            kind = table.get("type")
            raise PluginError(f"building the controller {kind!r}", exc, source=self.source) from exc

    def take_controller(
        self, dt: float, *, gravity: ArrayLike | None = None, friction: ArrayLike | None = None
    ) -> Controller:
        """The controller for a run at ``dt`` (and ``gravity``/``friction`` when they
        differ from ``[simulator]``).

        A controller the user set is returned as it is (the loop resets it). The one
        built from ``[controller]`` is returned the first time when it was built for the
        same plant, and a fresh one is built otherwise, so every run starts clean.
        """
        if not self.controller_from_config:
            if self.controller is None:
                raise ConfigError(
                    [Problem(("controller",), "is required for a controlled run")], self.source
                )
            return self.controller
        sim = self.simulator
        # `resolve_run` hands the simulator's own gravity and friction back: the same
        # objects need no comparing (a study takes a thousand controllers so).
        same_plant = (
            dt == sim.dt
            and (gravity is None or gravity is sim.gravity or np.array_equal(gravity, sim.gravity))
            and (
                friction is None
                or friction is sim.friction
                or np.array_equal(friction, sim.friction)
            )
        )
        if self.controller is not None and not self._loaded_taken and same_plant:
            set_plain(self, _loaded_taken=True)  # a study takes one per run
            return self.controller
        fresh = self.build_controller(dt, gravity=gravity, friction=friction)
        self.controller = self._loaded = fresh
        self._loaded_taken = True
        return fresh

    def __reduce__(self) -> tuple[Any, ...]:
        # The registry holds plugin modules, which cannot be pickled; a scenario is
        # fully described by its config, so it travels as that and is rebuilt through
        # the receiving process's registry (a cluster worker's installed plugins).
        if self.source_config is None:
            raise TypeError("a scenario built in code has no config to travel as; pickle its parts")
        return (_unpickle_scenario, (self.source_config, self.source))


def _unpickle_scenario(config: dict[str, Any], source: str | None) -> Scenario:
    return scenario_from_config(config, source=source, controlled=False)


# --------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------
def _override_table(path: str | Path, section: str) -> dict[str, Any]:
    """The ``[section]`` table of an override file (or the whole file if it has none);
    its other tables are reported as ignored (a warning naming them)."""
    data = load_toml(path)
    if section not in data:
        return data
    table = data[section]
    if not isinstance(table, Mapping):
        raise ConfigError([Problem((section,), "must be a table")], str(path))
    ignored = [key for key in data if key != section]
    if ignored:
        names = ", ".join(f"[{key}]" if isinstance(data[key], Mapping) else key for key in ignored)
        warnings.warn(
            f"{path}: {names} ignored: an override file for [{section}] supplies only "
            f"its [{section}] table",
            stacklevel=3,
        )
    return dict(table)


def apply_overrides(
    config: Mapping[str, Any],
    *,
    task: str | Path | Mapping[str, Any] | None = None,
    controller: str | Path | Mapping[str, Any] | None = None,
    initial: str | Path | Mapping[str, Any] | None = None,
    pose: Sequence[float] | None = None,
) -> tuple[dict[str, Any], dict[str, str]]:
    """``config`` with the override files (or tables) in place of the tables they name,
    and ``pose`` (degrees) as ``[initial].q``.

    Returns the new config and, for each table that came from a file, that file (so a
    problem in it can name it).
    """
    merged = tomlio.copy_data(dict(config))
    sources: dict[str, str] = {}
    overrides = {"task": task, "controller": controller, "initial": initial}
    for section in OVERRIDE_SECTIONS:
        override = overrides[section]
        if override is None:
            continue
        if isinstance(override, Mapping):
            table = tomlio.copy_data(dict(override))
        else:
            table = _override_table(override, section)
            sources[section] = str(override)
        base = merged.get(section)
        if "type" not in table and isinstance(base, Mapping) and "type" in base:
            # Only the type carries over (a file of gains for the same controller);
            # every other key of the base table is dropped.
            table = {"type": base["type"], **table}
        merged[section] = table
    if pose is not None:
        initial_table = merged.get("initial", {})
        base = dict(initial_table) if isinstance(initial_table, Mapping) else {}
        merged["initial"] = {**base, "q": [float(v) for v in pose]}
    return merged, sources


def merge_overrides(
    config: Mapping[str, Any],
    *,
    task: str | Path | Mapping[str, Any] | None = None,
    controller: str | Path | Mapping[str, Any] | None = None,
    initial: str | Path | Mapping[str, Any] | None = None,
    pose: Sequence[float] | None = None,
) -> dict[str, Any]:
    """``config`` with override files (or tables) replacing their tables; see `apply_overrides`."""
    return apply_overrides(config, task=task, controller=controller, initial=initial, pose=pose)[0]


def load_scenario(
    file_path: str | Path,
    *,
    task: str | Path | Mapping[str, Any] | None = None,
    controller: str | Path | Mapping[str, Any] | None = None,
    initial: str | Path | Mapping[str, Any] | None = None,
    pose: Sequence[float] | None = None,
    registry: Registry | None = None,
    controlled: bool = False,
) -> Scenario:
    """Load a combined scenario file, with optional override files/tables and a pose (degrees).

    A robot-only file (no ``[task]``/``[controller]``, for the kinematics and dynamics
    viewers) loads with ``controller`` None, and running it says what is missing;
    ``controlled=True`` requires both tables. Raises `ConfigError` listing every problem (file and key path for each).
    """
    path = Path(file_path)
    config, sources = apply_overrides(
        load_toml(path), task=task, controller=controller, initial=initial, pose=pose
    )
    return scenario_from_config(
        config,
        source=str(path),
        base_dir=path.parent,
        registry=registry,
        controlled=controlled,
        sources=sources,
    )


def _check_top_level(config: Mapping[str, Any], controlled: bool) -> list[Problem]:
    legacy = "skeleton" not in config and "link" in config
    allowed = set(SECTIONS) | (set(LEGACY_KEYS) if legacy else set())
    problems = []
    for key in config:
        if key in ("dt", "enforce_limits"):
            problems.append(Problem((key,), "has moved to the [simulator] table"))
        elif key not in allowed:
            problems.append(
                Problem((key,), f"is not a scenario section (valid: {', '.join(SECTIONS)})")
            )
    if controlled:
        for section in ("task", "controller"):
            if section not in config:
                problems.append(Problem((section,), "is required for a controlled run"))
    return problems


def _attributed(exc: ConfigError, sources: Mapping[str, str], source: str | None) -> ConfigError:
    """``exc`` with each problem in a table that came from an override file naming that file."""
    problems = []
    for problem in exc.problems:
        section = str(problem.path[0]) if problem.path else ""
        if problem.source is None and section in sources:
            problem = attrs.evolve(problem, source=sources[section])
        problems.append(problem)
    return ConfigError(problems, exc.source or source)


def _run_length_problems(
    config: Mapping[str, Any], simulator: Simulator, skeleton: Skeleton | None, task: Task | None
) -> list[Problem]:
    """`run_length_problems` of the run this config describes (the task's raw duration
    before it is parsed, its parsed one after)."""
    duration: Any
    if simulator.duration is not None:
        duration, where = simulator.duration, ("simulator", "duration")
    elif task is not None:
        duration, where = task.duration, ("task", "duration")
    else:
        table = config.get("task")
        duration = table.get("duration") if isinstance(table, Mapping) else None
        where = ("task", "duration")
    return run_length_problems(
        duration,
        simulator.dt,
        values_per_step(skeleton.num_joints if skeleton else 1),
        duration_path=where,
        dt_path=("simulator", "dt"),
    )


class SectionMemo:
    """The ``[skeleton]``/``[initial]`` and ``[simulator]`` tables already built, by content.

    Many configs that share those tables (a study's variants, which vary the task or
    the controller) then parse and validate them once: `scenario_from_config` with a
    memo gives each config its own copy of what it built for the first one with the
    same tables (`Skeleton.clone`; a `Simulator` is frozen), or the same problems. A
    table is identified by its ``repr`` — exact for the plain data a TOML file holds
    (1 and 1.0 and True differ). A skeleton whose pose was clamped into the joint limits
    is not kept, so every config that asks for it gets its warning.
    """

    def __init__(self) -> None:
        self.skeletons: dict[str, Skeleton | list[Problem]] = {}
        self.simulators: dict[tuple[str, int | None], Simulator | list[Problem]] = {}
        # id(table) -> (table, registry, base_dir, what task_from_table gave): see `task`.
        self.tasks: dict[int, tuple[Any, Registry, Path | None, TaskParse]] = {}

    def _key(self, *tables: Any) -> str:
        """What identifies ``tables`` (their content)."""
        return repr(tables)

    def copy(self, table: Any) -> Any:
        """The copy of a config table that a scenario keeps (`tomlio.copy_data`); a memo
        that knows a table may copy it faster, to the same data."""
        return tomlio.copy_data(table)

    def skeleton(self, config: Mapping[str, Any], source: str | None) -> Skeleton:
        """`skeleton_from_config` of ``config``, built once per ``[skeleton]``/``[initial]``."""
        return self.shared_skeleton(config, source).clone()

    def shared_skeleton(self, config: Mapping[str, Any], source: str | None) -> Skeleton:
        """`skeleton`, but the memo's own arm when it keeps one (the same object for
        every config with those tables): for readers only, never to pose or change."""
        if not isinstance(config.get("skeleton"), Mapping):  # the legacy layout: not kept
            return skeleton_from_config(config, source=source)
        key = self._key(config["skeleton"], config.get("initial"))
        known = self.skeletons.get(key)
        if known is None:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    built: Skeleton | list[Problem] = skeleton_from_config(config, source=source)
                except ConfigError as exc:
                    built = list(exc.problems)
            for warning in caught:
                warnings.warn_explicit(
                    warning.message, warning.category, warning.filename, warning.lineno
                )
            if caught:
                if isinstance(built, list):
                    raise ConfigError(built, source)
                return built
            self.skeletons[key] = known = built
        if isinstance(known, list):
            raise ConfigError(known, source)
        return known

    def simulator(self, table: Any, num_joints: int | None) -> Simulator:
        """`parse_simulator` of ``table``, parsed once per table and joint count."""
        key = (self._key(table), num_joints)
        known = self.simulators.get(key)
        if known is None:
            try:
                known = parse_simulator(table, num_joints)
            except ConfigError as exc:
                known = list(exc.problems)
            self.simulators[key] = known
        if isinstance(known, list):
            raise ConfigError(known)
        return known

    def task(
        self, table: Any, registry: Registry, base_dir: str | Path | None = None
    ) -> tuple[Task | None, list[Problem]]:
        """`task_from_table` of (a copy of) the ``[task]`` table ``table``, parsed now
        and kept for the next `scenario_from_config` with this memo whose config holds
        this very table object (which must not change meanwhile), so that it parses the
        table once: a study parses a run's task for its reference request and again for
        its scenario. Kept for one scenario (never shared by two) and not kept when the
        parse warned (the scenario's parse warns again, as without the memo)."""
        base = _directory(base_dir)
        with warnings.catch_warnings(record=True) as caught, use_registry(registry):
            warnings.simplefilter("always")
            parsed = task_from_table(tomlio.copy_data(table), registry, base)
        for warning in caught:
            warnings.warn_explicit(
                warning.message, warning.category, warning.filename, warning.lineno
            )
        if not caught:
            self.tasks[id(table)] = (table, registry, base, parsed)
        return parsed[0], parsed[1]

    def _parsed_task(self, table: Any, registry: Registry, base: Path | None) -> TaskParse | None:
        """What `task` parsed of this very ``table`` (for the same registry and
        base_dir), taken out; None when it parsed no such table."""
        kept = self.tasks.pop(id(table), None)
        if kept is None or kept[0] is not table or kept[1] is not registry or kept[2] != base:
            return None
        return kept[3]


@functools.lru_cache(maxsize=64)
def _directory(base_dir: str | Path | None) -> Path | None:
    # Made once per directory: a study parses a task per run, all in one directory.
    return Path(base_dir) if base_dir is not None else None


TaskParse = tuple[Task | None, list[Problem], Any]
"""What `task_from_table` returns: the task (None on problems), the problems, the table."""


def scenario_from_config(
    data: Mapping[str, Any],
    *,
    source: str | None = None,
    base_dir: str | Path | None = None,
    registry: Registry | None = None,
    controlled: bool = True,
    sources: Mapping[str, str] | None = None,
    memo: SectionMemo | None = None,
) -> Scenario:
    """Build a `Scenario` from a parsed combined config (see `load_scenario`).

    ``[task]`` and ``[controller]`` are required (a `ConfigError`, which is a
    `ValueError`) unless ``controlled=False``. ``sources`` maps a table to the override
    file it came from, for messages. The scenario keeps ``data`` (with reference
    samples inlined) as ``source_config``.

    While it runs, ``registry`` is the default registry, so plugin code that looks
    something up (a curve, say) sees the same plugins as the scenario. ``memo`` (a
    `SectionMemo` shared by many calls) builds the tables it has seen before once.
    """
    registry = registry or get_registry()
    sources = dict(sources or {})
    try:
        with use_registry(registry):
            return _scenario_from_config(
                data,
                source=source,
                base_dir=base_dir,
                registry=registry,
                controlled=controlled,
                memo=memo,
            )
    except ConfigError as exc:
        raise _attributed(exc, sources, source) from None
    except PluginError:
        raise
    except Exception as exc:  # task hooks, builders, curves: plugin code
        # A dict built in Python can nest deeper than load_toml allows; checked only after
        # a RecursionError, so ordinary configs pay nothing for it.
        deep = nesting_error(data, source) if isinstance(exc, RecursionError) else None
        if deep is not None:
            raise _attributed(deep, sources, source) from None
        if culprit(exc) == "unknown":
            raise  # every frame is the kernel's: our bug, keep its traceback
        raise PluginError("loading the scenario", exc, source=source) from exc


def _scenario_from_config(
    data: Mapping[str, Any],
    *,
    source: str | None,
    base_dir: str | Path | None,
    registry: Registry,
    controlled: bool,
    memo: SectionMemo | None = None,
) -> Scenario:
    base = _directory(base_dir)
    parsed_task = None if memo is None else memo._parsed_task(data.get("task"), registry, base)
    # The config kept (a copy: the caller's stays theirs); a task table parsed ahead is
    # replaced below by its own parsed copy.
    copy = tomlio.copy_data if memo is None else memo.copy
    config = {
        key: value if parsed_task is not None and key == "task" else copy(value)
        for key, value in data.items()
    }
    problems = _check_top_level(config, controlled)
    skeleton = None
    try:
        if memo is None:
            skeleton = skeleton_from_config(config, source=source)
        else:
            # The memo is asked with the caller's tables (the same content as the copies):
            # a memo that knows a table it has seen before by its identity (a study's
            # runs share their base tables) then need not read its content again.
            skeleton = memo.skeleton(data, source)
    except ConfigError as exc:
        problems += exc.problems
    try:
        joints = skeleton.num_joints if skeleton else None
        if memo is None:
            simulator = parse_simulator(config.get("simulator"), joints)
        else:
            simulator = memo.simulator(data.get("simulator"), joints)
    except ConfigError as exc:
        problems += exc.problems
        simulator = Simulator()
    # Bound the run before a task type plans a reference over it (sizes come from here).
    length_problems = _run_length_problems(config, simulator, skeleton, None)
    problems += length_problems
    task = None
    if "task" in config and not length_problems:
        if parsed_task is None:
            parsed_task = task_from_table(config["task"], registry, base)
        task, task_problems, config["task"] = parsed_task
        problems += task_problems
    if task is not None and not length_problems:
        problems += _run_length_problems(config, simulator, skeleton, task)
    controller_config = config.get("controller")
    if controller_config is not None:
        if not isinstance(controller_config, Mapping):
            problems.append(Problem(("controller",), "must be a table"))
            controller_config = None
        elif "type" not in controller_config:
            problems.append(Problem(("controller", "type"), "is required"))
        elif isinstance(controller_config["type"], str):
            try:
                registry.controller(controller_config["type"])
            except ConfigError as exc:
                problems += exc.problems
        else:
            problems.append(Problem(("controller", "type"), "must be a string"))
    if problems or skeleton is None:
        raise ConfigError(problems, source)
    if task is not None:
        spec = registry.task_type(task.type)
        if spec.initial_pose is not None:
            try:
                pose = spec.initial_pose(task, skeleton)
            except ConfigError as exc:
                raise exc.with_source(source) from None
            if pose is not None:
                # A task may start the arm moving (on a path already in motion): (q, dq).
                q0, dq0 = pose if isinstance(pose, tuple) else (pose, None)
                skeleton.set_pose(q0, source=f"{source or 'scenario'}: task start pose")
                skeleton.dq = np.zeros(skeleton.num_joints) if dq0 is None else dq0
    scenario = Scenario(
        skeleton=skeleton,
        task=task,
        controller=None,
        simulator=simulator,
        source_config=config,
        registry=registry,
        source=source,
    )
    if controller_config is not None and task is not None:
        # Built now: its parameter errors belong to loading.
        controller = scenario.build_controller()
        set_plain(scenario, controller=controller, _loaded=controller)
    return scenario


# --------------------------------------------------------------------------------------
# Running and reproducing
# --------------------------------------------------------------------------------------
@functools.cache
def _version(distribution: str) -> str | None:
    # Cached: reading distribution metadata costs ~0.6 ms a name, and installed versions
    # do not change while a process runs.
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def _provenance(scenario: Scenario) -> dict[str, Any]:
    plugins: dict[str, str] = {}
    used = [
        ("task type", scenario.task.type if scenario.task else None),
        ("reference builder", scenario.task.type if scenario.task else None),
        ("controller", scenario.controller_type),
    ]
    for kind, name in used:
        provider = scenario.registry.provider_of(kind, name) if name else None
        if provider is not None:
            plugins[provider] = (
                scenario.registry.distributions.get(provider) or _version(provider) or "unknown"
            )
    packages = {name: _version(name) or "unknown" for name in ("skelarm", "numpy", "numba")}
    return {**packages, "plugins": plugins}


def _plain(value: Any) -> Any:
    """Numbers and arrays as plain floats and lists (for the TOML metadata)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


@attrs.frozen(eq=False)
class RunSettings:
    """The resolved parameters of one run: ``[simulator]`` and ``[task].duration``
    with any explicit overrides applied."""

    duration: float
    dt: float
    gravity: np.ndarray
    enforce_limits: bool
    friction: Any
    integrator: str = "semi_implicit_euler"
    limits: str = "clamp"

    @property
    def steps(self) -> int:
        """Number of integration steps, round(duration / dt)."""
        return step_count(self.duration, self.dt)


def resolve_run(
    scenario: Scenario,
    *,
    duration: float | None = None,
    dt: float | None = None,
    gravity: ArrayLike | None = None,
    enforce_limits: bool | None = None,
    friction: ArrayLike | None = None,
    integrator: str | None = None,
    limits: str | None = None,
) -> RunSettings:
    """The run parameters of ``scenario``, each overridden when given.

    A bad argument is a `ValueError` naming it (the caller's number, not the file's key).
    """
    sim = scenario.simulator
    asked = {
        name: value for name, value in (("duration", duration), ("dt", dt)) if value is not None
    }
    for name, value in asked.items():
        if not math.isfinite(float(value)):
            raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    dt = sim.dt if dt is None else float(dt)
    if duration is None:
        duration = sim.duration
    if duration is None:
        if scenario.task is None:
            raise ConfigError(
                [Problem(("task",), "is required for a controlled run")], scenario.source
            )
        duration = scenario.task.duration
    step_count(duration, dt)  # validates both
    problems = run_length_problems(
        duration,
        dt,
        values_per_step(scenario.skeleton.num_joints),
        duration_path=("simulator", "duration"),
        dt_path=("simulator", "dt"),
    )
    if problems and asked:
        arguments = ", ".join(f"{name}={value!r}" for name, value in asked.items())
        raise ConfigError(f"{arguments}: the run {problems[0].message}")
    if problems:
        raise ConfigError(problems, scenario.source)
    return RunSettings(
        duration=float(duration),
        dt=dt,
        gravity=sim.gravity if gravity is None else _grav_vec(gravity),
        enforce_limits=sim.enforce_limits if enforce_limits is None else bool(enforce_limits),
        friction=sim.friction if friction is None else friction,
        integrator=sim.integrator if integrator is None else integrator,
        limits=sim.limits if limits is None else limits,
    )


def _grav_vec(value: ArrayLike) -> np.ndarray:
    try:
        gravity = np.array(value, dtype=float)
    except (TypeError, ValueError):
        gravity = np.full(0, np.nan)
    if gravity.shape != (2,) or not np.isfinite(gravity).all():
        raise ValueError(f"grav_vec must be two finite numbers [gx, gy] (m/s²), got {value!r}")
    return gravity


def run_metadata(
    scenario: Scenario,
    settings: RunSettings,
    *,
    programmatic_controller: Controller | None = None,
    producer_note: str | None = None,
) -> dict[str, Any]:
    """The ``extra`` a run log carries: ``source_config``, ``run`` and ``provenance``.

    Every producer of logs (the headless runner, the GUI) uses this, so their logs
    re-run and export alike.
    """
    run: dict[str, Any] = {
        "duration": settings.duration,
        "dt": settings.dt,
        "steps": settings.steps,
        "grav_vec": [float(v) for v in settings.gravity],
        "enforce_limits": settings.enforce_limits,
        "friction": _plain(settings.friction),
        "integrator": settings.integrator,
        "limits": settings.limits,
        "task_type": scenario.task.type if scenario.task else "",
        "started_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if scenario.task is not None:
        run["task_duration"] = scenario.task.duration
    config = tomlio.copy_data(scenario.source_config)
    if programmatic_controller is None and scenario.controller_from_config:
        run["controller_type"] = scenario.controller_type
        spec = scenario.registry.controller(str(scenario.controller_type))
        run["deterministic"] = spec.deterministic
        run["volatile_channels"] = list(spec.volatile_channels)
    else:
        used = programmatic_controller or scenario.controller
        run["programmatic_controller"] = type(used).__qualname__
        if config is not None:
            config.pop("controller", None)
    if scenario.source:
        run["scenario_file"] = scenario.source
    if producer_note:
        run["note"] = producer_note
    extra: dict[str, Any] = {"run": run, "provenance": _provenance(scenario)}
    if config is not None:
        extra = {"source_config": config, **extra}
    return extra


def run_scenario(
    scenario: Scenario,
    *,
    duration: float | None = None,
    dt: float | None = None,
    grav_vec: ArrayLike | None = None,
    enforce_limits: bool | None = None,
    friction: ArrayLike | None = None,
    controller: Controller | None = None,
    external_force: ArrayLike | None = None,
    progress: ProgressCallback | None = None,
    integrator: str | None = None,
    limits: str | None = None,
    python_loop: bool = False,
    loop: str = "auto",
) -> StateLog:
    """Simulate ``scenario``; keyword arguments override its ``[simulator]`` / ``[task]`` values.

    None means: the simulator's run length or else the task's ``duration``, the
    simulator's ``dt``, its gravity ``grav_vec`` [gx, gy] (m/s², zero unless
    ``[simulator].gravity`` says otherwise), its ``enforce_limits`` and ``friction``.
    The log's ``extra`` carries ``source_config`` (when the scenario has one), ``run``
    (with ``grav_vec``) and ``provenance``. More runs than one on the same scenario
    each start clean (the controller built from ``[controller]`` is rebuilt).

    ``loop`` picks the run path (``"auto"``, ``"compiled"``, ``"interpreted"``,
    ``"python"``; see `simulate_controlled`): by default a controller with a compiled
    law runs as one compiled call, or as that same loop interpreted when the run is
    too short to be worth compiling. ``python_loop=True`` forces the Python reference
    loop. Same results on every path; ``run.loop`` in the log says which ran.

    With ``controller`` given, that (programmatic) controller runs instead of the
    ``[controller]`` table; such a log has no controller config to re-run from.
    ``external_force`` (one [fx, fy] per step, N) pushes on the tip, as a drag in
    the GUI does; it is logged as the ``f_ext`` channel and replayed by `rerun_log`.
    """
    settings = resolve_run(
        scenario,
        duration=duration,
        dt=dt,
        gravity=grav_vec,
        enforce_limits=enforce_limits,
        friction=friction,
        integrator=integrator,
        limits=limits,
    )
    programmatic = controller
    if controller is None:
        # Built first: a missing [controller]/[task] is reported as such, not as a lookup of type None.
        controller = scenario.take_controller(
            settings.dt, gravity=settings.gravity, friction=settings.friction
        )
    extra = run_metadata(scenario, settings, programmatic_controller=programmatic)
    return simulate_controlled(
        scenario.skeleton,
        controller,
        duration=settings.duration,
        dt=settings.dt,
        gravity=settings.gravity,
        enforce_limits=settings.enforce_limits,
        friction=settings.friction,
        extra=extra,
        external_force=external_force,
        progress=progress,
        integrator=settings.integrator,
        limits=settings.limits,
        python_loop=python_loop,
        loop=loop,
    )


def _embedded_config(log: StateLog) -> dict[str, Any]:
    config = log.extra.get("source_config")
    run = log.extra.get("run", {})
    source = str(log.path) if log.path is not None else None
    if not isinstance(config, Mapping):
        raise ConfigError(
            "this log has no embedded scenario config (it was not produced by run_scenario)",
            source,
        )
    if not isinstance(run, Mapping):
        raise ConfigError([Problem(("run",), "must be a table")], _run_source(log))
    _refuse_named_files(config, source)
    if "programmatic_controller" in run:
        raise ConfigError(
            f"this log was produced by a programmatic controller ({run['programmatic_controller']}); "
            "it has no [controller] config to rebuild it from",
            source,
        )
    return dict(config)


def _refuse_named_files(config: Mapping[str, Any], source: str | None) -> None:
    """A log's config must be self-contained: never open a file a (possibly hostile) log
    names. Logs written by skelarm embed the samples of a ``[task].file`` instead."""
    task = config.get("task")
    if isinstance(task, Mapping) and "file" in task:
        raise ConfigError(
            [
                Problem(
                    ("task", "file"),
                    f"names a file ({task['file']!r}); a log's config must embed its samples, "
                    "and skelarm does not open files a log names. To use that file, export the "
                    "config (skelarm export-config) and run it",
                )
            ],
            f"{source} (embedded config)" if source else "embedded config",
        )


def _run_source(log: StateLog) -> str:
    return f"{log.path} (embedded run parameters)" if log.path else "embedded run parameters"


def scenario_from_log(
    log: StateLog, *, registry: Registry | None = None
) -> tuple[Scenario, dict[str, Any]]:
    """The scenario a log was produced from (its embedded config) and the recorded run
    parameters (``duration``, ``dt``, ``grav_vec``, ``enforce_limits``, …).

    A `ConfigError` (a `ValueError`) when the log has no embedded config.
    """
    source = f"{log.path} (embedded config)" if log.path is not None else "embedded config"
    scenario = scenario_from_config(_embedded_config(log), source=source, registry=registry)
    run = log.extra.get("run", {})
    return scenario, copy.deepcopy(dict(run)) if isinstance(run, Mapping) else {}


def task_from_log(log: StateLog, *, registry: Registry | None = None) -> Task | None:
    """The parsed ``[task]`` of a log's embedded config (None when it has none)."""
    config = log.extra.get("source_config")
    if not isinstance(config, Mapping) or "task" not in config:
        return None
    _refuse_named_files(config, str(log.path) if log.path is not None else None)
    registry = registry or get_registry()
    with use_registry(registry):
        task, problems, _ = task_from_table(tomlio.copy_data(config["task"]), registry, None)
    if problems:
        raise ConfigError(problems, "embedded config")
    return task


def _run_arguments(log: StateLog) -> dict[str, Any]:
    """The embedded run parameters as `run_scenario` keywords, validated like a
    ``[simulator]`` table (key paths ``[run].dt`` …): a log is a file from anywhere, and
    these size the re-run. Gravity is ``grav_vec`` (``gravity`` in older logs)."""
    run = log.extra.get("run", {})
    source = _run_source(log)
    if not isinstance(run, Mapping):
        raise ConfigError([Problem(("run",), "must be a table")], source)
    given = {key: run[key] for key in RUN_ARGUMENTS if key in run}
    gravity_keys = [key for key in ("grav_vec", "gravity") if key in run]
    for key in gravity_keys:  # each checked under its own name
        structure(run[key], Vec2, path=("run", key), source=source)
    if gravity_keys:
        given["gravity"] = run[gravity_keys[0]]
    parsed = structure(given, SimulatorConfig, path=("run",), source=source)
    problems = []
    joints = len(log.geometry.get("links", [])) if isinstance(log.geometry, Mapping) else 1
    if isinstance(parsed.friction, tuple) and len(parsed.friction) != joints:
        problems.append(
            Problem(("run", "friction"), f"needs one value or {joints}, got {len(parsed.friction)}")
        )
    if parsed.duration is not None:
        problems += run_length_problems(
            parsed.duration,
            parsed.dt,
            values_per_step(joints),
            duration_path=("run", "duration"),
            dt_path=("run", "dt"),
        )
    if problems:
        raise ConfigError(problems, source)
    if "gravity" in given:
        given["grav_vec"] = given.pop("gravity")
    return given


def rerun_log(
    log: StateLog, *, registry: Registry | None = None, progress: ProgressCallback | None = None
) -> StateLog:
    """Re-simulate the run recorded in ``log`` from its embedded config and run parameters."""
    run = log.extra.get("run", {})
    interactive = run.get("interactive") if isinstance(run, Mapping) else None
    if "tau_ext" in log.channels or (
        isinstance(interactive, Mapping) and interactive.get("retargets")
    ):
        # A GUI recording with link pushes or target switches: replayed step by step.
        from skelarm.interactive import replay_log

        return replay_log(log, registry=registry, progress=progress)
    scenario, _ = scenario_from_log(log, registry=registry)
    arguments = _run_arguments(log)
    # A tip force applied during the recording (a GUI drag) is part of the run:
    # replay it so the re-run sees the same pushes.
    force = log["f_ext"] if "f_ext" in log.channels else None
    if force is not None:
        steps = resolve_run(
            scenario, duration=arguments.get("duration"), dt=arguments.get("dt")
        ).steps
        if force.shape not in ((steps, 2), (steps + 1, 2)) or not np.all(np.isfinite(force)):
            raise ConfigError(
                f"channel 'f_ext' must hold {steps + 1} finite [fx, fy] rows for a re-run of "
                f"{steps} steps, got shape {force.shape}",
                _run_source(log),
            )
    # The path the recording ran, so the re-run does the same arithmetic (the paths
    # agree to 1e-12 rad, the same path bit for bit).
    loop = run.get("loop") if isinstance(run, Mapping) else None
    if loop in ("compiled", "interpreted", "python"):
        arguments["loop"] = loop
    return run_scenario(scenario, progress=progress, external_force=force, **arguments)


def rerun_standard(
    recorded: StateLog, *, registry: Registry | None = None
) -> tuple[bool, list[str]]:
    """How `rerun_differences` compares a re-run: (bit for bit?, channels skipped).

    Both come from the installed controller's spec, never from the log being checked
    (a log cannot loosen its own check); a log without a ``[controller]`` is compared
    bit for bit on every channel.
    """
    config = recorded.extra.get("source_config")
    table = config.get("controller") if isinstance(config, Mapping) else None
    kind = table.get("type") if isinstance(table, Mapping) else None
    if not isinstance(kind, str):
        return True, []
    spec = (registry or get_registry()).controller(kind)
    return spec.deterministic, list(spec.volatile_channels)


def rerun_differences(
    recorded: StateLog, rerun: StateLog, *, registry: Registry | None = None
) -> list[str]:
    """How a re-run differs from its recording, by the standard its controller promises
    (`rerun_standard`): bit for bit, ignoring the controller's volatile channels, when
    it is deterministic, else closely."""
    exact, skip = rerun_standard(recorded, registry=registry)
    if exact:
        return compare_logs(recorded, rerun, skip=skip)
    return compare_logs(recorded, rerun, skip=skip, rtol=1e-6, atol=1e-9)


def compare_logs(
    recorded: StateLog,
    rerun: StateLog,
    *,
    skip: Sequence[str] = (),
    rtol: float = 0.0,
    atol: float = 0.0,
) -> list[str]:
    """Differences between two runs, one line each (empty: identical).

    With the default tolerances the comparison is bit for bit (NaN equals NaN).
    """
    differences = []
    if len(recorded) != len(rerun):
        differences.append(f"frame count differs: {len(recorded)} vs {len(rerun)}")
    names_a, names_b = set(recorded.channels) - set(skip), set(rerun.channels) - set(skip)
    for name in sorted(names_a ^ names_b):
        differences.append(
            f"channel {name!r} is only in the {'recording' if name in names_a else 're-run'}"
        )
    if len(recorded) != len(rerun):
        return differences
    for name in sorted(names_a & names_b):
        a, b = recorded[name], rerun[name]
        if a.shape != b.shape:
            differences.append(f"channel {name!r} shape differs: {a.shape} vs {b.shape}")
        else:
            same = (
                np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
                if (rtol or atol)
                else (a == b) | (np.isnan(a) & np.isnan(b))
            )
            if same.all():
                continue
            # NaN on one side only is a difference without a size: say so, not "max |Δ| = 0".
            one_nan = np.isnan(a) != np.isnan(b)
            worst = (
                "a NaN against a number" if one_nan.any() else f"{np.abs(a - b)[~same].max():.3g}"
            )
            frame = int(np.argmax(~same.reshape(len(a), -1).all(axis=1)))
            differences.append(f"channel {name!r} differs from frame {frame} (max |Δ| = {worst})")
    return differences


def export_scenario_toml(log: StateLog, path: str | Path, *, force: bool = False) -> Path:
    """Write the log's embedded config, with its run parameters, as an editable scenario file.

    ``load_scenario`` on the result followed by ``run_scenario`` reproduces the run.
    The write is atomic (`skelarm.saving.save_text`) and never replaces an existing file
    unless ``force`` (scenario files are edited by hand); the text is read back before
    it is written, so a log whose config TOML cannot hold fails without writing anything.

    Raises:
        skelarm.saving.SaveRefusedError: ``path`` exists (without ``force``) or is not a regular file.
        ValueError: the embedded config cannot be written as TOML that reads back equal.
    """
    config = _embedded_config(log)
    run = _run_arguments(log)
    simulator = dict(config.get("simulator", {}))
    for key, name in (
        ("dt", "dt"),
        ("grav_vec", "gravity"),
        ("enforce_limits", "enforce_limits"),
        ("friction", "friction"),
    ):
        if key in run:
            simulator[name] = run[key]
    for key, default in SIMULATOR_DEFAULTS.items():
        # Added only when not the default, so default runs export as they always did.
        if key in run and (run[key] != default or key in simulator):
            simulator[key] = run[key]
    # A run longer or shorter than its task keeps the task's own timing (the reference
    # is planned over [task].duration) and records the run length in [simulator].
    task_duration = log.extra.get("run", {}).get("task_duration")
    if "duration" in run and run["duration"] != task_duration:
        simulator["duration"] = run["duration"]
    else:
        simulator.pop("duration", None)
    config["simulator"] = simulator
    provenance = log.extra.get("provenance", {})
    # The producer and version are the log's own strings: keep them on their comment line.
    producer = _comment_text(log.producer)
    version = _comment_text(str(provenance.get("skelarm", "?")))
    header = (
        f"# Scenario exported from a skelarm run log on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC.\n"
        f"# Produced by {producer} (skelarm {version}); edit freely and run with\n"
        f"#   skelarm run {_comment_text(Path(path).name)}\n\n"
    )
    ordered = _plain_tree({key: config[key] for key in (*SECTIONS, *LEGACY_KEYS) if key in config})
    try:
        body = tomlio.dumps(ordered)
        text = header + body
        # Compared as text, so NaN reads back as "the same" NaN.
        readable = tomlio.dumps(tomllib.loads(text)) == body
    except (TypeError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(
            f"the config embedded in the log cannot be written as TOML: {exc}"
        ) from exc
    if not readable:
        raise ValueError("the config embedded in the log does not read back equal from TOML")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_text(path, text, CONFIG, force=force, force_hint=" (or pass --force)")


def _comment_text(text: str) -> str:
    """``text`` safe inside a one-line TOML comment (no control characters)."""
    return "".join(char if char.isprintable() else "?" for char in text)


def _plain_tree(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain_tree(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_plain_tree(v) for v in value]
    return _plain(value)


def load_reference_log(
    path: str | Path, *, key_path: tuple[str | int, ...] = ("task", "file")
) -> StateLog:
    """Load a ``.sklog.npz`` used as a reference.

    Raises `FileNotFoundError` for a missing file; any other problem with the file is a
    `ConfigError` at ``key_path``.
    """
    try:
        return StateLog.load(path)
    except LogFormatError as exc:
        if isinstance(exc.__cause__, FileNotFoundError):
            raise FileNotFoundError(
                exc.__cause__.errno, f"reference log not found: {path}", str(path)
            ) from None
        raise ConfigError([Problem(key_path, f"cannot be used: {exc}")]) from None


def run_metrics(log: StateLog, *, registry: Registry | None = None) -> dict[str, dict[str, Any]]:
    """Every applicable metric set computed on ``log``: {metric set: {name: value}}."""
    registry = registry or get_registry()
    task = task_from_log(log, registry=registry)
    results: dict[str, dict[str, Any]] = {}
    for spec in registry.metrics_for(task.type if task else None):
        if task is None:
            continue
        results[spec.name] = dict(spec.compute(log, task))
    return results
