"""Plugin loading and the registries of controllers, task types, curves, commands, metrics.

A `Registry` is built from plugins: objects (usually modules) with ``@skelarm.hookimpl``
functions. ``Registry.from_entry_points()`` loads every entry point of the group
``skelarm``; environment switches narrow that down:

* ``SKELARM_LOAD_PLUGINS=a,b`` — load only these (entry-point or distribution names;
  set but empty: load none);
* ``SKELARM_DISABLE_PLUGINS=a,b`` — skip these;
* ``SKELARM_STRICT_PLUGINS=1`` — a failing plugin raises instead of being skipped.

A plugin that fails to import, or whose hook raises or returns something malformed,
is recorded in `Registry.plugins` with its error and skipped; the rest still load.

A name (controller type, task type, reference builder, curve, command, metric set)
that two plugins provide is *ambiguous*: neither provider gets it, using it is a
`ConfigError` naming both and how to disable one, and every other name of both
plugins stays available (`Registry.conflicts`; the CLI warns). A runtime
`register_controller` call (a user's explicit choice) replaces whatever had the name.

The module-level functions (`register_controller`, `controller_types`,
`build_controller`, …) act on the process-wide default registry, which loads the
entry points on first use. A module named by an entry point may call them at import
time: while entry points load, those calls are recorded as that plugin's records
(and replayed when another registry loads the same, already imported, module).
Tests swap the default registry with `use_registry`.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import traceback
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np
import pluggy

from skelarm import hookspecs
from skelarm.config import INJECTED_CONTROLLER_KEYS, SECTIONS, ConfigError, Problem, load_toml
from skelarm.specs import (
    BatchedMetricSpec,
    CommandSpec,
    ControllerSpec,
    CurveSpec,
    MetricSpec,
    ReferenceBuilder,
    ReferenceBuilderSpec,
    TaskTypeSpec,
)

if TYPE_CHECKING:
    from skelarm.control import Controller, JointReference
    from skelarm.model import Skeleton
    from skelarm.task import Task

__all__ = [
    "ENTRY_POINT_GROUP",
    "AmbiguousNameError",
    "DuplicateNameError",
    "MetricDeclarationError",
    "PluginInfo",
    "Registry",
    "UnknownTypeError",
    "build_controller",
    "controller_types",
    "get_registry",
    "reference_builders",
    "register_controller",
    "register_reference_builder",
    "register_task_type",
    "set_registry",
    "task_types",
    "use_registry",
]

ENTRY_POINT_GROUP = "skelarm"
RUNTIME_PROVIDER = "(registered at runtime)"

# Which distribution provides each built-in name, for "pip install ..." hints when
# the name is requested but that distribution is not installed.
BUILTIN_PROVIDERS: dict[str, dict[str, str]] = {
    "controller": {
        "joint_pd": "skelarm-ctrl-classic",
        "inverse_dynamics_pd": "skelarm-ctrl-classic",
        "computed_torque": "skelarm-ctrl-classic",
        "virtual_spring_damper": "skelarm-ctrl-reaching",
        "time_varying_stiffness": "skelarm-ctrl-reaching",
        "online_shaping": "skelarm-ctrl-reaching",
        "position_dependent_shaping": "skelarm-ctrl-reaching",
        "adaptive_shaping": "skelarm-ctrl-reaching",
        "mpc": "skelarm-ctrl-mpc",
    },
    "task": {
        "reaching": "skelarm-tasks-reaching",
        "multi_target_reaching": "skelarm-tasks-reaching",
        "periodic_curve": "skelarm-tasks-tracking",
        "trajectory_tracking": "skelarm-tasks-tracking",
        "joint_trajectory_tracking": "skelarm-tasks-tracking",
    },
}


class DuplicateNameError(RuntimeError):
    """One plugin provides the same name twice, differently (the plugin is broken)."""


class MetricDeclarationError(RuntimeError):
    """A metric set's per-run and batched records (`MetricSpec.metrics`,
    `BatchedMetricSpec.metrics`) declare different metrics (the plugin is broken)."""


def _declaration_mismatch(
    name: str, per_run: Mapping[str, str], batched: Mapping[str, str]
) -> str | None:
    """What differs between a set's two declarations (None: they agree)."""
    if dict(per_run) == dict(batched):
        return None
    parts = []
    only = [metric for metric in per_run if metric not in batched]
    if only:
        parts.append(f"only per run: {', '.join(only)}")
    only = [metric for metric in batched if metric not in per_run]
    if only:
        parts.append(f"only batched: {', '.join(only)}")
    units = [
        f"{metric} ({per_run[metric]!r} per run, {batched[metric]!r} batched)"
        for metric in per_run
        if metric in batched and per_run[metric] != batched[metric]
    ]
    if units:
        parts.append(f"other units: {', '.join(units)}")
    return (
        f"metric set {name!r}: its MetricSpec.metrics and its BatchedMetricSpec.metrics "
        f"declare different metrics ({'; '.join(parts)})"
    )


