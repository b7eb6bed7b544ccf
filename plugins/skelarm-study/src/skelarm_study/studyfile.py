"""The study file: a base scenario and the variants to run of it.

::

    scenario = "reach.toml"          # a scenario file (relative to this file), or a
                                     # [scenario] table holding [scenario.skeleton] …
    repeats = 1                      # run every variant this many times (column "repeat")

    [grid]                           # every combination (cartesian product), first key slowest
    "controller.kp" = [100.0, 200.0]
    "task.target.pos" = [[0.55, 1.21], [0.5, 1.0]]

    [zip]                            # lists of one length, taken side by side
    "controller.kd" = [20.0, 30.0]
    "simulator.dt" = [0.002, 0.001]

    [random]                         # seeded samples
    samples = 100
    seed = 7
    "skeleton.link.2.mass" = { uniform = [0.5, 1.5] }
    "initial.q" = { normal = [[30.0, 60.0], [2.0, 2.0]] }   # mean, std (element-wise)
    "controller.type" = { choice = ["joint_pd", "computed_torque"] }

    [controllers.joint_pd]           # the [controller] table a varied controller.type gets
    kp = 300.0

The blocks combine as a product: every grid point × every zip row × every random
sample × every repeat. Key paths are those of `skelarm_study.keypaths` (list positions
count from 1). Every problem — a bad key path, a value the scenario rejects in any
variant — is one `ConfigError` naming this file and the key, raised by `load_study`
(key paths and block shapes) or `Study.check` (every variant built) before anything runs.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import marshal
import math
import operator
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from skelarm.config import ConfigError, Problem, load_toml
from skelarm.plugins import Registry
from skelarm.scenario import Scenario, SectionMemo, scenario_from_config
from skelarm_study.keypaths import (
    KeyPathError,
    SharedWriter,
    parse_key_path,
    set_value,
    with_values_shared,
)
from skelarm_study.runs import runs_text

__all__ = ["RunMemo", "Study", "load_study", "study_from_config"]

TOP_LEVEL = ("scenario", "repeats", "description", "grid", "zip", "random", "controllers")
DISTRIBUTIONS = ("uniform", "normal", "choice")
MAX_LISTED = 20
"""Problems listed in one error before the rest are counted."""
MAX_RUNS = 10_000_000
"""The most runs one study may have: its variants are made up front and kept in memory
(a grid of ten keys with ten values each would be 10¹⁰ of them)."""


def _quoted(key: str) -> str:
    return json.dumps(key)  # how TOML writes a dotted key: "controller.kp"


@attrs.frozen(eq=False)
class Study:
    """A parsed study: the base scenario config, the varied key paths and every variant.

    Plain data (picklable; what a cluster worker receives). ``variants[i]`` maps each
    key path to its value in variant ``i``; ``origins`` maps each key path to the study
    file table that sets it (``"grid"``, ``"zip"``, ``"random"``).
    """

    source: str
    base: dict[str, Any]
    base_dir: str | None
    keys: tuple[str, ...]
    origins: dict[str, str]
    variants: tuple[dict[str, Any], ...]
    repeats: int = 1
    controllers: dict[str, dict[str, Any]] = attrs.field(factory=dict)
    description: str = ""
    base_source: str | None = None
    """The base scenario's file (None: inline tables), named by its problems."""

    def __len__(self) -> int:
        """Number of runs: variants × repeats."""
        return len(self.variants) * self.repeats

    def values(self, run: int) -> dict[str, Any]:
        """The varied values of run ``run`` (0-based; the repeats of a variant are adjacent)."""
        return self.variants[run // self.repeats]

    def repeat(self, run: int) -> int:
        """Which repeat (0-based) of its variant run ``run`` is."""
        return run % self.repeats

    def config(self, run: int) -> dict[str, Any]:
        """The scenario config of run ``run``: the base with the run's values set.

        A varied ``controller.type`` first replaces the whole ``[controller]`` table by
        ``[controllers.<type>]`` (or by the type alone, i.e. its defaults), as an
        override file that changes the type does; other ``controller.*`` keys follow.
        """
        return copy.deepcopy(self.shared_config(run))

    def shared_config(self, run: int) -> dict[str, Any]:
        """`config` sharing every table the run's values leave alone with ``base``: only
        for readers that copy what they keep (never mutate it)."""
        values = self.values(run)
        config = dict(self.base)
        kind = values.get("controller.type")
        if kind is not None:
            config["controller"] = {**copy.deepcopy(self.controllers.get(kind, {})), "type": kind}
        return with_values_shared(
            config, {k: v for k, v in values.items() if k != "controller.type"}
        )

    def controller_type(self, run: int) -> Any:
        """Run ``run``'s ``[controller].type`` (None when its config has none)."""
        kind = self.values(run).get("controller.type")
        if kind is not None:
            return kind
        table = self.base.get("controller")
        return table.get("type") if isinstance(table, Mapping) else None

    def scenario(
        self, run: int, *, registry: Registry | None = None, memo: SectionMemo | None = None
    ) -> Scenario:
        """Run ``run``'s `Scenario`; its problems are a `ConfigError` naming the study file
        and the varied key that caused them (or the study's table, or the base scenario
        file, that holds the mistake). ``memo`` (shared by the calls for many runs)
        builds the tables they share once: the scenario is the same either way."""
        try:
            return self._build(run, registry, memo)
        except _RunProblems as exc:
            raise ConfigError(_Attribution(self, registry).problems([exc]), self.source) from None

    def _build(self, run: int, registry: Registry | None, memo: SectionMemo | None) -> Scenario:
        """`scenario`, its problems raised as they are (`_RunProblems`)."""
        try:
            # scenario_from_config copies what it keeps
            config = memo.take_config(self, run) if isinstance(memo, RunMemo) else None
            if config is None:
                config = self.shared_config(run)
        except KeyPathError as exc:
            raise _RunProblems(run, key_error=exc) from None
        try:
            return scenario_from_config(
                config,
                source=f"{self.source} (run {run})",
                base_dir=self.base_dir,
                registry=registry,
                memo=memo,
            )
        except ConfigError as exc:
            raise _RunProblems(run, problems=exc.problems) from None

    def check(
        self,
        *,
        registry: Registry | None = None,
        memo: SectionMemo | None = None,
        runs: Iterable[int] | None = None,
    ) -> list[Scenario]:
        """Build every run's scenario; one `ConfigError` listing every problem found
        (a problem that many runs share once, with their run numbers).

        ``memo``: what was parsed ahead for these runs (`RunMemo`, from
        `skelarm_study.references.prebuild_references`); the scenarios are the same.
        ``runs``: build only these runs (e.g. `probe_runs`), in this order; None: all."""
        scenarios: list[Scenario] = []
        failed: list[_RunProblems] = []
        if memo is None:
            memo = RunMemo()  # the variants' untouched tables are built once
        for run in range(len(self)) if runs is None else runs:
            try:
                scenarios.append(self._build(run, registry, memo))
            except _RunProblems as exc:
                failed.append(exc)
        if failed:
            problems = _Attribution(self, registry).problems(failed)
            raise ConfigError(_capped(problems), self.source)
        return scenarios

    def probe_runs(self) -> list[int]:
        """The runs a quick check builds (``skelarm study --dry-run`` of a big study):
        for each varied key path and each of its distinct values (told apart by
        ``repr``), the first run that takes it; run 0 when nothing is varied. Every
        value of every key is checked in some run, but not every combination of them
        (each variant's repeats build the same scenario, so only its first is taken)."""
        first: set[int] = {0}
        for key in self.keys:
            values = list(map(operator.itemgetter(key), self.variants))
            # The variants share each grid value's object: one lookup per object (the
            # reversed pairs leave each object's first variant), then one per value.
            variants = range(len(values) - 1, -1, -1)
            by_object = dict(zip(map(id, reversed(values)), variants, strict=True))
            seen: set[str] = set()
            for variant in sorted(by_object.values()):
                token = repr(values[variant])
                if token not in seen:
                    seen.add(token)
                    first.add(variant)
        return [variant * self.repeats for variant in sorted(first)]

    @property
    def fingerprint(self) -> str:
        """A digest of what the study runs (base, variants, controller tables): a resumed
        study must be the same study."""
        text = json.dumps(
            [self.base, list(self.variants), self.repeats, self.controllers],
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(text.encode()).hexdigest()


class RunMemo(SectionMemo):
    """A `SectionMemo` for a study's runs: it also keeps a run's config, made once for
    the run's reference request and its scenario (`Study.scenario` takes it: a task
    parsed ahead with `SectionMemo.task` from that config's very ``[task]`` table is
    parsed once), and knows a table it has read before by its identity (the runs share
    the study's base tables, which do not change while the study builds)."""

    def __init__(self) -> None:
        super().__init__()
        self.configs: dict[tuple[Study, int], dict[str, Any]] = {}
        self._keys: dict[tuple[int, ...], tuple[tuple[Any, ...], str]] = {}
        # id(base table) -> (the table, its content marshalled): see `copy`.
        self._copies: dict[int, tuple[Any, bytes]] = {}
        self._noted: Study | None = None
        self._writer: SharedWriter | None = None

    def _note(self, study: Study) -> None:
        """Know ``study``'s base tables (the tables its runs' configs share), once."""
        if study is self._noted:
            return
        self._noted = study
        # The runs' values written into the base with each key path walked once (not
        # with a varied controller type: a run's [controller] table is then its own).
        varied_type = "controller.type" in study.keys
        self._writer = None if varied_type else SharedWriter.of(study.base, study.keys)
        for table in study.base.values():
            data = _marshalled(table)
            if data is not None:
                self._copies[id(table)] = (table, data)

    def copy(self, table: Any) -> Any:
        """`SectionMemo.copy`; a base table of a study built with this memo (which stays
        as it is while the study builds) from its content marshalled once: the same
        plain data (`marshal` keeps every value and key order exactly), a third of the
        time of copying it item by item (a study's scenarios keep a copy per run)."""
        known = self._copies.get(id(table))
        if known is not None and known[0] is table:
            return marshal.loads(known[1])
        return super().copy(table)

    def _key(self, *tables: Any) -> str:
        # The runs' configs share the study's base tables (`Study.shared_config`), which
        # stay as they are while the study builds: each table's content is read once.
        ids = tuple(map(id, tables))
        known = self._keys.get(ids)
        # Equal ids: as many tables. Compared by identity in C (map, not a generator:
        # four lookups per run).
        if known is not None and all(map(operator.is_, known[0], tables)):
            return known[1]
        key = super()._key(*tables)
        self._keys[ids] = (tables, key)  # holds the tables: their ids stay theirs
        return key

    def config(self, study: Study, run: int) -> dict[str, Any]:
        """``study.shared_config(run)``, kept for the run's `Study.scenario` (read only)."""
        self._note(study)
        config = self.configs.get((study, run))
        if config is None:
            writer = self._writer
            made = study.shared_config(run) if writer is None else writer.write(study.values(run))
            config = self.configs[study, run] = made
        return config

    def take_config(self, study: Study, run: int) -> dict[str, Any] | None:
        """The config `config` kept for the run, taken out (None: none kept)."""
        self._note(study)
        return self.configs.pop((study, run), None)


_PLAIN_TYPES = frozenset({str, int, float, bool, type(None)})


def _plain(value: Any) -> bool:
    """Whether ``value`` is TOML-like data of exact built-in types only: tables with
    string keys, lists, strings, numbers, booleans (what `marshal` gives back as is)."""
    kind = type(value)
    if kind is dict:
        return all(type(k) is str and _plain(v) for k, v in value.items())
    if kind is list:
        return all(map(_plain, value))
    return kind in _PLAIN_TYPES


def _marshalled(table: Any) -> bytes | None:
    """``table`` marshalled (format 2: no shared references, so a list that appears
    twice reads back as two, as `skelarm.tomlio.copy_data` copies it), or None when it
    is not plain data (`_plain`)."""
    try:
        return marshal.dumps(table, 2) if _plain(table) else None
    except (RecursionError, ValueError):
        return None


class _RunProblems(Exception):
    """What went wrong in one run's build: a key path that does not fit its config, or
    the scenario's problems (not yet attributed to the study's keys)."""

    def __init__(
        self,
        run: int,
        *,
        problems: tuple[Problem, ...] = (),
        key_error: KeyPathError | None = None,
    ) -> None:
        super().__init__(run)
        self.run = run
        self.problems = problems
        self.key_error = key_error


Blame = tuple[tuple[Any, ...], str, str | None, str | None]
"""Where a problem is (a key path in the study file), its text before and after the
run numbers (after: None when it names none) and the file it is in (None: the study's)."""


class _Attribution:
    """Turns the runs' scenario problems into the study file's: each is blamed on the
    varied key whose path it lies on (the longest such key; for a problem about a
    table, the key it names), on the ``[controllers.<type>]`` table that holds the bad
    key, or on the base scenario when the base alone has it (named once, by its file
    or as ``[scenario…]``); only what none of these explains is told by run and
    values. A problem that several runs share is one line listing the runs."""

    def __init__(self, study: Study, registry: Registry | None) -> None:
        self.study = study
        self.registry = registry
        self._base: set[tuple[Any, str]] | None = None

    def problems(self, failed: list[_RunProblems]) -> list[Problem]:
        """The study file's problems for these runs' failures, in the order found."""
        runs: dict[Blame, list[int]] = {}
        for failure in failed:
            for blame in self._blamed(failure):
                numbers = runs.setdefault(blame, [])
                if failure.run not in numbers:
                    numbers.append(failure.run)
        out = []
        for (where, before, after, source), numbers in runs.items():
            text = before if after is None else before + _runs_text(numbers) + after
            out.append(Problem(where, text, source))
        return out

    def _blamed(self, failure: _RunProblems) -> list[Blame]:
        study, run = self.study, failure.run
        exc = failure.key_error
        if exc is not None:
            if exc.key in study.origins:
                return [((study.origins[exc.key], _quoted(exc.key)), "(", f"): {exc}", None)]
            return [((), "", f"{self._values(run)}: {exc}", None)]
        out: list[Blame] = []
        for problem in failure.problems:
            text = str(problem) if problem.path else problem.message
            kind = study.values(run).get("controller.type")
            key = self._culprit(problem, kind)
            if key is not None:
                value = study.values(run)[key]
                where: tuple[Any, ...] = (study.origins[key], _quoted(key))
                out.append((where, f"= {value!r} (", f"): {text}", None))
            elif self._controllers_key(problem, kind) is not None:
                if len(problem.path) > 1:  # a key of the table
                    where = ("controllers", kind, *tuple(problem.path)[1:])
                    out.append((where, problem.message, None, problem.source))
                else:  # the table: format_path would take its name for a key
                    out.append(((), f"[controllers.{kind}] {problem.message}", None, None))
            elif (tuple(problem.path), problem.message) in self._base_problems():
                out.append(self._base_problem(problem))
            else:
                out.append(((), "", f"{self._values(run)}: {text}", None))
        return out

    def _culprit(self, problem: Problem, kind: Any) -> str | None:
        """The varied key the problem lies on (None: none, or the run's
        ``[controllers.<type>]`` table holds the key it is about)."""
        path = tuple(problem.path)
        best: tuple[int, str] | None = None
        for key in self.study.keys:
            if key == "controller.type":
                continue
            segments = parse_key_path(key)
            if path[: len(segments)] == segments:
                rank = 2 * len(segments)  # the problem is about the key's value
            elif segments[: len(path)] == path and _names(problem, segments[len(path)]):
                rank = 2 * len(path) + 1  # about its table, naming the key
            else:
                continue
            if best is None or rank > best[0]:
                best = (rank, key)
        if best is not None:
            return best[1]
        if kind is not None and path[:1] == ("controller",):
            # The run's [controller] table is the varied type's own.
            return None if self._controllers_key(problem, kind) else "controller.type"
        # A problem about a table that holds a varied key the problem does not name.
        for key in self.study.keys:
            if path and parse_key_path(key)[: len(path)] == path:
                return key
        return None

    def _controllers_key(self, problem: Problem, kind: Any) -> str | None:
        """The key of ``[controllers.<kind>]`` that the problem is about (None: none)."""
        path = tuple(problem.path)
        if kind is None or path[:1] != ("controller",):
            return None
        table = self.study.controllers.get(kind, {})
        if len(path) > 1:
            return str(path[1]) if path[1] in table else None
        return next((name for name in table if _names(problem, name)), None)

    def _base_problems(self) -> set[tuple[Any, str]]:
        """The problems of the base scenario alone (built once, only when needed)."""
        if self._base is None:
            self._base = set()
            study = self.study
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the runs warned already
                    scenario_from_config(
                        study.base, base_dir=study.base_dir, registry=self.registry
                    )
            except ConfigError as exc:
                self._base = {(tuple(p.path), p.message) for p in exc.problems}
        return self._base

    def _base_problem(self, problem: Problem) -> Blame:
        """A base scenario's problem, named in its file (or under ``[scenario]``)."""
        if self.study.base_source is not None:
            return (tuple(problem.path), problem.message, None, self.study.base_source)
        return (("scenario", *problem.path), problem.message, None, problem.source)

    def _values(self, run: int) -> str:
        values = ", ".join(f"{k} = {v!r}" for k, v in self.study.values(run).items())
        return f" ({values})" if values else ""


def _names(problem: Problem, segment: Any) -> bool:
    """Whether a problem about a table names its key ``segment`` (``unknown key 'kp'``)."""
    return isinstance(segment, str) and f"'{segment}'" in problem.message


def _runs_text(runs: list[int]) -> str:
    """``run 3``, ``runs 0, 2`` or ``runs 0-9, 12`` (`runs_text`, at most ten pieces shown)."""
    return f"{'run' if len(runs) == 1 else 'runs'} {runs_text(runs, limit=10)}"


def _capped(problems: list[Problem]) -> list[Problem]:
    if len(problems) <= MAX_LISTED:
        return problems
    rest = len(problems) - MAX_LISTED
    return [*problems[:MAX_LISTED], Problem((), f"… and {rest} more problem(s)")]


# --------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------
def load_study(path: str | Path) -> Study:
    """Read a study file (see the module docstring); `ConfigError` names the file and key."""
    path = Path(path)
    return study_from_config(load_toml(path), source=str(path), base_dir=path.parent)


def study_from_config(
    data: Mapping[str, Any], *, source: str = "study", base_dir: str | Path | None = None
) -> Study:
    """A `Study` from a parsed study mapping; ``base_dir`` resolves ``scenario = "FILE"``."""
    problems: list[Problem] = []
    for key in data:
        if key not in TOP_LEVEL:
            problems.append(Problem((key,), f"is not a study key (valid: {', '.join(TOP_LEVEL)})"))
    base, scenario_dir, base_source = _base_scenario(data, base_dir, problems)
    repeats = _whole_number(
        data.get("repeats", 1), ("repeats",), problems, minimum=1, maximum=MAX_RUNS
    )
    runs = repeats
    blocks: list[list[dict[str, Any]]] = []
    origins: dict[str, str] = {}
    for name, parse in (("grid", _grid), ("zip", _zipped), ("random", _random)):
        table = data.get(name)
        if table is None:
            continue
        if not isinstance(table, Mapping):
            problems.append(Problem((name,), "must be a table"))
            continue
        rows = parse(table, problems)
        runs *= max(len(rows), 1)
        for key in table:
            if name == "random" and key in ("samples", "seed"):
                continue
            if key in origins:
                problems.append(
                    Problem((name, _quoted(key)), f"is also varied in [{origins[key]}]")
                )
            origins.setdefault(key, name)
        blocks.append(rows)
    if runs > MAX_RUNS:
        problems.append(
            Problem((), f"has {runs:,} runs; at most {MAX_RUNS:,} fit in one study (split it)")
        )
    controllers = _controller_tables(data.get("controllers", {}), problems)
    _check_controller_tables_used(data, controllers, "controller.type" in origins, problems)
    if problems:
        raise ConfigError(problems, source)
    variants = tuple(
        {k: v for part in combination for k, v in part.items()}
        for combination in itertools.product(*blocks)
    )
    keys = tuple(origins)
    study = Study(
        source=source,
        base=base,
        base_dir=None if scenario_dir is None else str(scenario_dir),
        keys=keys,
        origins=origins,
        variants=variants,
        repeats=repeats,
        controllers=controllers,
        description=str(data.get("description", "")),
        base_source=base_source,
    )
    _check_key_paths(study)
    return study


def _base_scenario(
    data: Mapping[str, Any], base_dir: str | Path | None, problems: list[Problem]
) -> tuple[dict[str, Any], Path | None, str | None]:
    """The base config, the folder its relative paths start from and its file (None:
    inline)."""
    given = data.get("scenario")
    here = Path(base_dir) if base_dir is not None else None
    if isinstance(given, str):
        path = Path(given) if here is None else here / given
        try:
            return load_toml(path), path.parent, str(path)
        except ConfigError as exc:
            problems.append(Problem(("scenario",), f"= {given!r}: {exc}"))
            return {}, None, None
    if isinstance(given, Mapping):
        return copy.deepcopy(dict(given)), here, None
    problems.append(
        Problem(("scenario",), "is required: a scenario file name or a [scenario] table")
    )
    return {}, None, None


def _whole_number(
    value: Any,
    path: tuple[str, ...],
    problems: list[Problem],
    minimum: int,
    maximum: int | None = None,
) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        problems.append(Problem(path, f"must be a whole number >= {minimum}, got {value!r}"))
        return minimum
    if maximum is not None and value > maximum:
        shown = f"{value:,}" if value < 10**30 else f"a number of {len(str(value))} digits"
        problems.append(Problem(path, f"must be at most {maximum:,}, got {shown}"))
        return minimum
    return value


def _value_list(table: Mapping[str, Any], key: str, block: str, problems: list[Problem]) -> list:
    values = table[key]
    if not isinstance(values, list) or not values:
        problems.append(Problem((block, _quoted(key)), "must be a non-empty list of values"))
        return []
    return values


def _grid(table: Mapping[str, Any], problems: list[Problem]) -> list[dict[str, Any]]:
    keys = list(table)
    lists = [_value_list(table, key, "grid", problems) for key in keys]
    points = math.prod(max(len(values), 1) for values in lists)
    if points > MAX_RUNS:  # refused before itertools.product makes them
        problems.append(
            Problem((), f"[grid] has {points:,} combinations; at most {MAX_RUNS:,} fit in a study")
        )
        return []
    return [dict(zip(keys, point, strict=True)) for point in itertools.product(*lists)]


def _zipped(table: Mapping[str, Any], problems: list[Problem]) -> list[dict[str, Any]]:
    keys = list(table)
    lists = [_value_list(table, key, "zip", problems) for key in keys]
    lengths = {len(values) for values in lists if values}
    if len(lengths) > 1:
        detail = ", ".join(f"{k}: {len(v)}" for k, v in zip(keys, lists, strict=True))
        problems.append(Problem(("zip",), f"lists must have one length, got {detail}"))
        return []
    return [dict(zip(keys, row, strict=True)) for row in zip(*lists, strict=True)]


def _random(table: Mapping[str, Any], problems: list[Problem]) -> list[dict[str, Any]]:
    samples = _whole_number(
        table.get("samples"), ("random", "samples"), problems, minimum=1, maximum=MAX_RUNS
    )
    seed = _whole_number(table.get("seed", 0), ("random", "seed"), problems, minimum=0)
    rng = np.random.default_rng(seed)
    columns: dict[str, list[Any]] = {}
    for key, spec in table.items():
        if key in ("samples", "seed"):
            continue
        where = ("random", _quoted(key))
        drawn = _draw(spec, samples, rng, where, problems)
        if drawn is not None:
            columns[key] = drawn
    return [{key: values[i] for key, values in columns.items()} for i in range(samples)]


def _draw(
    spec: Any, samples: int, rng: np.random.Generator, where: tuple[str, str], problems: list
) -> list[Any] | None:
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        problems.append(
            Problem(
                where,
                "must be one of { uniform = [low, high] }, { normal = [mean, std] }, "
                "{ choice = [a, b, …] }",
            )
        )
        return None
    kind, args = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            problems.append(Problem((*where, "choice"), "must be a non-empty list"))
            return None
        picks = rng.integers(len(args), size=samples)
        return [copy.deepcopy(args[int(i)]) for i in picks]
    try:
        a, b = (np.array(v, dtype=np.float64) for v in args)
        if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError
    except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond a float
        problems.append(
            Problem((*where, kind), "must be two finite numbers (or two lists of one length)")
        )
        return None
    if kind == "uniform" and not np.all(a <= b):
        problems.append(Problem((*where, kind), "needs low <= high"))
        return None
    if kind == "normal" and not np.all(b >= 0):
        problems.append(Problem((*where, kind), "needs std >= 0"))
        return None
    size = (samples, *a.shape)
    values = rng.uniform(a, b, size=size) if kind == "uniform" else rng.normal(a, b, size=size)
    return [v.tolist() for v in values]  # plain floats and lists: TOML-, JSON-, pickle-clean


def _controller_tables(tables: Any, problems: list[Problem]) -> dict[str, dict[str, Any]]:
    if not isinstance(tables, Mapping):
        problems.append(Problem(("controllers",), "must be a table of [controllers.<type>] tables"))
        return {}
    out = {}
    for kind, table in tables.items():
        if not isinstance(table, Mapping):
            problems.append(Problem(("controllers", kind), "must be a table"))
        elif "type" in table and table["type"] != kind:
            problems.append(Problem(("controllers", kind, "type"), f"must be {kind!r} or absent"))
        else:
            out[str(kind)] = {k: v for k, v in table.items() if k != "type"}
    return out


def _check_controller_tables_used(
    data: Mapping[str, Any], tables: Mapping[str, Any], varied: bool, problems: list[Problem]
) -> None:
    """A ``[controllers.<type>]`` table that no run can take is a mistake (a misspelt
    type, or a table meant for a varied ``controller.type``): it would never be checked."""
    if not tables:
        return
    if not varied:
        for kind in tables:
            problems.append(
                Problem(
                    (),
                    f"[controllers.{kind}] is used only by runs whose controller.type is "
                    "varied (in [grid], [zip] or [random]), and no run varies it",
                )
            )
        return
    kinds: list[Any] = []
    for block in ("grid", "zip"):
        values = (data.get(block) or {}).get("controller.type")
        kinds += values if isinstance(values, list) else []
    spec = (data.get("random") or {}).get("controller.type")
    if isinstance(spec, Mapping) and isinstance(spec.get("choice"), list):
        kinds += spec["choice"]
    for kind in tables:
        if kind not in kinds:
            listed = ", ".join(repr(k) for k in dict.fromkeys(kinds) if isinstance(k, str))
            problems.append(
                Problem(
                    (),
                    f"[controllers.{kind}] is for a controller type no run takes (the runs take {listed})",
                )
            )


def _check_key_paths(study: Study) -> None:
    """Every key path must lead somewhere in the base config (found before building anything)."""
    problems: list[Problem] = []
    for key in study.keys:
        where = (study.origins[key], _quoted(key))
        try:
            path = parse_key_path(key)
            if key == "controller.type":
                continue
            probe = copy.deepcopy(study.base)
            if path[0] == "controller" and "controller.type" in study.keys:
                continue  # the table depends on the varied type: checked per run
            set_value(probe, path, None)
        except KeyPathError as exc:
            problems.append(Problem(where, exc.reason))  # the key is named by `where`
    if problems:
        raise ConfigError(problems, study.source)


def study_rows_preview(
    study: Study, limit: int | None = None, *, runs: Iterable[int] | None = None
) -> list[dict[str, Any]]:
    """The runs as rows of {run, key paths…, repeat}, for ``--dry-run``: the first
    ``limit`` (None: all), or the runs ``runs``."""
    if runs is None:
        runs = range(len(study) if limit is None else min(limit, len(study)))
    rows = []
    for run in runs:
        row: dict[str, Any] = {"run": run, **study.values(run)}
        if study.repeats > 1:
            row["repeat"] = study.repeat(run)
        rows.append(row)
    return rows
