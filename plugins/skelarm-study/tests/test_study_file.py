"""Study files: the blocks, key paths and every error naming the study file and the key."""

from __future__ import annotations

import copy
import pickle
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import attrs
import numpy as np
import pytest

from skelarm import Registry
from skelarm.config import ConfigError
from skelarm.scenario import SectionMemo, scenario_from_config
from skelarm_study import KeyPathError, load_study, parse_key_path, study_from_config
from skelarm_study.keypaths import SharedWriter, get_value, with_values, with_values_shared
from skelarm_study.references import prebuild_references, study_registry
from skelarm_study.studyfile import RunMemo

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


@pytest.fixture
def study(base: dict[str, Any]) -> Any:
    """study(**blocks): a study of the short reach, as if read from s.toml."""
    return lambda **blocks: study_from_config({"scenario": base, **blocks}, source="s.toml")


@pytest.mark.parametrize("where", ["shipped", "beside reach.toml"])
def test_the_issue_example_gives_four_runs(plugins: Registry, tmp_path: Path, where: str) -> None:
    path = EXAMPLES / "studies" / "reach_gains.toml"
    if where == "beside reach.toml":  # the issue's text, verbatim
        shutil.copy(EXAMPLES / "reach.toml", tmp_path / "reach.toml")
        path = tmp_path / "study.toml"
        path.write_text(
            'scenario = "reach.toml"\n[grid]\n"controller.kp" = [100.0, 200.0]\n'
            '"task.target.pos" = [[0.55, 1.21], [0.5, 1.0]]\n'
        )
    s = load_study(path)
    assert len(s) == 4
    assert s.keys == ("controller.kp", "task.target.pos")
    assert [s.values(i) for i in range(4)] == [
        {"controller.kp": 100.0, "task.target.pos": [0.55, 1.21]},
        {"controller.kp": 100.0, "task.target.pos": [0.5, 1.0]},
        {"controller.kp": 200.0, "task.target.pos": [0.55, 1.21]},
        {"controller.kp": 200.0, "task.target.pos": [0.5, 1.0]},
    ]
    scenarios = s.check()
    assert scenarios[1].controller_config["kp"] == 100.0
    np.testing.assert_array_equal(scenarios[1].task.target, [0.5, 1.0])
    assert scenarios[1].controller_config["kd"] == 30.0  # the base's other keys stay


def test_key_paths_count_list_positions_from_one(base: dict[str, Any]) -> None:
    assert parse_key_path("skeleton.link.2.mass") == ("skeleton", "link", 1, "mass")
    config = with_values(base, {"skeleton.link.2.mass": 3.0, "initial.q.1": 10.0})
    assert config["skeleton"]["link"][1]["mass"] == 3.0
    assert config["initial"]["q"] == [10.0, 57.3]
    assert get_value(config, parse_key_path("controller.kd")) == 30.0
    with pytest.raises(
        KeyPathError, match=r"'skeleton\.link\.0\.mass' list positions count from 1"
    ):
        parse_key_path("skeleton.link.0.mass")


@pytest.mark.parametrize(
    ("key", "reason"),
    [
        ("skeleton.link.0.mass", "list positions count from 1, got 0"),
        ("controller..kp", "has an empty segment"),
        ("1.kp", "must start with a section name such as 'controller'"),
    ],
)
def test_a_malformed_key_path_in_a_study_is_named_once(study: Any, key: str, reason: str) -> None:
    with pytest.raises(ConfigError) as info:
        study(grid={key: [1.0]})
    assert str(info.value) == f's.toml: [grid]."{key}" {reason}'


def test_a_shared_config_is_the_config_and_leaves_the_base_alone(base: dict[str, Any]) -> None:
    values = {"skeleton.link.2.mass": 3.0, "initial.q.1": 10.0, "task.target.pos": [0.5, 1.0]}
    before = copy.deepcopy(base)
    shared = with_values_shared(base, values)
    assert shared == with_values(base, values)
    assert base == before  # only the tables on the key paths were copied
    assert shared["simulator"] is base["simulator"]
    assert shared["skeleton"]["link"][0] is base["skeleton"]["link"][0]
    with pytest.raises(KeyPathError):
        with_values_shared(base, {"skeleton.link.3.mass": 1.0})