class UnknownTypeError(ConfigError):
    """A requested controller or task type is not registered."""


class AmbiguousNameError(ConfigError):
    """A requested name is provided by two (or more) plugins: the user must choose one."""


def conflict_message(kind: str, name: str, providers: Iterable[str]) -> str:
    """Why an ambiguous name cannot be used, and how to choose a provider."""
    names = sorted(providers)
    both = " and ".join(names) if len(names) == 2 else ", ".join(names)
    disable = " or ".join(f"SKELARM_DISABLE_PLUGINS={n}" for n in names)
    return (
        f"{kind} {name!r} is provided by both {both}, so it is unusable until you choose one: "
        f"disable the other with {disable}, or uninstall one"
    )


@attrs.frozen
class PluginInfo:
    """One plugin as the registry saw it: where it came from, what it gave, or why it failed."""

    name: str
    distribution: str | None = None
    version: str | None = None
    provides: Mapping[str, tuple[str, ...]] = attrs.field(factory=dict)
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for ``skelarm plugins --json``)."""
        return {
            "name": self.name,
            "distribution": self.distribution,
            "version": self.version,
            "provides": {k: list(v) for k, v in self.provides.items()},
            "error": self.error,
        }


def _env_names(variable: str) -> set[str] | None:
    value = os.environ.get(variable)
    if value is None:
        return None
    return {part.strip() for part in value.split(",") if part.strip()}


def _strict_default() -> bool:
    return os.environ.get("SKELARM_STRICT_PLUGINS", "").strip() not in ("", "0", "false", "no")


def _unknown(kind: str, name: str, valid: Iterable[str], path: tuple[str, ...]) -> UnknownTypeError:
    names = sorted(valid)
    listing = ", ".join(names) if names else "none (no plugin providing them is installed)"
    message = f"is {name!r}, which is not a registered {kind} type; valid: {listing}"
    hint = BUILTIN_PROVIDERS.get(kind, {}).get(name)
    if hint:
        message += f". {name!r} is provided by {hint}: pip install {hint}"
    return UnknownTypeError([Problem(path, message)])


class Registry:
    """The controllers, task types, reference builders, curves, commands and metrics
    that a set of plugins provides, with the provider of each.

    A name two providers give is kept out of the tables and listed in ``conflicts``
    (kind, name) → providers; looking it up raises `AmbiguousNameError`.
    """

    def __init__(self, *, strict: bool | None = None) -> None:
        self.strict = _strict_default() if strict is None else strict
        self.manager = pluggy.PluginManager(hookspecs.PROJECT)
        self.manager.add_hookspecs(hookspecs)
        self.controllers: dict[str, ControllerSpec] = {}
        self.task_types: dict[str, TaskTypeSpec] = {}
        self.reference_builders: dict[str, ReferenceBuilder] = {}
        self.curves: dict[str, CurveSpec] = {}
        self.commands: dict[str, CommandSpec] = {}
        self.metrics: dict[str, MetricSpec] = {}
        self.batched_metrics: dict[str, BatchedMetricSpec] = {}
        self.providers: dict[tuple[str, str], str] = {}
        self.conflicts: dict[tuple[str, str], tuple[str, ...]] = {}
        self.distributions: dict[str, str | None] = {}
        self.plugins: list[PluginInfo] = []

    # -- construction ----------------------------------------------------------------
    @classmethod
    def from_plugins(cls, *plugins: object, strict: bool | None = None) -> Registry:
        """A registry holding exactly ``plugins`` (modules or objects with hookimpls)."""
        registry = cls(strict=strict)
        for plugin in plugins:
            registry.add_plugin(plugin)
        return registry

    @classmethod
    def from_entry_points(
        cls,
        *,
        only: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
        strict: bool | None = None,
    ) -> Registry:
        """Load installed plugins (entry-point group ``skelarm``).

        ``only``/``exclude`` filter by entry-point or distribution name; when ``only`` is
        None the ``SKELARM_LOAD_PLUGINS`` / ``SKELARM_DISABLE_PLUGINS`` variables apply.
        """
        registry = cls(strict=strict)
        registry.load_entry_points(only=only, exclude=exclude)
        return registry

    def load_entry_points(
        self, *, only: Iterable[str] | None = None, exclude: Iterable[str] = ()
    ) -> None:
        """Add the installed plugins (see `from_entry_points`) to this registry."""
        allowed = set(only) if only is not None else _env_names("SKELARM_LOAD_PLUGINS")
        denied = set(exclude) | (_env_names("SKELARM_DISABLE_PLUGINS") or set())
        for ep in sorted(
            importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name
        ):
            dist = ep.dist.name if ep.dist is not None else None
            version = ep.dist.version if ep.dist is not None else None
            names = {ep.name} | ({dist} if dist else set())
            if allowed is not None and not names & allowed:
                continue
            if names & denied:
                continue
            try:
                plugin, registered = _import_entry_point(ep)
            except (Exception, SystemExit) as exc:  # sys.exit() at import must not exit us
                self._failed(ep.name, dist, version, exc)
                continue
            self.add_plugin(
                plugin, name=ep.name, distribution=dist, version=version, records=registered
            )

    def _failed(self, name: str, dist: str | None, version: str | None, exc: BaseException) -> None:
        if self.strict:
            raise exc
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        self.plugins.append(PluginInfo(name, dist, version, error=detail))

    def add_plugin(
        self,
        plugin: object,
        *,
        name: str | None = None,
        distribution: str | None = None,
        version: str | None = None,
        records: Iterable[Any] = (),
    ) -> PluginInfo:
        """Register one plugin and collect what its hooks return (all or nothing).

        ``records`` are what the plugin registered with the ``register_*`` functions
        while it was imported; they count as its own, like its hooks' records.
        """
        name = name or getattr(plugin, "__name__", None) or type(plugin).__name__
        try:
            self.manager.register(plugin, name=name)
        except Exception as exc:
            self._failed(name, distribution, version, exc)
            return self.plugins[-1]
        try:
            # A misspelled hook (skelarm_controler) would otherwise be ignored silently.
            self.manager.check_pending()
        except pluggy.PluginValidationError as exc:
            self.manager.unregister(plugin)
            self._failed(name, distribution, version, exc)
            return self.plugins[-1]
        staged: list[tuple[str, Any]] = [(_hook_of(record), record) for record in records]
        try:
            for hook_name in hookspecs.HOOK_NAMES:
                caller = getattr(self.manager.hook, hook_name)
                for impl in caller.get_hookimpls():
                    if impl.plugin is not plugin:
                        continue
                    result = impl.function()
                    staged += [(hook_name, record) for record in self._check(hook_name, result)]
            provides = self._commit(staged, distribution or name)
        except (Exception, SystemExit) as exc:  # a malformed plugin: report, skip, go on
            self.manager.unregister(plugin)
            self._failed(name, distribution, version, exc)
            return self.plugins[-1]
        self.distributions[distribution or name] = version
        info = PluginInfo(name, distribution, version, provides=provides)
        self.plugins.append(info)
        return info

    _RECORD_TYPES: Mapping[str, type] = {
        "skelarm_controllers": ControllerSpec,
        "skelarm_task_types": TaskTypeSpec,
        "skelarm_reference_builders": ReferenceBuilderSpec,
        "skelarm_curves": CurveSpec,
        "skelarm_commands": CommandSpec,
        "skelarm_metrics": MetricSpec,
        "skelarm_batched_metrics": BatchedMetricSpec,
    }

    _KINDS: Mapping[str, tuple[str, str]] = {
        "skelarm_controllers": ("controller", "controllers"),
        "skelarm_task_types": ("task type", "task_types"),
        "skelarm_reference_builders": ("reference builder", "reference_builders"),
        "skelarm_curves": ("curve", "curves"),
        "skelarm_commands": ("command", "commands"),
        "skelarm_metrics": ("metric set", "metrics"),
        "skelarm_batched_metrics": ("batched metric set", "batched_metrics"),
    }

    def _check(self, hook_name: str, result: Any) -> list[Any]:
        if result is None:
            return []
        expected = self._RECORD_TYPES[hook_name]
        records = list(result)
        for record in records:
            if not isinstance(record, expected):
                raise TypeError(
                    f"{hook_name} returned {record!r}, expected {expected.__name__} records"
                )
        return records

    def _table(self, hook_name: str) -> tuple[str, dict[str, Any]]:
        kind, attribute = self._KINDS[hook_name]
        return kind, getattr(self, attribute)

    def _commit(
        self, staged: list[tuple[str, Any]], provider: str, *, replace: bool = False
    ) -> dict[str, tuple[str, ...]]:
        """Add one provider's records.

        The same name twice from this provider is a `DuplicateNameError` (unless the two
        records are equal). A name another provider already gave becomes a conflict —
        unless ``replace`` (a runtime registration), which takes the name over.
        """
        mine: dict[tuple[str, str], Any] = {}
        for hook_name, record in staged:
            key = (self._table(hook_name)[0], self._record_name(record))
            if key in mine and mine[key] != record:
                raise DuplicateNameError(
                    f"{key[0]} {key[1]!r} is provided twice by {provider} (two different records)"
                )
            mine[key] = record
        if not replace:
            self._check_metric_declarations(mine, provider)
        provides: dict[str, list[str]] = {}
        for hook_name, record in staged:
            kind, table = self._table(hook_name)
            name = self._record_name(record)
            if name in provides.get(kind, []):
                continue
            provides.setdefault(kind, []).append(name)
            key = (kind, name)
            other = self.providers.get(key)
            if not replace and key in self.conflicts:
                if provider not in self.conflicts[key]:
                    self.conflicts[key] = (*self.conflicts[key], provider)
                continue
            if not replace and other is not None and other != provider:
                # Neither provider wins: the user chooses (see `conflict_message`).
                del table[name]
                del self.providers[key]
                self.conflicts[key] = (other, provider)
                continue
            self.conflicts.pop(key, None)
            table[name] = record.builder if isinstance(record, ReferenceBuilderSpec) else record
            self.providers[key] = provider
        return {k: tuple(v) for k, v in provides.items()}

    def _check_metric_declarations(
        self, mine: Mapping[tuple[str, str], Any], provider: str
    ) -> None:
        """A `MetricDeclarationError` when a metric set's per-run and batched records
        (both this provider's, or one of them another's registered before) both declare
        their metrics and the declarations differ: a study's batched table and a single
        run's would not have the same columns, and ``--plot`` checks names against one."""
        for kind, name in mine:
            if kind not in ("metric set", "batched metric set"):
                continue
            if kind == "batched metric set" and ("metric set", name) in mine:
                continue  # compared from its per-run record
            own_per_run = kind == "metric set"
            per_run = mine[kind, name] if own_per_run else self.metrics.get(name)
            other_kind = "batched metric set" if own_per_run else "metric set"
            batched = (
                mine.get((other_kind, name), self.batched_metrics.get(name))
                if own_per_run
                else mine[kind, name]
            )
            if per_run is None or batched is None:
                continue
            if per_run.metrics is None or batched.metrics is None:
                continue
            problem = _declaration_mismatch(name, per_run.metrics, batched.metrics)
            if problem is None:
                continue
            if (other_kind, name) in mine:
                raise MetricDeclarationError(f"{problem}, both in {provider}")
            other = self.providers.get((other_kind, name))
            which = "batched" if own_per_run else "per-run"
            raise MetricDeclarationError(f"{problem}; the {which} record is {other}'s")

    @staticmethod
    def _record_name(record: Any) -> str:
        return record.task_type if isinstance(record, ReferenceBuilderSpec) else record.name

    # -- programmatic registration -----------------------------------------------------
    def register(self, record: Any, *, provider: str = RUNTIME_PROVIDER) -> None:
        """Add one record (ControllerSpec, TaskTypeSpec, …), replacing whatever had its
        name (a runtime registration is the user's explicit choice)."""
        self._commit([(_hook_of(record), record)], provider, replace=True)

    # -- lookups ---------------------------------------------------------------------
    def check_unambiguous(self, kind: str, name: str, path: tuple[str | int, ...]) -> None:
        """Raise `AmbiguousNameError` at ``path`` when two plugins provide ``name``."""
        providers = self.conflicts.get((kind, name))
        if providers is not None:
            message = conflict_message(kind, name, providers)
            raise AmbiguousNameError([Problem(path, f"is {name!r}: {message}")])

    def controller(
        self, name: str, path: tuple[str, ...] = ("controller", "type")
    ) -> ControllerSpec:
        """The controller type ``name``; an unknown name lists the valid ones."""
        self.check_unambiguous("controller", name, path)
        try:
            return self.controllers[name]
        except KeyError:
            raise _unknown("controller", name, self.controllers, path) from None

    def task_type(self, name: str, path: tuple[str, ...] = ("task", "type")) -> TaskTypeSpec:
        """The task type ``name``; an unknown name lists the valid ones."""
        self.check_unambiguous("task type", name, path)
        try:
            return self.task_types[name]
        except KeyError:
            raise _unknown("task", name, self.task_types, path) from None

    def reference_builder(self, task_type: str) -> ReferenceBuilder | None:
        """The joint-reference builder for ``task_type`` (a dedicated one wins over the
        task type's); `AmbiguousNameError` when two plugins provide one."""
        self.check_unambiguous("reference builder", task_type, ("task", "type"))
        if task_type in self.reference_builders:
            return self.reference_builders[task_type]
        spec = self.task_types.get(task_type)
        return spec.reference_builder if spec is not None else None

    def provider_of(self, kind: str, name: str) -> str | None:
        """The distribution (or plugin name) that provides ``name``; kind is e.g. "controller"."""
        return self.providers.get((kind, name))

    def metrics_for(self, task_type: str | None) -> list[MetricSpec]:
        """The metric sets that apply to runs of ``task_type`` (ambiguous ones are left out)."""
        return [
            spec
            for spec in self.metrics.values()
            if spec.task_types is None or (task_type is not None and task_type in spec.task_types)
        ]

    def batched_metric(self, name: str) -> BatchedMetricSpec | None:
        """The batched form of the metric set ``name``, if a plugin provides one (an
        ambiguous one counts as none: the per-run metric set is used)."""
        return self.batched_metrics.get(name)

    def declared_metrics(self, name: str) -> Mapping[str, str] | None:
        """The metric set ``name``'s declared {metric: unit} (`MetricSpec.metrics`, else
        its batched form's); None when the set declares none or is not provided."""
        spec = self.metrics.get(name)
        if spec is None:
            return None
        if spec.metrics is not None:
            return spec.metrics
        batched = self.batched_metrics.get(name)
        return batched.metrics if batched is not None else None

    def conflict_warnings(self) -> list[str]:
        """One line per ambiguous name (for ``skelarm run``, ``plugins``, the seed scripts)."""
        return [
            conflict_message(kind, name, providers)
            for (kind, name), providers in sorted(self.conflicts.items())
        ]

    @property
    def errors(self) -> list[PluginInfo]:
        """Plugins that failed to load."""
        return [info for info in self.plugins if info.error]


