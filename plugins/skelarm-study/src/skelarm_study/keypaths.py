"""Config key paths: ``"controller.kp"``, ``"task.target.pos"``, ``"skeleton.link.1.mass"``.

A key path names one value of a scenario config by its dotted keys. A segment that is
a whole number indexes a list, counting from **1** as a TOML reader counts the
``[[skeleton.link]]`` tables (``skeleton.link.1`` is the first link, ``initial.q.2``
the second joint angle). Setting a value replaces what is there; the key path must
lead through tables and lists that the base config has, and only the last key may
be new (``controller.kd`` when the base ``[controller]`` leaves it at its default).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping, MutableMapping, Sequence
from typing import Any

from skelarm.tomlio import copy_data

__all__ = [
    "KeyPathError",
    "get_value",
    "parse_key_path",
    "set_value",
    "with_values",
    "with_values_shared",
]

Segment = str | int
"""A table key, or a 0-based list index (parsed from a 1-based number)."""


class KeyPathError(ValueError):
    """A key path that does not name a value of the config (the message says why).

    ``key`` is the key path text, when known; ``reason`` the message without it (for a
    caller that names the key itself, as a study file's error does)."""

    def __init__(self, message: str, key: str | None = None, *, reason: str | None = None) -> None:
        super().__init__(message)
        self.key = key
        self.reason = message if reason is None else reason


def parse_key_path(text: str) -> tuple[Segment, ...]:
    """``"skeleton.link.1.mass"`` → ``("skeleton", "link", 0, "mass")``."""
    if isinstance(text, str):
        return _parsed(text)  # a study parses its few key paths once per run: memoised
    raise KeyPathError("a key path is a non-empty string such as 'controller.kp'")


@functools.lru_cache(maxsize=1024)
def _parsed(text: str) -> tuple[Segment, ...]:
    if not text:
        raise KeyPathError("a key path is a non-empty string such as 'controller.kp'")
    segments: list[Segment] = []
    for part in text.split("."):
        if not part:
            raise _malformed(text, "has an empty segment")
        if part.isdigit():
            index = int(part)
            if index < 1:
                raise _malformed(text, f"list positions count from 1, got {part}")
            segments.append(index - 1)
        else:
            segments.append(part)
    if not isinstance(segments[0], str):
        raise _malformed(text, "must start with a section name such as 'controller'")
    return tuple(segments)


def _malformed(text: str, reason: str) -> KeyPathError:
    return KeyPathError(f"{text!r} {reason}", text, reason=reason)


def _describe(segments: Sequence[Segment]) -> str:
    return ".".join(str(s + 1) if isinstance(s, int) else s for s in segments)


def _child(node: Any, segment: Segment, done: Sequence[Segment], *, last: bool) -> Any:
    if isinstance(segment, int):
        if not isinstance(node, list):
            raise KeyPathError(f"{_where(done)} is not a list, so it has no position {segment + 1}")
        if segment >= len(node):
            raise KeyPathError(f"{_where(done)} has {len(node)} entries, not {segment + 1}")
        return node[segment]
    if not isinstance(node, Mapping):
        kind = "a list (use a position such as .1)" if isinstance(node, list) else "not a table"
        raise KeyPathError(f"{_where(done)} is {kind}, so it has no key {segment!r}")
    if segment not in node and not last:
        raise KeyPathError(f"{_where(done)} has no table {segment!r}")
    return node.get(segment)


def _where(done: Sequence[Segment]) -> str:
    return _describe(done) or "the config"


def get_value(config: Mapping[str, Any], path: Sequence[Segment]) -> Any:
    """The value at ``path`` (None when only its last key is absent)."""
    node: Any = config
    for i, segment in enumerate(path):
        node = _child(node, segment, path[:i], last=i == len(path) - 1)
    return node


def set_value(config: MutableMapping[str, Any], path: Sequence[Segment], value: Any) -> None:
    """Set the value at ``path`` in place (raises `KeyPathError` if the path is not there)."""
    parent: Any = config
    for i, segment in enumerate(path[:-1]):
        parent = _child(parent, segment, path[:i], last=False)
    last = path[-1]
    _child(parent, last, path[:-1], last=True)  # checks the parent's kind and the index
    parent[last] = copy.deepcopy(value)


def with_values(config: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``config`` with each key path of ``values`` set, in order."""
    out = copy.deepcopy(dict(config))
    for text, value in values.items():
        try:
            set_value(out, parse_key_path(text), value)
        except KeyPathError as exc:
            raise KeyPathError(str(exc), text) from None
    return out


def with_values_shared(config: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """`with_values` without the deep copy: only the tables and lists on each key path
    are copied, the rest is shared with ``config``. For readers that copy what they
    keep (`skelarm.scenario.scenario_from_config` does): never mutate the result."""
    out = dict(config)
    made = {id(out)}  # the containers copied here (each copied once, however many keys)
    for text, value in values.items():
        try:
            path = parse_key_path(text)
            if not _set_shared(out, path, value, made):
                _set_shared_checked(out, path, value)
        except KeyPathError as exc:
            raise KeyPathError(str(exc), text) from None
    return out


def _set_shared(out: dict[str, Any], path: tuple[Segment, ...], value: Any, made: set) -> bool:
    """`_set_shared_checked` for a path through plain dicts and lists that all exist
    (what a study's key paths are); False, having changed nothing, for any other."""
    parent: Any = out
    containers = []
    for segment in path:  # the whole path checked first: a refusal changes nothing
        kind = type(parent)
        if kind is dict and type(segment) is str:
            child = parent.get(segment, _ABSENT)
        elif kind is list and type(segment) is int and segment < len(parent):
            child = parent[segment]
        else:
            return False
        containers.append(parent)
        parent = child
    copied: Any = out
    for segment, original in zip(path[:-1], containers[1:], strict=True):
        if id(original) in made:
            copied = original
            continue
        child = dict(original) if type(original) is dict else list(original)
        made.add(id(child))
        copied[segment] = child
        copied = child
    copied[path[-1]] = copy_data(value)
    return True


_ABSENT = object()


def _set_shared_checked(parent: Any, path: tuple[Segment, ...], value: Any) -> None:
    """Set ``path`` in ``parent``, copying the tables and lists on the way (any
    mapping, a missing or misplaced key: the `KeyPathError` saying why)."""
    for i, segment in enumerate(path[:-1]):
        child = _child(parent, segment, path[:i], last=False)
        child = (
            dict(child)
            if isinstance(child, Mapping)
            else list(child)
            if isinstance(child, list)
            else child
        )
        parent[segment] = child
        parent = child
    _child(parent, path[-1], path[:-1], last=True)
    parent[path[-1]] = copy.deepcopy(value)


class SharedWriter:
    """`with_values_shared` of one ``config`` for many ``values`` with the same key
    paths, each path walked and checked once: for a study's runs, whose configs are
    its base (which does not change while they are made) with the runs' values set.

    `of` gives None when the paths do not suit it — one that `with_values_shared`
    would refuse or check on a slower path (a mapping other than a dict, a missing
    table, an index past a list's end), or a path leading through another (whose
    tables are then the value the other sets, not the config's): use
    `with_values_shared` then. ``write(values)`` for ``values`` with exactly those
    keys, in any order, gives what ``with_values_shared(config, values)`` gives.
    """

    def __init__(
        self,
        config: Mapping[str, Any],
        copies: list[tuple[tuple[Segment, ...], Segment]],
        leaves: dict[str, tuple[tuple[Segment, ...], Segment]],
    ) -> None:
        self.config = config
        self._copies = copies  # (parent's path, segment): the containers copied, outer first
        self._leaves = leaves  # key path -> (parent's path, segment)

    @classmethod
    def of(cls, config: Mapping[str, Any], keys: Sequence[str]) -> SharedWriter | None:
        """The writer of ``keys`` into ``config`` (None: see the class docstring)."""
        if type(config) is not dict:
            return None
        try:
            paths = {key: parse_key_path(key) for key in keys}
        except KeyPathError:
            return None
        every = list(paths.values())
        for path in every:
            if any(other != path and path[: len(other)] == other for other in every):
                return None  # it leads through another key's value
            node: Any = config
            for segment in path[:-1]:
                node = _plain_child(node, segment)
                if node is _ABSENT or type(node) not in (dict, list):
                    return None
            last = path[-1]
            if (
                not (type(node) is dict and type(last) is str)
                and _plain_child(node, last) is _ABSENT
            ):
                return None  # a dict may lack the key (it is added), nothing else may
        copies = list(
            dict.fromkeys((p[: i - 1], p[i - 1]) for p in every for i in range(1, len(p)))
        )
        copies.sort(key=lambda item: len(item[0]))
        leaves = {key: (path[:-1], path[-1]) for key, path in paths.items()}
        return cls(config, copies, leaves)

    def write(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """``with_values_shared(self.config, values)``."""
        out = dict(self.config)
        made: dict[tuple[Segment, ...], Any] = {(): out}
        for parent, segment in self._copies:
            holder = made[parent]
            original = holder[segment]
            child = dict(original) if type(original) is dict else list(original)
            holder[segment] = child
            made[(*parent, segment)] = child
        leaves = self._leaves
        for key, value in values.items():
            parent, segment = leaves[key]
            made[parent][segment] = copy_data(value)
        return out


def _plain_child(node: Any, segment: Segment) -> Any:
    """``node[segment]`` as `_set_shared` walks it (a dict by a name, a list by an index
    in range), or `_ABSENT`."""
    kind = type(node)
    if kind is dict and type(segment) is str:
        return node.get(segment, _ABSENT)
    if kind is list and type(segment) is int and segment < len(node):
        return node[segment]
    return _ABSENT
