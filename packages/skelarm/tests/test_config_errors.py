"""Malformed scenario configs: every one gives a `ConfigError` naming the file and the
key path of each problem (SPEC §13), never a traceback or a half-loaded scenario.

Each case edits a valid two-link scenario of the test plugin (task type ``goal_pose``,
controller ``pd_test``) and names the exact text the user must see, written from the
spec's key-path notation: ``[skeleton.link][1].mass``, ``[initial].q``, ``[task].dt``…
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

import skelarm
from skelarm import ConfigError, Registry, load_scenario, run_scenario, scenario_from_config

Edit = Callable[[dict[str, Any]], None]


def _link(i: int, **values: Any) -> Edit:
    def edit(config: dict[str, Any]) -> None:
        config["skeleton"]["link"][i].update(values)

    return edit


def _drop_link_key(i: int, key: str) -> Edit:
    def edit(config: dict[str, Any]) -> None:
        del config["skeleton"]["link"][i][key]

    return edit


def _set(section: str, **values: Any) -> Edit:
    def edit(config: dict[str, Any]) -> None:
        config.setdefault(section, {}).update(values)

    return edit


def _drop(section: str, key: str | None = None) -> Edit:
    def edit(config: dict[str, Any]) -> None:
        if key is None:
            del config[section]
        else:
            del config[section][key]

    return edit


def _top(**values: Any) -> Edit:
    def edit(config: dict[str, Any]) -> None:
        config.update(values)

    return edit


def _no_links(config: dict[str, Any]) -> None:
    config["skeleton"]["link"] = []


def _link_not_a_table(config: dict[str, Any]) -> None:
    config["skeleton"]["link"][0] = 1.5


# (id, edit, text that must appear after "bad.toml: ")
CASES: list[tuple[str, Edit, str]] = [
    ("negative mass", _link(1, mass=-1.0), "[skeleton.link][1].mass must be >= 0, got -1.0"),
    ("zero length", _link(0, length=0.0), "[skeleton.link][0].length must be > 0"),
    ("negative length", _link(1, length=-0.2), "[skeleton.link][1].length must be > 0"),
    ("missing length", _drop_link_key(0, "length"), "[skeleton.link][0].length is required"),
    ("missing inertia", _drop_link_key(1, "inertia"), "[skeleton.link][1].inertia is required"),
    (
        "string for a number",
        _link(1, inertia="heavy"),
        "[skeleton.link][1].inertia must be a number",
    ),
    ("bool for a number", _link(0, mass=True), "[skeleton.link][0].mass must be a number"),
    ("NaN mass", _link(0, mass=math.nan), "[skeleton.link][0].mass must be finite"),
    ("infinite inertia", _link(1, inertia=math.inf), "[skeleton.link][1].inertia must be finite"),
    (
        "min > max limits",
        _link(0, limits=[90.0, 10.0]),
        "[skeleton.link][0].limits must have min < max",
    ),
    (
        "min = max limits",
        _link(1, limits=[10.0, 10.0]),
        "[skeleton.link][1].limits must have min < max",
    ),
    ("one-number com", _link(1, com=[0.1]), "[skeleton.link][1].com must be two numbers"),
    ("unknown link key", _link(0, colour="red"), "[skeleton.link][0] has unknown key 'colour'"),
    (
        "alias conflicts with key",
        _link(0, qmin=-90.0, limits=[-90.0, 90.0]),
        "[skeleton.link][0].qmin conflicts with 'limits'",
    ),
    ("link not a table", _link_not_a_table, "[skeleton.link][0] must be a table"),
    (
        "negative base length",
        _set("skeleton", base_length=-0.1),
        "[skeleton].base_length must be >= 0",
    ),
    ("no links", _no_links, "[skeleton].link must list at least one link"),
    ("no skeleton", _drop("skeleton"), "[skeleton] is required"),
    ("initial q too long", _set("initial", q=[1.0, 2.0, 3.0]), "[initial].q needs 2 values"),
    ("initial q too short", _set("initial", q=[1.0]), "[initial].q needs 2 values"),
    ("initial q a string", _set("initial", q="10, 20"), "[initial].q must be a list of numbers"),
    (
        "initial dq NaN",
        _set("initial", dq=[0.0, math.nan]),
        "[initial].dq must contain only finite numbers",
    ),
    ("unknown initial key", _set("initial", qq=[0.0, 0.0]), "[initial] has unknown key 'qq'"),
    ("negative dt", _set("simulator", dt=-0.001), "[simulator].dt must be > 0"),
    ("string dt", _set("simulator", dt="fast"), "[simulator].dt must be a number"),
    (
        "string bool",
        _set("simulator", enforce_limits="yes"),
        "[simulator].enforce_limits must be true or false",
    ),
    (
        "3-D gravity",
        _set("simulator", gravity=[0.0, -9.81, 0.0]),
        "[simulator].gravity must be two numbers",
    ),
    (
        "friction per joint wrong length",
        _set("simulator", friction=[0.1, 0.1, 0.1]),
        "[simulator].friction needs one value or 2",
    ),
    (
        "unknown simulator key",
        _set("simulator", substeps=4),
        "[simulator] has unknown key 'substeps'",
    ),
    ("dt in [task]", _set("task", dt=0.001), "[task].dt has moved to the [simulator] table"),
    (
        "enforce_limits in [task]",
        _set("task", enforce_limits=False),
        "[task].enforce_limits has moved to the [simulator] table",
    ),
    ("dt at the top level", _top(dt=0.001), "dt has moved to the [simulator] table"),
    ("zero duration", _set("task", duration=0.0), "[task].duration must be > 0"),
    ("string duration", _set("task", duration="2 s"), "[task].duration must be a number"),
    ("one-number target", _set("task", target=[0.3]), "[task].target must be two numbers"),
    (
        "negative target tolerance",
        _set("task", target={"pos": [0.3, 0.2], "tolerance": -0.01}),
        "[task.target].tolerance must be >= 0",
    ),
    ("missing task type", _drop("task", "type"), "[task].type is required"),
    (
        "task-specific key (plugin)",
        _set("task", goal="up"),
        "[task].goal must be a list of numbers",
    ),
    ("missing controller type", _drop("controller", "type"), "[controller].type is required"),
    ("negative gain", _set("controller", kp=-5.0), "[controller].kp must be >= 0"),
    (
        "gain list wrong length",
        _set("controller", kp=[1.0, 2.0, 3.0]),
        "[controller].kp needs one value or 2",
    ),
    ("dt in [controller]", _set("controller", dt=0.01), "[controller].dt is set by [simulator].dt"),
    ("unknown controller key", _set("controller", kpp=1.0), "[controller] has unknown key 'kpp'"),
    (
        "misspelt section",
        _top(controler={"type": "pd_test"}),
        "controler is not a scenario section",
    ),
]


@pytest.mark.parametrize(("edit", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_config_names_the_file_and_key_path(
    plugin_registry: Registry,
    make_config: Callable[..., dict[str, Any]],
    edit: Edit,
    expected: str,
) -> None:
    config = make_config()
    edit(config)
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(config, source="bad.toml")
    lines = str(caught.value).splitlines()
    assert any(line.startswith(f"bad.toml: {expected}") for line in lines), lines


def test_there_are_at_least_twenty_distinct_malformed_configs() -> None:
    assert len({expected for _, _, expected in CASES}) >= 20


def test_every_problem_of_a_file_is_reported_at_once(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]]
) -> None:
    config = make_config()
    config["skeleton"]["link"][0]["length"] = 0.0
    config["skeleton"]["link"][1]["mass"] = -1.0
    config["initial"]["q"] = [1.0, 2.0, 3.0]
    config["simulator"] = {"dt": -0.5}
    config["task"]["dt"] = 0.001
    config["controller"]["type"] = "no_such_law"
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(config, source="many.toml")
    lines = str(caught.value).splitlines()
    expected = [
        "many.toml: [skeleton.link][0].length must be > 0",
        "many.toml: [skeleton.link][1].mass must be >= 0",
        "many.toml: [initial].q needs 2 values",
        "many.toml: [simulator].dt must be > 0",
        "many.toml: [task].dt has moved to the [simulator] table",
        "many.toml: [controller].type is 'no_such_law'",
    ]
    for text in expected:
        assert any(line.startswith(text) for line in lines), (text, lines)
    assert len(caught.value.problems) == len(expected)


def test_a_file_on_disk_is_named_in_the_message(
    plugin_registry: Registry,
    make_config: Callable[..., dict[str, Any]],
    write_toml: Callable[..., Path],
) -> None:
    config = make_config()
    config["skeleton"]["link"][1]["mass"] = -1.0
    path = write_toml("reach.toml", config)
    with pytest.raises(ConfigError) as caught:
        load_scenario(path)
    assert str(caught.value) == f"{path}: [skeleton.link][1].mass must be >= 0, got -1.0"


def test_unknown_task_type_lists_the_valid_ones_and_the_distribution_to_install(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]]
) -> None:
    config = make_config(task={"type": "reaching", "target": [0.3, 0.2]})
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(config, source="s.toml")
    message = str(caught.value)
    assert (
        "s.toml: [task].type is 'reaching', which is not a registered task type; valid: goal_pose"
        in message
    )
    assert "pip install skelarm-tasks-reaching" in message


def test_unknown_controller_type_lists_the_valid_ones_and_the_distribution_to_install(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]]
) -> None:
    config = make_config(controller={"type": "computed_torque"})
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(config, source="s.toml")
    message = str(caught.value)
    assert "s.toml: [controller].type is 'computed_torque'" in message
    assert "valid: diverge_test, pd_test, spring_test, volatile_test" in message
    assert "pip install skelarm-ctrl-classic" in message


def test_with_no_plugins_installed_the_error_says_none_are(
    make_config: Callable[..., dict[str, Any]],
) -> None:
    with pytest.raises(ConfigError) as caught:
        scenario_from_config(make_config(controller={"type": "mpc"}), source="s.toml")
    message = str(caught.value)
    assert "none (no plugin providing them is installed)" in message
    assert "pip install skelarm-ctrl-mpc" in message


@pytest.mark.parametrize("section", ["task", "controller"])
def test_a_config_without_task_or_controller_is_refused(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]], section: str
) -> None:
    with pytest.raises(
        ValueError, match=rf"s\.toml: \[{section}\] is required for a controlled run"
    ):
        scenario_from_config(make_config(**{section: None}), source="s.toml")


@pytest.mark.parametrize("section", ["task", "controller"])
def test_a_robot_only_scenario_says_what_is_missing_when_running(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]], section: str
) -> None:
    scenario = scenario_from_config(
        make_config(**{section: None}), source="s.toml", controlled=False
    )
    with pytest.raises(
        ConfigError, match=rf"s\.toml: \[{section}\] is required for a controlled run"
    ):
        run_scenario(scenario)


def test_a_robot_only_file_is_valid(
    plugin_registry: Registry, make_config: Callable[..., dict[str, Any]]
) -> None:
    scenario = scenario_from_config(make_config(task=None, controller=None), controlled=False)
    assert scenario.task is None and scenario.controller_type is None
    assert scenario.skeleton.num_joints == 2


@pytest.mark.parametrize(
    ("text", "fragment"),
    [("[skeleton\nlink = 1", "is not valid TOML"), ("", "[skeleton] is required")],
    ids=["syntax error", "empty file"],
)
def test_unreadable_files_name_the_file(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_scenario(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert fragment in str(caught.value)


def test_a_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        skelarm.load_scenario(tmp_path / "nowhere.toml")


class _OtherList(list):  # type: ignore[type-arg]
    """A list that is not exactly ``list``: parsed by the general path, not the fast one."""


class _OtherTuple(tuple):  # type: ignore[type-arg]
    """Likewise a tuple."""


_items = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=2),
    st.none(),
)


@given(st.lists(_items, max_size=4), st.booleans())
def test_the_fast_path_of_a_number_list_parses_as_the_general_one(
    items: list[Any], as_tuple: bool
) -> None:
    from skelarm.config import _finite_list, _vec2

    value: Any = tuple(items) if as_tuple else items
    for parse in (_finite_list, _vec2):
        outcomes = []
        for given_value in (value, (_OtherTuple if as_tuple else _OtherList)(value)):
            try:
                outcomes.append(("ok", parse(given_value)))
            except Exception as exc:  # the same exception, the same message
                outcomes.append((type(exc).__name__, str(exc)))
        fast, general = outcomes
        assert fast == general  # the same floats (none NaN: refused) or the same error
        if fast[0] == "ok":
            assert all(type(v) is float for v in fast[1])
