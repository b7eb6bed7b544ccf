"""The converter's quick paths give what its general ones give: the hook of ``X | None``
(X's hook looked up once) against cattrs's own, the exact-float paths of the number
hooks and of `run_length_problems` against the general paths (a float subclass takes
those), values and problems alike."""

from __future__ import annotations

import math
from typing import Any

import attrs
import cattrs
import pytest
from cattrs.errors import ClassValidationError

from skelarm.config import (
    MAX_LOG_VALUES,
    MAX_STEPS,
    ConfigError,
    Finite,
    Gain,
    NonNegative,
    Positive,
    PositiveGain,
    Vec2,
    _problems_from,
    converter,
    run_length_problems,
    structure,
)


@attrs.frozen
class _Optional:
    a: Vec2 | None = None
    b: Gain | None = None
    c: NonNegative | None = None
    d: str | None = None
    e: PositiveGain | None = None


def _cattrs_own() -> cattrs.Converter:
    """A converter with skelarm's leaf hooks and cattrs's own optional hook."""
    conv = cattrs.Converter(detailed_validation=True, forbid_extra_keys=True)
    for tp in (Vec2, Gain, NonNegative, PositiveGain, str, float):
        conv.register_structure_hook(tp, converter.get_structure_hook(tp))
    return conv


def _outcome(structure_it: Any) -> Any:
    try:
        return ("ok", attrs.astuple(structure_it()))
    except ConfigError as exc:
        return ("problems", [(p.path, p.message) for p in exc.problems])
    except ClassValidationError as exc:
        return ("problems", [(p.path, p.message) for p in _problems_from(exc, ())])


@pytest.mark.parametrize(
    "data",
    [
        {},
        {"a": None, "b": None, "c": None, "d": None, "e": None},
        {"a": [1, 2.5], "b": 3.0, "c": 0, "d": "x", "e": [1.0, 2.0]},
        {"a": [1, "x"], "b": -1.0},
        {"a": [1.0], "c": -0.0, "e": 0.0},
        {"b": [1.0, -2.0], "c": float("nan"), "d": 3, "e": True},
        {"b": True, "c": float("inf"), "e": "1"},
        {"b": 10**400},
        {"a": "xy", "z": 1},
    ],
)
def test_an_optional_field_is_structured_as_cattrs_structures_it(data: dict[str, Any]) -> None:
    ours = _outcome(lambda: structure(data, _Optional))
    theirs = _outcome(lambda: _cattrs_own().structure(data, _Optional))
    assert ours == theirs


class _Float(float):
    """A float the quick paths (exact types only) leave to the general ones."""


@pytest.mark.parametrize("kind", [Finite, Positive, NonNegative, Gain, PositiveGain])
@pytest.mark.parametrize(
    "value", [0.0, -0.0, 1.5, -2.0, 1e308, float("inf"), -float("inf"), float("nan")]
)
def test_a_float_takes_the_quick_path_to_the_general_paths_result(kind: Any, value: float) -> None:
    def outcome(given: float) -> Any:
        try:
            number = structure(given, kind)
        except ConfigError as exc:
            return ("problems", [(p.path, p.message) for p in exc.problems])
        return ("ok", type(number), math.copysign(1.0, number), repr(number))

    assert outcome(value) == outcome(_Float(value))


@pytest.mark.parametrize(
    ("duration", "dt"),
    [
        (2.0, 0.002),
        (0.002, 0.002),
        (0.001, 0.002),
        (MAX_STEPS * 0.002, 0.002),
        ((MAX_STEPS + 4) * 0.002, 0.002),
        (MAX_LOG_VALUES * 1e-6, 1e-6),
        (float("inf"), 0.002),
        (2.0, float("nan")),
        (-1.0, 0.002),
        (2.0, 0.0),
    ],
)
@pytest.mark.parametrize("per_step", [1, 26, 10_000])
def test_run_length_problems_of_floats_are_those_of_the_general_path(
    duration: float, dt: float, per_step: int
) -> None:
    paths = {"duration_path": ("task", "duration"), "dt_path": ("simulator", "dt")}
    quick = run_length_problems(duration, dt, per_step, **paths)
    general = run_length_problems(_Float(duration), _Float(dt), per_step, **paths)
    assert quick == general