def _hook_of(record: Any) -> str:
    """The hook whose records have ``record``'s type."""
    for hook_name, record_type in Registry._RECORD_TYPES.items():
        if isinstance(record, record_type):
            return hook_name
    raise TypeError(f"cannot register {record!r}: not a skelarm record (ControllerSpec, …)")


# --------------------------------------------------------------------------------------
# Import-time registration by entry-point modules
# --------------------------------------------------------------------------------------
# While an entry point's module is imported, ``register_*`` calls are collected here (a
# stack: an import may trigger another entry point's import) instead of going to a
# registry, and credited to that plugin. They are also remembered per entry point: a
# module is imported once per process, but several registries may load it.
_capturing: list[list[Any]] = []
_registered_at_import: dict[tuple[str, str, str | None], list[Any]] = {}


def _import_entry_point(ep: importlib.metadata.EntryPoint) -> tuple[object, list[Any]]:
    """Load ``ep``; returns the plugin object and what it registered while importing."""
    key = (ep.name, ep.value, ep.dist.name if ep.dist is not None else None)
    captured: list[Any] = []
    _capturing.append(captured)
    try:
        plugin = ep.load()
    finally:
        _capturing.pop()
    if captured:
        _registered_at_import[key] = captured
    return plugin, list(_registered_at_import.get(key, ()))