def test_a_shared_config_equals_the_copied_one_key_for_key(base: dict[str, Any]) -> None:
    # Several keys under one table (copied once), a new last key, a list position, a
    # value that must not be shared, and every refusal worded as with_values words it.
    value = [0.5, 1.0]
    values = {
        "controller.kp": 150.0,
        "controller.ki": 1.0,
        "task.target.pos": value,
        "initial.q.2": 12.0,
        "skeleton.link.1.length": 0.9,
    }
    before = copy.deepcopy(base)
    shared = with_values_shared(base, values)
    assert shared == with_values(base, values)
    assert base == before
    assert shared["task"]["target"]["pos"] is not value
    for bad in (
        {"skeleton.link.3.mass": 1.0},
        {"controller.kp.x": 1.0},
        {"initial.q.x": 1.0},
        {"nothing.here": 1.0},
        {"task.target.pos.3": 1.0},
        {"simulator.dt.1": 1.0},
    ):
        with pytest.raises(KeyPathError) as copied:
            with_values(base, bad)
        with pytest.raises(KeyPathError) as shared_error:
            with_values_shared(base, bad)
        assert str(shared_error.value) == str(copied.value)
        assert shared_error.value.key == copied.value.key
        assert base == before


@pytest.mark.parametrize(
    "keys",
    [
        ("task.target.pos", "controller.kp", "controller.kd"),
        ("controller.ki", "initial.q.2", "skeleton.link.1.length", "skeleton.link.2.mass"),
        ("simulator.dt",),
    ],
)
def test_a_shared_writer_writes_what_with_values_shared_writes(
    base: dict[str, Any], keys: tuple[str, ...]
) -> None:
    # Each path walked once for many runs' values (new last keys, list positions,
    # several keys under one table, given in another order than the writer's).
    writer = SharedWriter.of(base, keys)
    assert writer is not None
    before = copy.deepcopy(base)
    for i in range(3):
        values = {key: [0.5 + i, 1.0] if key.endswith("pos") else 1.5 + i for key in keys}
        values = dict(reversed(values.items()))
        written = writer.write(values)
        shared = with_values_shared(base, values)
        assert written == shared
        # The same tables in the same key order, the same ones shared with the base.
        assert pickle.dumps(written) == pickle.dumps(shared)
        for section, table in written.items():
            assert (table is base[section]) == (shared[section] is base[section])
        assert base == before


@pytest.mark.parametrize(
    "keys",
    [
        ("skeleton.link.3.mass",),  # past the list's end
        ("task.target.pos.3",),
        ("controller.kp.x",),  # through a number
        ("nothing.here",),  # a table that is not there
        ("initial.q.x",),  # a list by a name
        ("task.1",),  # a table by a position
        ("task.target", "task.target.pos"),  # one path through another's value
    ],
)
def test_a_shared_writer_leaves_other_paths_to_with_values_shared(
    base: dict[str, Any], keys: tuple[str, ...]
) -> None:
    assert SharedWriter.of(base, keys) is None


def test_a_bad_gain_in_run_700_of_a_long_study_is_found_on_the_fast_path(
    plugins: Registry, study: Any
) -> None:
    # The path run_study takes: the references' requests parsed ahead (the runs'
    # configs written by a SharedWriter, their tasks kept), then every run built.
    gains = [100.0 + i for i in range(1000)]
    gains[700] = -5.0
    targets = [[0.5 + 0.0001 * i, 1.0] for i in range(1000)]
    s = study(zip={"controller.kp": gains, "task.target.pos": targets})
    registry = study_registry(plugins)
    memo = RunMemo()
    prebuild_references(s, range(len(s)), registry, memo)
    assert memo._writer is not None  # the fast path is the one under test
    with pytest.raises(ConfigError) as info:
        s.check(registry=registry, memo=memo)
    [line] = str(info.value).splitlines()
    assert line.startswith('s.toml: [zip]."controller.kp" = -5.0 (run 700): ')
    assert "[controller].kp must be >= 0, got -5.0" in line


def test_a_bad_target_in_a_grid_is_found_in_each_of_its_runs_on_the_fast_path(
    plugins: Registry, study: Any
) -> None:
    s = study(grid={"task.target.pos": [[0.55, 1.21], [0.5, "x"]], "controller.kp": [100.0, 200.0]})
    registry = study_registry(plugins)
    memo = RunMemo()
    prebuild_references(s, range(len(s)), registry, memo)
    assert memo._writer is not None
    with pytest.raises(ConfigError) as info:
        s.check(registry=registry, memo=memo)
    [line] = str(info.value).splitlines()
    assert line.startswith("s.toml: [grid].\"task.target.pos\" = [0.5, 'x'] (runs 2, 3): ")
    assert "pos must be a list of numbers, item 1 is 'x'" in line


