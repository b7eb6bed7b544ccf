"""Joint references built once per distinct (task, arm, dt) across a study's runs,
and many at once by the task type's batch builder.

A sweep over gains (or over anything the reference does not depend on) asks the
task type for the same joint reference in every run. The study registry wraps each
reference builder so that a reference is built once per distinct input and shared:
references are frozen (read-only arrays), and a builder is a pure function of the
task, the arm at its initial state and dt, so a shared one is the very reference each
run would have built for itself.

Before a study's scenarios are built, `prebuild_references` gives every run's
reference request (its task, arm and dt, parsed from its config) to the task type's
``reference_batch_builder`` in one call and leaves the results with the wrappers, so
building the scenarios finds them instead of building each. It does so only for the
controller types that ask for a reference (it builds one run of each type first to
see) and only while the task type's own builder is the one in use; a request the
batch builder leaves (None), or a run whose config does not parse, is built as before.

The batches run on a thread of their own, handed over as the requests are parsed
(`FIRST_PIECE` requests first, doubling up to `PIECE`, halving at the end:
`piece_ends`): the batch builder's compiled work releases the GIL, so on a
machine with a second core the references are built while this thread parses the
later requests and builds the runs' scenarios. A scenario whose reference is still
being built waits for it. A reference does not depend on where or when it was built,
so neither does anything a study computes from it.
"""

from __future__ import annotations

import copy
import functools
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

from skelarm.config import ConfigError
from skelarm.control import JointReference
from skelarm.model import Skeleton
from skelarm.plugins import Registry
from skelarm.referencekey import fingerprint, reference_key
from skelarm.task import Task
from skelarm_study.studyfile import RunMemo

if TYPE_CHECKING:
    from skelarm_study.studyfile import Study

__all__ = ["fingerprint", "prebuild_references", "study_registry"]

CACHE_SIZE = 512
"""References kept per builder (a two-link 2 s reach at 2 ms is ~50 kB)."""

PIECE = 128
"""Requests per batch built ahead: small enough that the first runs' references are
ready soon after their requests are parsed, large enough that a batch's own Python
(grouping, the references' objects) stays a small part of it."""

FIRST_PIECE = 32
"""The first and last batches' size: the builder starts after that many requests, not
`PIECE` (the batches then double up to it), and the scenarios left to build once the
last batch is in are at most that many, not `PIECE` (the batches halve down to it)."""

Builder = Callable[[Task, Skeleton, float], JointReference]


class _Memoized:
    """A reference builder that builds each distinct request once (see the module
    docstring); ``prebuilt`` holds references built ahead by `prebuild_references`."""

    def __init__(self, builder: Builder) -> None:
        # Its name, doc and __wrapped__, not its __dict__: a builder that is an object
        # with attributes of its own (``builder``, ``key``…) would shadow the wrapper's.
        functools.update_wrapper(self, builder, updated=())
        self.builder = builder
        self.cache: OrderedDict[Hashable, JointReference] = OrderedDict()
        self.prebuilt: dict[Hashable, JointReference | _Ahead] = {}
        self.calls = 0
        self.probing = False  # a call only counts, and stops the build (`_asks_for_a_reference`)

    key = staticmethod(reference_key)
    """The request's identity (`skelarm.referencekey.reference_key`)."""

    def __call__(self, task: Task, skeleton: Skeleton, dt: float) -> JointReference:
        self.calls += 1
        if self.probing:
            raise _Asked
        key = self.key(task, skeleton, dt)
        reference = self.cache.get(key)
        if reference is None:
            ahead = self.prebuilt.pop(key, None)
            reference = ahead.result() if isinstance(ahead, _Ahead) else ahead
            if reference is None:
                reference = self.builder(task, skeleton, dt)
            self.cache[key] = reference
            if len(self.cache) > CACHE_SIZE:
                self.cache.popitem(last=False)
        else:
            self.cache.move_to_end(key)
        return reference


_registries: dict[int, tuple[Registry, Registry]] = {}


def study_registry(registry: Registry) -> Registry:
    """``registry`` with every joint-reference builder memoized (one per process and registry)."""
    known = _registries.get(id(registry))
    if known is not None and known[0] is registry:
        return known[1]
    study = copy.copy(registry)
    names = set(registry.reference_builders) | set(registry.task_types)
    builders = {name: registry.reference_builder(name) for name in names}
    study.reference_builders = {n: _Memoized(b) for n, b in builders.items() if b is not None}
    _registries[id(registry)] = (registry, study)
    return study


def _request(
    study: Study, run: int, registry: Registry, memo: RunMemo
) -> tuple[Task, Skeleton, float] | None:
    """Run ``run``'s reference request as its scenario would make it (None: it does not
    parse, or its task type moves the start pose: left to the scenario build). What it
    parses stays in ``memo`` for the scenario (its config, its task)."""
    try:
        config = memo.config(study, run)  # read only here
        # One arm for the runs that share its tables (its tip computed once).
        skeleton = memo.shared_skeleton(config, None)
        simulator = memo.simulator(config.get("simulator"), skeleton.num_joints)
        task, problems = memo.task(config["task"], registry, study.base_dir)
    except (ConfigError, KeyError, TypeError, ValueError):
        return None
    if task is None or problems or registry.task_type(task.type).initial_pose is not None:
        return None
    return task, skeleton, float(simulator.dt)