def _register(record: Any, *, only_if_new: bool = False) -> None:
    """Register ``record`` with the default registry, or credit it to the plugin being
    imported. ``only_if_new``: leave an existing name alone (idempotent registration)."""
    kind, name = Registry._KINDS[_hook_of(record)][0], Registry._record_name(record)
    if _capturing:
        captured = _capturing[-1]
        same = [
            r
            for r in captured
            if (_hook_of(r), Registry._record_name(r)) == (_hook_of(record), name)
        ]
        if same and only_if_new:
            return
        for old in same:  # a module registering a name twice: the later call wins
            captured.remove(old)
        captured.append(record)
        return
    registry = get_registry()
    if only_if_new and ((kind, name) in registry.providers or (kind, name) in registry.conflicts):
        return
    registry.register(record)


# --------------------------------------------------------------------------------------
# The process-wide default registry and the seed API on top of it
# --------------------------------------------------------------------------------------
_default: Registry | None = None


def get_registry() -> Registry:
    """The default registry, loading installed entry points on first use."""
    global _default
    if _default is None:
        # Installed first, so that code running while the plugins load sees the
        # registry being built rather than starting another one.
        registry = _default = Registry()
        try:
            registry.load_entry_points()
        except BaseException:
            _default = None
            raise
    return _default


