"""A hypothesis fuzz over every table, every controller's and every task type's keys.

Each example scenario (``examples/*.toml``) is loaded with every installed headless
plugin; hypothesis then replaces the value at one key path — any key of any table,
including every key a controller declares in its defaults and every key of every task
table — with a hostile value (huge, tiny, negative, NaN, infinite, 2⁶³−1, text, nested
lists, an empty table…). Loading must either succeed within the run-length bounds or
raise a `ConfigError`; any other exception (a traceback, a plugin crash on bad input)
fails the test. The example count is bounded so the fuzz runs in CI.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skelarm import ConfigError, Registry, load_scenario
from skelarm.config import MAX_STEPS
from skelarm.scenario import resolve_run, scenario_from_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

SCENARIOS = sorted(p for p in EXAMPLES.glob("*.toml"))

hostile_numbers = st.sampled_from(
    [
        *(0, -1, 1e300, -1e300, 1e-300, 2**63 - 1, -(2**63), math.nan, math.inf, -math.inf),
        *(1e6, 0.5, 10**400, -(10**400)),  # TOML integers have no bound: beyond a float
    ]
)
hostile_values = st.one_of(
    hostile_numbers,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.booleans(),
    st.text(max_size=8),
    st.just([]),
    st.just({}),
    st.lists(hostile_numbers, max_size=5),
    st.recursive(hostile_numbers, lambda inner: st.lists(inner, max_size=2), max_leaves=40),
    st.dictionaries(st.text(max_size=5), hostile_numbers, max_size=3),
)


def key_paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path inside tables and arrays of tables (the values to replace)."""
    paths = []
    if isinstance(value, dict):
        for key, item in value.items():
            paths.append((*path, key))
            paths += key_paths(item, (*path, key))
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, item in enumerate(value):
            paths += key_paths(item, (*path, i))
    return paths


def replaced(config: dict[str, Any], path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    config = copy.deepcopy(config)
    node: Any = config
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value
    return config


def with_every_controller_key(config: dict[str, Any], registry: Registry) -> list[dict[str, Any]]:
    """The config once per controller, with that controller's every default key spelled out."""
    variants = []
    for name, spec in sorted(registry.controllers.items()):
        table = {"type": name, **{k: v for k, v in spec.defaults.items() if v is not None}}
        variants.append({**copy.deepcopy(config), "controller": table})
    return variants


def load_or_config_error(config: dict[str, Any], base_dir: Path, registry: Registry) -> None:
    try:
        scenario = scenario_from_config(
            config, source="fuzz.toml", base_dir=base_dir, registry=registry
        )
    except ConfigError:
        return
    if scenario.task is not None:
        assert resolve_run(scenario).steps <= MAX_STEPS


@pytest.mark.parametrize("scenario_path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
@settings(
    max_examples=8, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_one_hostile_value_anywhere_is_a_config_error_or_a_valid_scenario(
    plugins: Registry, scenario_path: Path, data: st.DataObject
) -> None:
    base = tomllib.loads(scenario_path.read_text())
    variants = [base, *with_every_controller_key(base, plugins)]
    config = data.draw(st.sampled_from(variants), label="controller variant")
    path = data.draw(st.sampled_from(key_paths(config)), label="key path")
    value = data.draw(hostile_values, label="value")
    load_or_config_error(replaced(config, path, value), scenario_path.parent, plugins)


@settings(
    max_examples=15, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_every_task_type_with_hostile_keys(plugins: Registry, data: st.DataObject) -> None:
    # Every task type's table from the examples (tasks/ overrides included), one key hostile.
    tables = []
    for path in [*SCENARIOS, *sorted((EXAMPLES / "tasks").glob("*.toml"))]:
        document = tomllib.loads(path.read_text())
        table = document.get("task", document)
        if isinstance(table, dict) and "type" in table:
            tables.append(table)
    base = tomllib.loads((EXAMPLES / "reach.toml").read_text())
    table = data.draw(st.sampled_from(tables), label="task table")
    config = {**copy.deepcopy(base), "task": copy.deepcopy(table)}
    key = data.draw(st.sampled_from([*table.keys(), "duration", "unknown_key"]), label="key")
    value = data.draw(hostile_values, label="value")
    config["task"][key] = value
    load_or_config_error(config, EXAMPLES, plugins)


NAMED_ATTACKS = [
    (
        "reach.toml",
        ("controller",),
        {"type": "mpc", "horizon": 2**63 - 1},
        "[controller].horizon must be <= 10000",
    ),
    (
        "reach.toml",
        ("controller",),
        {"type": "mpc", "max_iter": 10**12},
        "[controller].max_iter must be <= 10000",
    ),
    ("ellipse.toml", ("task", "loops"), 1e12, "at most 2,000,000 steps per run"),
    ("ellipse.toml", ("task", "period"), 1e300, "at most 2,000,000 steps per run"),
    (
        "ellipse.toml",
        ("task", "period"),
        1e-300,
        "[simulator].dt must be smaller than the run duration",
    ),
]


@pytest.mark.parametrize(("file", "path", "value", "message"), NAMED_ATTACKS)
def test_the_issues_named_values_are_config_errors(
    plugins: Registry, file: str, path: tuple[str, ...], value: Any, message: str
) -> None:
    config = replaced(tomllib.loads((EXAMPLES / file).read_text()), path, value)
    with pytest.raises(ConfigError, match=re.escape(message)):
        scenario_from_config(config, source="attack.toml", base_dir=EXAMPLES, registry=plugins)


_HUGE = "1" + "0" * 400  # a TOML integer (they have no bound) beyond a float's range


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("kp = 200.0", f"kp = {_HUGE}", "[controller].kp must be finite"),
        ("dt = 0.002", f"dt = {_HUGE}", "[simulator].dt must be finite"),
        ("mass = 1.0", f"mass = {_HUGE}", "[skeleton.link][0].mass must be finite"),
        ("pos = [0.55, 1.21]", f"pos = [{_HUGE}, 1.21]", "[task.target].pos must contain"),
    ],
    ids=["scalar gain", "simulator number", "link number", "number list"],
)
def test_an_integer_beyond_a_float_is_a_config_error(
    plugins: Registry, tmp_path: Path, old: str, new: str, where: str
) -> None:
    # It raised OverflowError inside the parse, reported as a bug in the plugin.
    text = (EXAMPLES / "reach.toml").read_text()
    assert old in text
    path = tmp_path / "huge.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_scenario(path, registry=plugins)
    message = str(caught.value)
    assert message.startswith(f"{path}: {where}")
    assert "an integer of 401 digits (beyond a float's range)" in message