def prebuild_references(
    study: Study, runs: Sequence[int], registry: Registry, memo: RunMemo | None = None
) -> None:
    """Build the references of ``runs`` ahead, many per call (see the module docstring).

    ``registry`` is a `study_registry`; what is built waits in its wrappers (until
    the next call: references built ahead for another study are dropped). ``memo``
    keeps what the requests parsed (each run's config and task) for the runs'
    scenarios, built with it (`Study.check`, `Study.scenario`)."""
    if memo is None:
        memo = RunMemo()
    for wrapper in registry.reference_builders.values():
        if isinstance(wrapper, _Memoized):
            wrapper.prebuilt.clear()
    by_controller: dict[Any, list[int]] = {}
    if "controller.type" in study.keys:
        for run in runs:
            by_controller.setdefault(fingerprint(study.controller_type(run)), []).append(run)
    else:  # every run's type is the base's
        by_controller[fingerprint(study.controller_type(0))] = list(runs)
    for members in by_controller.values():
        if len(members) < 2 or not _asks_for_a_reference(study, members[0], registry):
            continue
        ends = piece_ends(len(members))
        pending: dict[str, list[tuple[Task, Skeleton, float]]] = {}
        for parsed, run in enumerate(members, 1):
            request = _request(study, run, registry, memo)
            if request is not None:
                pending.setdefault(request[0].type, []).append(request)
            if parsed in ends:  # on its way while the next ones are parsed
                for kind, requests in pending.items():
                    _prebuild(kind, requests, registry)
                pending.clear()


def piece_ends(count: int) -> frozenset[int]:
    """Where the batches of ``count`` requests end (counted from 1): `FIRST_PIECE`,
    doubling up to `PIECE`, halving down to about `FIRST_PIECE` at the end."""
    ends = []
    start, size = 0, FIRST_PIECE
    while start < count:
        left = count - start
        piece = min(size, PIECE, max(FIRST_PIECE, left // 2), left)
        if left - piece < FIRST_PIECE // 2:
            piece = left  # no batch of a few requests at the end
        start += piece
        ends.append(start)
        size *= 2
    return frozenset(ends)


class _Asked(BaseException):
    """A probed reference builder was called (a BaseException: what a plugin's
    ``except Exception`` lets through)."""


def _asks_for_a_reference(study: Study, run: int, registry: Registry) -> bool:
    """Whether building run ``run``'s scenario asks a reference builder for a reference
    (the build stops at that call: the reference itself is built with the others)."""
    wrappers = [b for b in registry.reference_builders.values() if isinstance(b, _Memoized)]
    before = sum(b.calls for b in wrappers)
    for wrapper in wrappers:
        wrapper.probing = True
    try:
        study.scenario(run, registry=registry)
    except _Asked:
        return True
    except Exception:  # reported when the study builds it for real
        return False
    finally:
        for wrapper in wrappers:
            wrapper.probing = False
    return sum(b.calls for b in wrappers) > before


def _prebuild(kind: str, requests: list[tuple[Task, Skeleton, float]], registry: Registry) -> None:
    wrapper = registry.reference_builders.get(kind)
    spec = registry.task_types.get(kind)
    if not isinstance(wrapper, _Memoized) or spec is None:
        return
    batch = spec.reference_batch_builder
    if batch is None or wrapper.builder is not spec.reference_builder:
        return  # no batch form, or another plugin's builder replaces the task type's
    todo: dict[Hashable, tuple[Task, Skeleton, float]] = {}
    for request in requests:
        key = wrapper.key(*request)
        if key in wrapper.prebuilt:
            continue
        known = wrapper.cache.pop(key, None)
        if known is not None:
            # Held with the others until its run asks: the bounded cache could drop
            # it while the study's other references go in.
            wrapper.prebuilt[key] = known
        else:
            todo.setdefault(key, request)
    if not todo:
        return
    built = _builder_thread().submit(batch, list(todo.values()))
    for index, key in enumerate(todo):
        wrapper.prebuilt[key] = _Ahead(built, index)


class _Ahead:
    """A reference of a batch on the builder thread (`_builder_thread`)."""

    __slots__ = ("built", "index")

    def __init__(self, built: Future[Sequence[JointReference | None]], index: int) -> None:
        self.built = built
        self.index = index

    def result(self) -> JointReference | None:
        """The reference, once its batch is built (None: the batch failed or left it;
        the single builder then builds it, and reports what is wrong)."""
        try:
            references = self.built.result()
        except Exception:
            return None
        return references[self.index] if self.index < len(references) else None


_builder: list[ThreadPoolExecutor] = []
_builder_lock = threading.Lock()


def _forget_builder() -> None:
    """In a forked child: the parent's builder thread does not exist there, and its
    pool, which counts that thread as its own, would queue batches nobody builds (a
    scenario waiting for one would wait forever); the child starts its own."""
    global _builder_lock
    _builder_lock = threading.Lock()
    _builder.clear()


os.register_at_fork(after_in_child=_forget_builder)


def _builder_thread() -> ThreadPoolExecutor:
    """The one thread (per process) that builds the batches of references, in order."""
    with _builder_lock:
        if not _builder:
            _builder.append(ThreadPoolExecutor(1, thread_name_prefix="skelarm-references"))
        return _builder[0]