def set_registry(registry: Registry | None) -> None:
    """Replace the default registry (None: reload entry points on next use)."""
    global _default
    _default = registry


def use_registry(registry: Registry) -> contextlib.AbstractContextManager[Registry]:
    """Make ``registry`` the default inside a ``with`` block (which it gives ``as``)."""
    return _Using(registry)


class _Using:
    """`use_registry`'s context manager: a class, not a generator (a study enters
    three per variant, and a generator's costs three times as much)."""

    __slots__ = ("previous", "registry")

    def __init__(self, registry: Registry) -> None:
        self.registry = registry
        self.previous: Registry | None = None

    def __enter__(self) -> Registry:
        global _default
        self.previous, _default = _default, self.registry
        return self.registry

    def __exit__(self, *exc: object) -> None:
        global _default
        _default = self.previous


def register_controller(
    name: str,
    builder: Callable[..., Controller],
    *,
    summary: str = "",
    defaults: Mapping[str, Any] | None = None,
    deterministic: bool = True,
) -> None:
    """Register the controller type ``name``: ``builder(params, skeleton, task)``.

    Registering a name again replaces it (also one a plugin provides). Called while an
    entry point's module is imported, it registers for that plugin.
    """
    _register(ControllerSpec(name, builder, summary, defaults or {}, deterministic))