def test_grid_zip_and_random_combine_as_a_product_with_repeats(study: Any) -> None:
    s = study(
        grid={"controller.kp": [100.0, 200.0]},
        zip={"controller.kd": [20.0, 30.0, 40.0], "simulator.dt": [0.002, 0.001, 0.0005]},
        random={"samples": 2, "seed": 3, "skeleton.link.2.mass": {"uniform": [0.5, 1.5]}},
        repeats=2,
    )
    assert len(s) == 2 * 3 * 2 * 2
    assert s.values(0) == s.values(1)  # repeats are adjacent
    assert (s.repeat(0), s.repeat(1)) == (0, 1)
    assert s.values(0)["controller.kd"] == 20.0 and s.values(0)["simulator.dt"] == 0.002
    assert s.values(4)["controller.kd"] == 30.0 and s.values(4)["simulator.dt"] == 0.001
    masses = {s.values(i)["skeleton.link.2.mass"] for i in range(len(s))}
    assert len(masses) == 2 and all(0.5 <= m <= 1.5 for m in masses)
    again = study(random={"samples": 2, "seed": 3, "skeleton.link.2.mass": {"uniform": [0.5, 1.5]}})
    assert {v["skeleton.link.2.mass"] for v in again.variants} == masses  # seeded


def test_probe_runs_take_each_distinct_value_of_each_key_once(study: Any) -> None:
    s = study(
        grid={"controller.kp": [100.0, 200.0, 300.0], "task.target.pos": [[0.5, 1.0], [0.4, 1.1]]},
        zip={"controller.kd": [20.0, 20.0, 30.0], "simulator.dt": [0.002, 0.001, 0.002]},
        repeats=2,
    )
    # 3 gains x 2 targets x 3 zip rows, each variant twice: run = 2 * variant.
    # kp 200, 300 first at variants 6, 12; target [0.4, 1.1] at 3; the second zip row
    # (kd 20 again, a new dt) at 1, the third (kd 30) at 2; variant 0 has every first value.
    assert s.probe_runs() == [0, 2, 4, 6, 12, 24]
    probed = [s.values(run) for run in s.probe_runs()]
    for key in s.keys:
        every = {repr(s.values(run)[key]) for run in range(len(s))}
        assert {repr(v[key]) for v in probed} == every, key
    assert all(s.repeat(run) == 0 for run in s.probe_runs())
    # A value equal to another but of another type is a value of its own (1 vs 1.0).
    s = study(zip={"controller.kp": [100, 100.0, 100]})
    assert s.probe_runs() == [0, 1]
    assert study().probe_runs() == [0]  # nothing varied: the base scenario


def test_random_normal_and_choice_draw_vectors_and_values(study: Any) -> None:
    s = study(
        random={
            "samples": 50,
            "seed": 1,
            "initial.q": {"normal": [[30.0, 60.0], [1.0, 0.0]]},
            "controller.kp": {"choice": [100.0, 300.0]},
        }
    )
    q = np.array([v["initial.q"] for v in s.variants])
    assert q.shape == (50, 2) and np.all(q[:, 1] == 60.0) and abs(q[:, 0].mean() - 30.0) < 1.0
    assert {v["controller.kp"] for v in s.variants} == {100.0, 300.0}


def test_a_varied_controller_type_takes_its_own_table(plugins: Registry, study: Any) -> None:
    s = study(
        grid={"controller.type": ["joint_pd", "computed_torque"], "controller.kd": [10.0]},
        controllers={"joint_pd": {"kp": 500.0}},
    )
    first, second = s.check()
    assert first.controller_config == {"type": "joint_pd", "kp": 500.0, "kd": 10.0}
    assert second.controller_config == {"type": "computed_torque", "kd": 10.0}


