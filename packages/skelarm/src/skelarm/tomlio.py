"""Writing TOML that people edit (numbers in arrays stay on one line); bounding what is read.

`tomli_w` puts every array item on its own line, which turns ``q = [34.4, 57.3]``
into four lines; exported scenarios are meant to be read and edited, so this writer
keeps arrays inline (wrapped at about 100 characters) and tables in file order.
Floats are written with ``repr`` so they read back bit for bit.
"""

from __future__ import annotations

import copy
import datetime as _dt
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["copy_data", "dumps", "too_deep"]

WIDTH = 100
_BARE_KEY = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for char in text:
        if char in _ESCAPES:
            out.append(_ESCAPES[char])
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            out.append(f"\\u{ord(char):04x}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _key(name: str) -> str:
    return name if name and set(name) <= _BARE_KEY else _string(name)


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, _dt.datetime | _dt.date | _dt.time):
        return value.isoformat()  # TOML's offset/local date-time, date and time literals
    raise TypeError(f"cannot write {type(value).__name__} value {value!r} as TOML")


def _inline(value: Any, indent: str = "") -> str:
    if isinstance(value, Mapping):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{_key(k)} = {_inline(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list | tuple):
        items = [_inline(v) for v in value]
        flat = "[" + ", ".join(items) + "]"
        if len(flat) + len(indent) <= WIDTH:
            return flat
        # Too long for one line: pack items into lines of at most WIDTH characters.
        lines, line = [], ""
        for item in items:
            candidate = f"{line} {item}," if line else f"{item},"
            if line and len(candidate) + len(indent) + 4 > WIDTH:
                lines.append(line)
                line = f"{item},"
            else:
                line = candidate
        lines.append(line)
        return "[\n" + "".join(f"{indent}    {text}\n" for text in lines) + f"{indent}]"
    return _scalar(value)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def _write_table(table: Mapping[str, Any], name: str, out: list[str], header: str | None) -> None:
    plain = {
        k: v for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)
    }
    nested = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    arrays = {k: v for k, v in table.items() if _is_table_array(v)}
    if header is not None and (plain or not (nested or arrays)):
        out.append(header)
    for key, value in plain.items():
        out.append(f"{_key(key)} = {_inline(value)}")
    for key, value in nested.items():
        child = f"{name}.{_key(key)}" if name else _key(key)
        out.append("")
        _write_table(value, child, out, f"[{child}]")
    for key, items in arrays.items():
        child = f"{name}.{_key(key)}" if name else _key(key)
        for item in items:
            out.append("")
            out.append(f"[[{child}]]")
            _write_table(item, child, out, None)


def dumps(data: Mapping[str, Any]) -> str:
    """Serialise a mapping of TOML-compatible values (no None) to TOML text."""
    out: list[str] = []
    _write_table(data, "", out, None)
    text = "\n".join(out).lstrip("\n")
    return text + "\n"


def too_deep(data: Any, max_depth: int) -> tuple[str | int, ...] | None:
    """The key path of the first value nested more than ``max_depth`` tables/arrays deep
    (None when there is none). Iterative, so any depth is checked without recursion."""
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(data, ())]
    while stack:
        value, path = stack.pop()
        if isinstance(value, Mapping):
            items: Any = value.items()
        elif isinstance(value, list | tuple):
            items = enumerate(value)
        else:
            continue
        if len(path) >= max_depth:
            return path
        stack.extend((item, (*path, key)) for key, item in items)
    return None


_SCALARS = (str, int, float, bool, type(None))
_SCALAR_TYPES = frozenset(_SCALARS)


def copy_data(value: Any) -> Any:
    """A deep copy of TOML-like data (tables, arrays, scalars), as ``copy.deepcopy``.

    ~10× faster on what configs hold: a recorded reference inlined in ``[task]`` is
    thousands of numbers, and a load, a run and its metrics copy the config several
    times. Other objects are deep-copied by ``copy.deepcopy``.
    """
    kind = type(value)
    if kind is dict:
        return {key: copy_data(item) for key, item in value.items()}
    if kind is list:
        if _SCALAR_TYPES.issuperset(map(type, value)):  # C loops: no Python per item
            return value.copy()  # scalars are immutable: a shallow copy is a deep one
        return [copy_data(item) for item in value]
    if kind in _SCALARS:
        return value
    return copy.deepcopy(value)