def register_task_type(name: str, **fields: Any) -> None:
    """Register the task type ``name``; idempotent: an existing name is left as it is.

    ``fields`` are `TaskTypeSpec` fields (``validate``, ``overlay``, …); given any,
    the registration replaces an existing task type of that name.
    """
    _register(TaskTypeSpec(name, **fields), only_if_new=not fields)


def register_reference_builder(
    task_type: str, builder: Callable[[Skeleton, Task], JointReference]
) -> None:
    """Register the joint-reference builder of ``task_type``: ``builder(skeleton, task)``
    returns the `JointReference` a tracking controller follows (replaces an earlier one)."""
    _register(ReferenceBuilderSpec(task_type, _two_argument_builder(builder)))


@attrs.frozen
class _TwoArgumentBuilder:
    """Adapts ``builder(skeleton, task)`` to the hook form ``builder(task, skeleton, dt)``."""

    builder: Callable[[Skeleton, Task], JointReference]

    def __call__(self, task: Task, skeleton: Skeleton, dt: float) -> JointReference:
        return self.builder(skeleton, task)


def _two_argument_builder(builder: Callable[[Skeleton, Task], JointReference]) -> ReferenceBuilder:
    return _TwoArgumentBuilder(builder)


def controller_types() -> tuple[str, ...]:
    """Names of the usable controller types, sorted (ambiguous ones left out)."""
    return tuple(sorted(get_registry().controllers))


