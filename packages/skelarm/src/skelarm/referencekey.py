"""Exact keys of a reference request: what a task type's reference depends on.

A joint reference builder is a pure function of the task, the arm at its initial
state and dt (``builder(task, skeleton, dt)``), and the reference it returns is frozen.
So a program that asks for the same reference again — a study's runs that share a
target, the GUI's reset and loop — may keep the one it built, by `reference_key`: every
field of the task but its builder, the arm's model, q, q̇ and dt, each by
`fingerprint`, exact (1, 1.0 and True differ; an array by its dtype, shape and bytes).
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Hashable, Mapping
from typing import TYPE_CHECKING, Any

import attrs
import numpy as np

from skelarm.model import ArmModel

if TYPE_CHECKING:
    from skelarm.model import Skeleton
    from skelarm.task import Task

__all__ = ["fingerprint", "reference_key"]

_PLAIN = frozenset({float, int, str, bool, type(None)})


@functools.cache
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in attrs.fields(cls))


def fingerprint(value: Any) -> Hashable:
    """A hashable, exact key for plain config data, attrs objects and arrays."""
    kind = type(value)
    # The common exact types first (a reference key fingerprints a whole task per run),
    # each by its type object (not its name) and an array by its dtype object (not
    # ``dtype.str``, which makes a string per call: ~1 µs of a key's ~10): as exact.
    if kind in _PLAIN:
        return (kind, value)
    if kind is np.ndarray:
        return ("ndarray", value.dtype, value.shape, value.tobytes())
    if kind is dict:
        return ("map", *sorted((str(k), fingerprint(v)) for k, v in value.items()))
    if kind is list or kind is tuple:
        return ("seq", *(fingerprint(v) for v in value))
    if isinstance(value, np.ndarray):
        return ("ndarray", value.dtype, value.shape, value.tobytes())
    if attrs.has(kind):
        return (kind.__qualname__, *(fingerprint(getattr(value, n)) for n in _field_names(kind)))
    if isinstance(value, Mapping):
        return ("map", *sorted((str(k), fingerprint(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return ("seq", *(fingerprint(v) for v in value))
    if isinstance(value, float | int | str | bool):
        return (kind, value)
    if callable(value):
        return ("callable", id(value))
    return ("repr", repr(value))


@functools.cache
def _key_fields(cls: type) -> Callable[[Any], tuple[Any, ...]]:
    """The values of a task class's fields less its builder, in field order (one
    getter call: a study keys two requests per run)."""
    names = [n for n in _field_names(cls) if n != "reference_builder"]
    if len(names) < 2:  # attrgetter gives a tuple for two names or more
        return lambda task: tuple(getattr(task, n) for n in names)
    return operator.attrgetter(*names)


_MODELS: dict[int, tuple[Any, Hashable]] = {}
"""id(model) -> (model, its fingerprint): an `ArmModel` is immutable, and a study's
runs share a few (`Skeleton.clone` keeps the model), so each is fingerprinted once."""


def _model_fingerprint(model: Any) -> Hashable:
    if type(model) is not ArmModel:  # only the kernel's own class is known immutable
        return fingerprint(model)
    known = _MODELS.get(id(model))
    if known is not None and known[0] is model:
        return known[1]
    if len(_MODELS) >= 64:
        _MODELS.clear()
    key = fingerprint(model)
    _MODELS[id(model)] = (model, key)
    return key


class _Key:
    """A request's key with its hash computed once: a request's key is looked up in a
    few tables (built ahead, the cache), and a tuple hashes its nested items (the
    arm's fingerprint, the task's) again on every lookup."""

    __slots__ = ("hash", "value")

    def __init__(self, value: tuple[Any, ...]) -> None:
        self.value = value
        self.hash = hash(value)

    def __hash__(self) -> int:
        return self.hash

    def __eq__(self, other: object) -> bool:
        return type(other) is _Key and self.hash == other.hash and self.value == other.value


def reference_key(task: Task, skeleton: Skeleton, dt: float) -> Hashable:
    """The request's identity: the task (less its builder), the arm and its state, dt
    (with its hash computed once: a study looks a key up in a few tables)."""
    kind: Any = type(task)  # the task's fields less its builder, in field order
    return _Key(
        (
            kind.__qualname__,
            *map(fingerprint, _key_fields(kind)(task)),
            _model_fingerprint(skeleton.model),
            fingerprint(skeleton.q),
            fingerprint(skeleton.dq),
            float(dt),
        )
    )