@pytest.mark.parametrize(
    ("blocks", "where", "message"),
    [
        (
            {"grid": {"skeleton.link.3.mass": [1.0]}},
            '[grid]."skeleton.link.3.mass"',
            "has 2 entries",
        ),
        (
            {"grid": {"skeleton.links.1.mass": [1.0]}},
            '[grid]."skeleton.links.1.mass"',
            "no table 'links'",
        ),
        ({"grid": {"controller.kp": 5.0}}, '[grid]."controller.kp"', "non-empty list"),
        ({"zip": {"controller.kp": [1.0], "controller.kd": [1.0, 2.0]}}, "zip lists", "one length"),
        (
            {"random": {"controller.kp": {"uniform": [1.0, 2.0]}}},
            "[random].samples",
            "whole number",
        ),
        (
            {"random": {"samples": 2, "controller.kp": {"gauss": [1, 2]}}},
            '[random]."controller.kp"',
            "one of",
        ),
        (
            {"random": {"samples": 2, "controller.kp": {"uniform": [3.0, 2.0]}}},
            '[random."controller.kp"].uniform',
            "low <= high",
        ),
        (
            {"grid": {"controller.kp": [1.0]}, "zip": {"controller.kp": [2.0]}},
            '[zip]."controller.kp"',
            "also varied",
        ),
        ({"repeats": 0}, "repeats", ">= 1"),
        ({"sweep": {}}, "sweep", "not a study key"),
    ],
)
def test_bad_study_files_name_the_file_and_the_key(
    study: Any, blocks: dict[str, Any], where: str, message: str | None
) -> None:
    with pytest.raises(ConfigError) as info:
        study(**blocks)
    text = str(info.value)
    assert text.startswith("s.toml: ")
    assert where in text
    if message is not None:
        assert message in text


def test_bad_values_are_found_in_every_run_before_anything_runs(
    plugins: Registry, study: Any
) -> None:
    s = study(grid={"controller.kp": [100.0, -1.0, -2.0], "skeleton.link.1.mass": [1.0]})
    with pytest.raises(ConfigError) as info:
        s.check()
    lines = str(info.value).splitlines()
    assert len(lines) == 2
    assert all(line.startswith('s.toml: [grid]."controller.kp" = -') for line in lines)
    assert "(run 1)" in lines[0] and "[controller].kp" in lines[0]


def test_an_unknown_last_key_is_reported_by_the_scenario_it_reaches(
    plugins: Registry, study: Any
) -> None:
    with pytest.raises(
        ConfigError, match=r's\.toml: \[grid\]\."controller\.kpp" = 1\.0 \(run 0\): .*kpp'
    ):
        study(grid={"controller.kpp": [1.0]}).check()


def test_an_unreachable_target_is_blamed_on_the_target_key(plugins: Registry, study: Any) -> None:
    s = study(grid={"task.target.pos": [[0.55, 1.21], [5.0, 5.0]]})
    with pytest.raises(
        ConfigError, match=r'\[grid\]\."task\.target\.pos" = \[5\.0, 5\.0\] \(run 1\)'
    ):
        s.check()


def test_missing_scenario_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('scenario = "nope.toml"\n[grid]\n"controller.kp" = [1.0]\n')
    with pytest.raises(ConfigError, match=r"s\.toml: scenario = 'nope\.toml'.*file not found"):
        load_study(path)


def test_studies_pickle(study: Any) -> None:
    s = study(grid={"controller.kp": [1.0, 2.0]})
    again = pickle.loads(pickle.dumps(s))
    assert again.variants == s.variants and again.fingerprint == s.fingerprint


def _same_scenario(a: Any, b: Any) -> None:
    """Two scenarios built from one config are the same scenario (field by field)."""
    assert a.skeleton is not b.skeleton
    assert a.skeleton.model.packed.tobytes() == b.skeleton.model.packed.tobytes()
    assert a.skeleton.model.base_length == b.skeleton.model.base_length
    assert a.skeleton.q.tobytes() == b.skeleton.q.tobytes()
    assert a.skeleton.dq.tobytes() == b.skeleton.dq.tobytes()
    for field in attrs.fields(type(a.simulator)):
        x, y = getattr(a.simulator, field.name), getattr(b.simulator, field.name)
        assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, field.name
    assert a.source_config == b.source_config
    assert a.task.type == b.task.type and a.task.duration == b.task.duration
    assert a.task.target.tobytes() == b.task.target.tobytes()
    law_a, law_b = a.controller.compiled_law(), b.controller.compiled_law()
    for name in ("params", "reference", "state", "work"):
        assert getattr(law_a, name).tobytes() == getattr(law_b, name).tobytes(), name