def task_types() -> tuple[str, ...]:
    """Names of the usable task types, sorted (ambiguous ones left out)."""
    return tuple(sorted(get_registry().task_types))


def reference_builders() -> tuple[str, ...]:
    """The task types that have a joint-reference builder, sorted."""
    registry = get_registry()
    names = set(registry.reference_builders) | {
        name for name, spec in registry.task_types.items() if spec.reference_builder is not None
    }
    return tuple(sorted(n for n in names if ("reference builder", n) not in registry.conflicts))


def controller_table(source: Mapping[str, Any] | str | Path) -> dict[str, Any]:
    """The ``[controller]`` table of ``source``: a mapping (the table itself, or a whole
    config holding one), a TOML file path, or a bare type name."""
    if isinstance(source, Path) or (isinstance(source, str) and source.endswith(".toml")):
        config = load_toml(source)
        if not isinstance(config.get("controller"), Mapping):
            raise ConfigError([Problem(("controller",), "is required")], str(source))
        return dict(config["controller"])
    if isinstance(source, str):
        return {"type": source}
    if isinstance(source.get("controller"), Mapping):
        return dict(source["controller"])
    return dict(source)


_FLOAT64 = np.dtype(np.float64)


def _floats(values: Any) -> list[float]:
    """``[float(v) for v in values]``; a 1-D float64 array (a `Simulator`'s gravity) in
    one C call, the same floats (4 → 0.8 µs: a study builds a controller per run)."""
    if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.ndim == 1:
        return values.tolist()
    return [float(v) for v in values]


def build_controller(
    source: Mapping[str, Any] | str | Path,
    *,
    skeleton: Skeleton,
    task: Task,
    dt: float = 0.002,
    gravity: Any = (0.0, 0.0),
    friction: Any = 0.0,
    registry: Registry | None = None,
) -> Controller:
    """Build a controller from a ``[controller]`` table (or file, or type name).

    The builder receives the table without ``type`` plus the simulator's
    ``params["dt"]``, ``params["gravity"]`` and ``params["friction"]``.
    Errors are `ConfigError` with key paths under ``[controller]``.
    """
    table = controller_table(source)
    kind = table.pop("type", None)
    if kind is None:
        raise ConfigError([Problem(("controller", "type"), "is required")])
    if not isinstance(kind, str):
        raise ConfigError([Problem(("controller", "type"), f"must be a string, got {kind!r}")])
    spec = (registry or get_registry()).controller(kind)
    clashes = [key for key in INJECTED_CONTROLLER_KEYS if key in table]
    if clashes:
        raise ConfigError(
            [
                Problem(("controller", key), f"is set by [simulator].{key}; remove it here")
                for key in clashes
            ]
        )
    table["dt"] = float(dt)
    table["gravity"] = _floats(gravity)
    table["friction"] = (
        friction if isinstance(friction, int | float) else [float(v) for v in friction]
    )
    try:
        return spec.builder(table, skeleton, task)
    except ConfigError as exc:
        # Paths relative to the table are nested under [controller]; paths already rooted
        # at a section (e.g. [task].pose from the task's reference builder) stay as they are.
        if exc.problems and exc.problems[0].path[:1] not in [(name,) for name in SECTIONS]:
            raise exc.under(("controller",)) from None
        raise
