"""Setting attrs fields that have no on-setattr hooks, quickly, where many are built.

On a class with on-setattr hooks (converters or validators on some fields), attrs'
``__setattr__`` raises and catches a KeyError for each field that has none (~3 µs a
field), and a study builds a scenario, a task and a control law per run. `set_plain`
sets such fields past it: the same as setting them, since no hook would have run.
"""

from __future__ import annotations

from typing import Any

__all__ = ["set_plain"]


def set_plain(instance: Any, **values: Any) -> None:
    """``instance.name = value`` for each of ``values``, past attrs' ``__setattr__``:
    only for fields without a converter or validator."""
    for name, value in values.items():
        object.__setattr__(instance, name, value)
