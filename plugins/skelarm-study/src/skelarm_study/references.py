"""Joint references built once per distinct (task, arm, dt) across a study's runs.

A sweep over gains (or over anything the reference does not depend on) asks the
task type for the same joint reference in every run. The study registry wraps each
reference builder so that a reference is built once per distinct input and shared:
references are frozen (read-only arrays), and a builder is a pure function of the
task, the arm at its initial state and dt, so a shared one is the very reference each
run would have built for itself.
"""

from __future__ import annotations

import copy
import functools
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any

import attrs
import numpy as np

from skelarm.control import JointReference
from skelarm.model import Skeleton
from skelarm.plugins import Registry
from skelarm.task import Task

__all__ = ["fingerprint", "study_registry"]

CACHE_SIZE = 512
"""References kept per builder (a two-link 2 s reach at 2 ms is ~50 kB)."""

Builder = Callable[[Task, Skeleton, float], JointReference]


def fingerprint(value: Any) -> Hashable:
    """A hashable, exact key for plain config data, attrs objects and arrays."""
    if isinstance(value, np.ndarray):
        return ("ndarray", value.dtype.str, value.shape, value.tobytes())
    if attrs.has(type(value)):
        fields = attrs.fields(type(value))
        return (type(value).__qualname__, *(fingerprint(getattr(value, f.name)) for f in fields))
    if isinstance(value, Mapping):
        return ("map", *sorted((str(k), fingerprint(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return ("seq", *(fingerprint(v) for v in value))
    if isinstance(value, float | int | str | bool) or value is None:
        return (type(value).__name__, value)
    if callable(value):
        return ("callable", id(value))
    return ("repr", repr(value))


def _memoized(builder: Builder) -> Builder:
    cache: OrderedDict[Hashable, JointReference] = OrderedDict()

    @functools.wraps(builder)
    def build(task: Task, skeleton: Skeleton, dt: float) -> JointReference:
        key = (
            fingerprint(attrs.evolve(task, reference_builder=None)),
            fingerprint(skeleton.model),
            fingerprint(skeleton.q),
            fingerprint(skeleton.dq),
            float(dt),
        )
        reference = cache.get(key)
        if reference is None:
            reference = builder(task, skeleton, dt)
            cache[key] = reference
            if len(cache) > CACHE_SIZE:
                cache.popitem(last=False)
        else:
            cache.move_to_end(key)
        return reference

    return build


_registries: dict[int, tuple[Registry, Registry]] = {}


def study_registry(registry: Registry) -> Registry:
    """``registry`` with every joint-reference builder memoized (one per process and registry)."""
    known = _registries.get(id(registry))
    if known is not None and known[0] is registry:
        return known[1]
    study = copy.copy(registry)
    names = set(registry.reference_builders) | set(registry.task_types)
    builders = {name: registry.reference_builder(name) for name in names}
    study.reference_builders = {n: _memoized(b) for n, b in builders.items() if b is not None}
    _registries[id(registry)] = (registry, study)
    return study