def test_each_checked_scenario_is_what_scenario_from_config_builds(
    plugins: Registry, study: Any
) -> None:
    # Tables shared by runs (built once by the check's memo) and tables that vary.
    s = study(
        grid={
            "skeleton.link.2.mass": [0.8, 1.2],
            "simulator.dt": [0.002, 0.001],
            "initial.q": [[34.4, 57.3], [20.0, 70.0]],
        },
        zip={"controller.kp": [150.0, 250.0], "task.target.pos": [[0.55, 1.21], [0.5, 1.0]]},
    )
    checked = s.check(registry=plugins)
    assert len(checked) == 16
    for run, scenario in enumerate(checked):
        alone = scenario_from_config(s.config(run), base_dir=s.base_dir, registry=plugins)
        _same_scenario(scenario, alone)
    # The memo hands every run its own arm: posing run 0 leaves run 1 (same tables) alone.
    assert checked[0].skeleton.model is checked[1].skeleton.model
    checked[0].skeleton.set_pose([0.1, 0.2])
    np.testing.assert_allclose(checked[1].skeleton.q, np.radians([34.4, 57.3]))


def _containers(value: Any) -> Iterator[Any]:
    """Every table and list in ``value`` (itself included)."""
    if isinstance(value, dict | list):
        yield value
        for item in value.values() if isinstance(value, dict) else value:
            yield from _containers(item)


