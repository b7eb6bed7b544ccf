"""Joint references built once per live session: a reset (Backspace) or a loop of a
periodic task asks the task type for the very reference the run already has.

A reference builder is a pure function of the task, the arm at its initial state
and dt (``builder(task, skeleton, dt)``), and the reference it returns is frozen
(read-only arrays): so the session's registry (`memo_registry`) wraps every builder
in a `MemoBuilder` that keeps the last few references by an exact key of those
inputs (`skelarm.referencekey.reference_key`, the key a study's runs share theirs
by), and a reset or a loop that asks again gets the same object a rebuild would have
made again, bit for bit, without the ~0.1–0.8 s of the rebuild (the path IK and the
joint rates of every sample).

When it must be built (another target, an edited file), the window builds it in its
worker thread, not on the GUI thread: it asks first with building held off
(`building_held_off`), and a builder asked for a reference it does not hold then
raises `NeedsBuild` (a `BaseException`, so no ``except Exception`` of a plugin or of
the kernel on the way takes it for a plugin's fault) before anything was changed;
the window then runs the same call in the worker.
"""

from __future__ import annotations

import copy
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from contextlib import contextmanager
from typing import Any

from skelarm import Registry, Skeleton, Task
from skelarm.control import JointReference
from skelarm.referencekey import reference_key

__all__ = [
    "KEPT",
    "MemoBuilder",
    "NeedsBuild",
    "building_held_off",
    "memo_registry",
]

KEPT = 8
"""References a `MemoBuilder` keeps (one per target a session has run toward)."""

Builder = Callable[[Task, Skeleton, float], JointReference]


class NeedsBuild(BaseException):  # not an error: a request to build elsewhere
    """A reference is not known and building it is held off on this thread
    (`building_held_off`): the caller builds it in a worker thread instead."""


_held = threading.local()


@contextmanager
def building_held_off() -> Iterator[None]:
    """While inside, a `MemoBuilder` on this thread returns the references it holds and
    raises `NeedsBuild` for any other (the GUI thread asks so before a reset)."""
    before = getattr(_held, "on", False)
    _held.on = True
    try:
        yield
    finally:
        _held.on = before


class MemoBuilder:
    """``builder`` keeping the last `KEPT` references it built, by `reference_key`;
    ``builds`` counts the references it had to build."""

    def __init__(self, builder: Builder) -> None:
        # Not `functools.update_wrapper`: it would copy a callable object's attributes
        # (its own ``builder``, say) over these.
        self.builder = builder
        self.__doc__ = getattr(builder, "__doc__", None)
        self.kept: OrderedDict[Hashable, JointReference] = OrderedDict()
        self.builds = 0
        self._lock = threading.Lock()  # the GUI thread asks, a worker builds

    def __call__(self, task: Task, skeleton: Skeleton, dt: float) -> JointReference:
        key = reference_key(task, skeleton, dt)
        with self._lock:
            known = self.kept.get(key)
            if known is not None:
                self.kept.move_to_end(key)
                return known
        if getattr(_held, "on", False):
            raise NeedsBuild(f"the {task.type} reference is not built yet")
        reference = self.builder(task, skeleton, dt)
        with self._lock:
            self.builds += 1
            self.kept[key] = reference
            while len(self.kept) > KEPT:
                self.kept.popitem(last=False)
        return reference


_registries: dict[int, tuple[Registry, Registry]] = {}
_registries_lock = threading.Lock()


def memo_registry(registry: Registry) -> Registry:
    """``registry`` with every joint-reference builder a `MemoBuilder` (one copy per
    registry and process; a registry this made is returned as it is)."""
    if getattr(registry, "_gui_memo", False):
        return registry
    with _registries_lock:
        known = _registries.get(id(registry))
        if known is not None and known[0] is registry:
            return known[1]
        memo = copy.copy(registry)
        wrapped: dict[str, Any] = dict(registry.reference_builders)
        for name in set(registry.reference_builders) | set(registry.task_types):
            try:
                builder = registry.reference_builder(name)
            except Exception:  # two plugins provide it: asking says so, as before
                continue
            if builder is not None:
                wrapped[name] = MemoBuilder(builder)
        memo.reference_builders = wrapped
        memo._gui_memo = True  # type: ignore[attr-defined]
        _registries[id(registry)] = (registry, memo)
        return memo