def _same_data(a: Any, b: Any) -> bool:
    """Equal value for value and type for type, keys in the same order."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same_data(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same_data(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def test_checked_scenarios_keep_configs_of_their_own(plugins: Registry, study: Any) -> None:
    # The runs share the study's [skeleton], [initial], [simulator] and [task] tables
    # (only [controller] varies); each scenario keeps a copy of them all, whether
    # built by a memo that knows the study's tables (as run_study builds) or not.
    s = study(grid={"controller.kp": [100.0, 200.0]})
    for memo in (None, RunMemo()):
        checked = s.check(registry=plugins, memo=memo)
        for run, scenario in enumerate(checked):
            assert _same_data(scenario.source_config, s.config(run))
        first, second = (set(map(id, _containers(c.source_config))) for c in checked)
        assert not first & second and not first & set(map(id, _containers(s.base)))
        checked[0].source_config["skeleton"]["link"][0]["mass"] = 5.0
        assert checked[1].source_config["skeleton"]["link"][0]["mass"] == 1.0
        assert s.base["skeleton"]["link"][0]["mass"] == 1.0
    # Any plain data, copied value for value (a list met twice is copied twice); any
    # other (a tuple, an array) as tomlio.copy_data copies it.
    twice = [-0.0, 2**70]
    s.base["plain"] = {"a": [1, 1.0, True, None, "x", twice, twice], "b": {"c": float("inf")}}
    s.base["other"] = {"a": (1, 2), "b": np.arange(3.0)}
    memo = RunMemo()
    assert memo.take_config(s, 0) is None  # (the memo now knows the study's tables)
    plain = memo.copy(s.base["plain"])
    assert _same_data(plain, s.base["plain"]) and plain["a"][5] is not plain["a"][6]
    assert not set(map(id, _containers(plain))) & set(map(id, _containers(s.base)))
    other = memo.copy(s.base["other"])
    assert other["a"] == (1, 2) and type(other["b"]) is np.ndarray
    assert other["b"] is not s.base["other"]["b"]


def test_a_bad_shared_table_is_reported_in_every_run(plugins: Registry, study: Any) -> None:
    # Built once by the check's memo, found in every run: one line naming the runs.
    s = study(grid={"skeleton.link.1.mass": [-1.0], "controller.kp": [100.0, 200.0, 300.0]})
    with pytest.raises(ConfigError) as info:
        s.check(registry=plugins)
    assert str(info.value) == (
        's.toml: [grid]."skeleton.link.1.mass" = -1.0 (runs 0-2): '
        "[skeleton.link][0].mass must be >= 0, got -1.0"
    )


def test_a_problem_is_blamed_on_the_varied_key_it_is_about(plugins: Registry, study: Any) -> None:
    # Not on controller.type, which replaces the whole [controller] table.
    s = study(grid={"controller.type": ["joint_pd", "computed_torque"], "controller.kq": [1.0]})
    with pytest.raises(ConfigError) as info:
        s.check(registry=plugins)
    assert str(info.value) == (
        's.toml: [grid]."controller.kq" = 1.0 (runs 0, 1): '
        "[controller] has unknown key 'kq' (valid keys: kp, kd)"
    )


def test_a_controllers_table_mistake_names_that_table(plugins: Registry, study: Any) -> None:
    s = study(
        grid={"controller.type": ["joint_pd", "computed_torque"], "controller.kp": [1.0, 2.0]},
        controllers={"joint_pd": {"kd": "x", "kdd": 1.0}},
    )
    with pytest.raises(ConfigError) as info:
        s.check(registry=plugins)
    assert str(info.value).splitlines() == [
        "s.toml: [controllers.joint_pd].kd must be a number, got 'x' (str)",
        "s.toml: [controllers.joint_pd] has unknown key 'kdd' (valid keys: kp, kd)",
    ]


def test_a_controllers_table_no_run_takes_is_refused(study: Any) -> None:
    with pytest.raises(ConfigError) as info:
        study(
            grid={"controller.type": ["joint_pd"]},
            controllers={"joint_pd": {}, "computed_torqe": {"kp": -1.0}},
        )
    assert str(info.value) == (
        "s.toml: [controllers.computed_torqe] is for a controller type no run takes "
        "(the runs take 'joint_pd')"
    )
    with pytest.raises(ConfigError, match=r"\[controllers\.joint_pd\] is used only by runs whose"):
        study(grid={"controller.kp": [1.0]}, controllers={"joint_pd": {"kp": 1.0}})
    # A random choice's types count.
    study(
        random={"samples": 1, "controller.type": {"choice": ["joint_pd", "computed_torque"]}},
        controllers={"computed_torque": {"kp": 1.0}},
    )


def test_a_base_scenario_mistake_is_named_once_in_its_own_file(
    plugins: Registry, base: dict[str, Any], tmp_path: Path
) -> None:
    import tomli_w

    base["skeleton"]["link"][0]["length"] = -1.0
    (tmp_path / "arm.toml").write_text(tomli_w.dumps(base))
    (tmp_path / "s.toml").write_text(
        'scenario = "arm.toml"\n[grid]\n"controller.kp" = [1.0, 2.0]\n'
    )
    with pytest.raises(ConfigError) as info:
        load_study(tmp_path / "s.toml").check(registry=plugins)
    assert (
        str(info.value)
        == f"{tmp_path / 'arm.toml'}: [skeleton.link][0].length must be > 0, got -1.0"
    )
    inline = study_from_config(
        {"scenario": base, "grid": {"controller.kp": [1.0, 2.0]}}, source="s.toml"
    )
    with pytest.raises(ConfigError) as info:
        inline.check(registry=plugins)
    assert str(info.value) == "s.toml: [scenario.skeleton.link][0].length must be > 0, got -1.0"


def test_a_clamped_start_pose_warns_for_every_run(plugins: Registry, study: Any) -> None:
    from skelarm.model import JointLimitWarning

    s = study(grid={"initial.q": [[34.4, 400.0]], "controller.kp": [100.0, 200.0]})
    with pytest.warns(JointLimitWarning) as caught:
        s.check(registry=plugins)
    assert sum("run 0" in str(w.message) for w in caught) == 1
    assert sum("run 1" in str(w.message) for w in caught) == 1


def test_a_section_memo_builds_a_shared_table_once(plugins: Registry, base: dict[str, Any]) -> None:
    memo = SectionMemo()
    first = scenario_from_config(base, registry=plugins, memo=memo)
    other = copy.deepcopy(base)
    other["controller"]["kp"] = 300.0
    second = scenario_from_config(other, registry=plugins, memo=memo)
    assert len(memo.skeletons) == 1 and len(memo.simulators) == 1
    assert first.skeleton is not second.skeleton
    assert first.skeleton.model is second.skeleton.model  # immutable: shared
    other["skeleton"]["link"][0]["length"] = 1.1
    third = scenario_from_config(other, registry=plugins, memo=memo)
    assert len(memo.skeletons) == 2
    assert third.skeleton.model.lengths[0] == 1.1


def test_a_task_parsed_ahead_is_the_one_scenario_parse(
    plugins: Registry, base: dict[str, Any]
) -> None:
    memo = SectionMemo()
    task, problems = memo.task(base["task"], plugins)
    assert task is not None and problems == []
    first = scenario_from_config(base, registry=plugins, memo=memo)
    alone = scenario_from_config(base, registry=plugins)
    assert first.task is task  # parsed once, and taken by one scenario only
    assert memo.tasks == {}
    second = scenario_from_config(base, registry=plugins, memo=memo)
    assert second.task is not task
    for built in (first, second):
        assert built.task is not None and alone.task is not None
        assert np.array_equal(built.task.target, alone.task.target)
        assert built.source_config == alone.source_config
        assert built.source_config["task"] is not base["task"]
    # Another table (even an equal one), registry or directory parses again.
    memo.task(base["task"], plugins)
    other = {**base, "task": copy.deepcopy(base["task"])}
    assert scenario_from_config(other, registry=plugins, memo=memo).task is not task
    assert memo._parsed_task(base["task"], plugins, Path("elsewhere")) is None


def test_a_run_memo_keeps_a_runs_config_for_its_scenario(plugins: Registry, study: Any) -> None:
    s = study(grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0]]})
    memo = RunMemo()
    config = memo.config(s, 1)
    assert config == s.shared_config(1) and memo.config(s, 1) is config
    task, _ = memo.task(config["task"], plugins, s.base_dir)
    built = s.check(registry=plugins, memo=memo)
    assert built[1].task is task and memo.configs == {} and memo.tasks == {}
    assert np.array_equal(built[1].task.target, s.scenario(1, registry=plugins).task.target)


def test_a_run_memo_reads_the_shared_tables_once_by_identity(plugins: Registry, study: Any) -> None:
    s = study(grid={"controller.kp": [100.0, 200.0, 300.0], "task.target.pos": [[0.5, 1.0]]})
    memo = RunMemo()
    checked = s.check(registry=plugins, memo=memo)
    # The runs' [skeleton]/[initial] and [simulator] are the study's base tables: read
    # once each (the memo holds each table it knows by identity), not once per run.
    assert len(memo._keys) == 2 and len(memo.skeletons) == 1 and len(memo.simulators) == 1
    for run, scenario in enumerate(checked):
        alone = scenario_from_config(s.config(run), base_dir=s.base_dir, registry=plugins)
        _same_scenario(scenario, alone)
        assert scenario.source_config["skeleton"] is not s.base["skeleton"]
    # Each scenario keeps its own copy of the tables it shares with the study.
    assert len({id(scenario.source_config["skeleton"]) for scenario in checked}) == 3


_HUGE = 10**400  # a TOML integer (they have no bound)
_TEN = [float(v) for v in range(1, 11)]


@pytest.mark.parametrize(
    ("blocks", "message"),
    [
        ({"repeats": _HUGE}, "s.toml: repeats must be at most 10,000,000, got a number of 401"),
        (
            {"random": {"samples": 10**8, "controller.kp": {"uniform": [1.0, 2.0]}}},
            "s.toml: [random].samples must be at most 10,000,000, got 100,000,000",
        ),
        (
            {
                "grid": {
                    k: _TEN
                    for k in (
                        "controller.kp",
                        "controller.kd",
                        "initial.q.1",
                        "initial.q.2",
                        "initial.dq.1",
                        "initial.dq.2",
                        "task.duration",
                        "simulator.dt",
                    )
                }
            },
            "s.toml: [grid] has 100,000,000 combinations; at most 10,000,000",
        ),
        (
            {
                "repeats": 20,
                "grid": {"controller.kp": _TEN, "controller.kd": _TEN},
                "random": {"samples": 10**5, "initial.q.1": {"uniform": [0.0, 1.0]}},
            },
            "s.toml: has 200,000,000 runs; at most 10,000,000 fit in one study",
        ),
        (
            {"random": {"samples": 2, "controller.kp": {"uniform": [1.0, _HUGE]}}},
            '[random."controller.kp"].uniform must be two finite numbers',
        ),
    ],
    ids=["repeats", "samples", "grid", "product", "integer bound"],
)
def test_a_study_too_large_or_beyond_a_float_is_refused_before_it_is_made(
    study: Any, blocks: dict[str, Any], message: str
) -> None:
    # They crashed (OverflowError, "Maximum allowed dimension exceeded") or would have
    # made 10⁸ variants in memory before anything checked them.
    with pytest.raises(ConfigError) as info:
        study(**blocks)
    assert message in str(info.value)
