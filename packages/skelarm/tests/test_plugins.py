"""The plugin manager: loading plugins in-process and from installed entry points,
reporting and skipping broken ones, the environment switches, duplicate names,
unknown types, the runtime ``register_*`` API and the `skelarm.testing` fixtures.

Installed distributions are simulated with a real ``*.dist-info`` (METADATA and
entry_points.txt) on a temporary ``sys.path`` entry, which `importlib.metadata` reads
exactly as it reads a wheel installed by pip or uv.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

import skelarm
from skelarm import ControllerSpec, Registry, TaskTypeSpec
from skelarm.plugins import RUNTIME_PROVIDER, DuplicateNameError, UnknownTypeError
from skelarm.testing import RegistryFactory, build_registry

REPO = Path(__file__).resolve().parents[3]
EXAMPLE = REPO / "examples" / "plugin-example"

TESTPLUGIN_CONTROLLERS = ("pd_test", "spring_test", "volatile_test", "diverge_test")

BROKEN_IMPORT = "import skelarm_no_such_module_anywhere  # noqa: F401\n"
RAISING_HOOK = """
import skelarm

@skelarm.hookimpl
def skelarm_controllers():
    raise RuntimeError("the controller table is on fire")
"""
WRONG_RECORDS = """
import skelarm

@skelarm.hookimpl
def skelarm_controllers():
    return ["not a ControllerSpec"]
"""


def _plugin(name: str, **hooks: Any) -> ModuleType:
    """An in-memory plugin module whose hook functions return the given values."""
    module = ModuleType(name)
    for hook_name, value in hooks.items():

        def hook(value: Any = value) -> Any:
            if isinstance(value, BaseException):
                raise value
            return value

        hook.__name__ = hook_name
        setattr(module, hook_name, skelarm.hookimpl(hook))
    return module


def _noop_builder(params: dict[str, Any], skeleton: skelarm.Skeleton, task: skelarm.Task) -> Any:
    return skelarm.Controller()


# -- in-process plugins --------------------------------------------------------------------
def test_a_plugin_module_registers_every_record_its_hooks_return(testplugin: ModuleType) -> None:
    registry = Registry.from_plugins(testplugin)
    (info,) = registry.plugins
    assert info.error is None
    assert info.provides == {
        "controller": TESTPLUGIN_CONTROLLERS,
        "task type": ("goal_pose",),
        "command": ("hello-test",),
        "metric set": ("goal_metrics",),
    }
    assert sorted(registry.controllers) == sorted(TESTPLUGIN_CONTROLLERS)
    assert registry.controller("pd_test").builder is testplugin.build_pd
    assert registry.reference_builder("goal_pose") is testplugin.goal_reference
    assert registry.provider_of("controller", "pd_test") == "skelarm_testplugin"


def test_a_plugin_whose_hook_raises_is_reported_and_skipped(testplugin: ModuleType) -> None:
    broken = _plugin("broken_hooks", skelarm_controllers=RuntimeError("boom in the hook"))
    registry = Registry.from_plugins(broken, testplugin, strict=False)
    failed, good = registry.plugins
    assert failed.name == "broken_hooks"
    assert failed.error is not None and "RuntimeError: boom in the hook" in failed.error
    assert good.error is None
    assert registry.errors == [failed]
    assert "pd_test" in registry.controllers


def test_a_hook_returning_something_other_than_records_is_reported() -> None:
    registry = Registry.from_plugins(_plugin("odd", skelarm_controllers=["nope"]), strict=False)
    (info,) = registry.plugins
    assert info.error is not None and "expected ControllerSpec records" in info.error
    assert registry.controllers == {}


def test_strict_registry_re_raises_the_plugins_exception() -> None:
    broken = _plugin("broken_hooks", skelarm_controllers=RuntimeError("boom in the hook"))
    with pytest.raises(RuntimeError, match="boom in the hook"):
        Registry.from_plugins(broken, strict=True)


def test_strict_plugins_variable_makes_registries_strict(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SKELARM_STRICT_PLUGINS", "1")
    broken = _plugin("broken_hooks", skelarm_controllers=RuntimeError("boom in the hook"))
    with pytest.raises(RuntimeError, match="boom in the hook"):
        Registry.from_plugins(broken)


def test_strict_plugins_variable_set_to_zero_keeps_skipping(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("SKELARM_STRICT_PLUGINS", "0")
    broken = _plugin("broken_hooks", skelarm_controllers=RuntimeError("boom"))
    assert Registry.from_plugins(broken).errors[0].name == "broken_hooks"


# -- duplicates ----------------------------------------------------------------------------
def test_duplicate_controller_names_are_an_error_naming_both_providers(
    testplugin: ModuleType,
) -> None:
    rival = _plugin("rival_plugin", skelarm_controllers=[ControllerSpec("pd_test", _noop_builder)])
    with pytest.raises(DuplicateNameError) as caught:
        Registry.from_plugins(testplugin, rival, strict=True)
    message = str(caught.value)
    assert "controller 'pd_test'" in message
    assert "skelarm_testplugin" in message and "rival_plugin" in message


def test_a_plugin_with_a_duplicate_name_is_skipped_whole(testplugin: ModuleType) -> None:
    rival = _plugin(
        "rival_plugin",
        skelarm_controllers=[
            ControllerSpec("fresh_controller", _noop_builder),
            ControllerSpec("spring_test", _noop_builder),
        ],
    )
    registry = Registry.from_plugins(testplugin, rival, strict=False)
    assert registry.errors[0].name == "rival_plugin"
    assert "spring_test" in (registry.errors[0].error or "")
    # All or nothing: the rival's other controller is not half-registered.
    assert "fresh_controller" not in registry.controllers
    assert registry.controller("spring_test").builder is not _noop_builder


def test_one_plugin_providing_a_name_twice_is_an_error() -> None:
    twice = _plugin(
        "twice",
        skelarm_task_types=[TaskTypeSpec("hold"), TaskTypeSpec("hold")],
    )
    with pytest.raises(
        DuplicateNameError, match="task type 'hold' is provided by both twice and twice"
    ):
        Registry.from_plugins(twice, strict=True)


def test_registering_a_taken_name_at_runtime_names_both_providers(testplugin: ModuleType) -> None:
    registry = Registry.from_plugins(testplugin)
    with pytest.raises(DuplicateNameError) as caught:
        registry.register(ControllerSpec("pd_test", _noop_builder))
    assert "skelarm_testplugin" in str(caught.value)
    assert RUNTIME_PROVIDER in str(caught.value)


def test_the_same_name_in_different_kinds_does_not_clash() -> None:
    registry = Registry.from_plugins(
        _plugin(
            "both",
            skelarm_controllers=[ControllerSpec("hold", _noop_builder)],
            skelarm_task_types=[TaskTypeSpec("hold")],
        ),
        strict=True,
    )
    assert "hold" in registry.controllers and "hold" in registry.task_types


# -- unknown names -------------------------------------------------------------------------
def test_unknown_builtin_controller_lists_valid_names_and_the_distribution_to_install(
    testplugin: ModuleType,
) -> None:
    registry = Registry.from_plugins(testplugin)
    with pytest.raises(UnknownTypeError) as caught:
        registry.controller("mpc")
    message = str(caught.value)
    assert "[controller].type is 'mpc'" in message
    assert "valid: diverge_test, pd_test, spring_test, volatile_test" in message
    assert "pip install skelarm-ctrl-mpc" in message


def test_unknown_builtin_task_type_names_its_distribution() -> None:
    with pytest.raises(UnknownTypeError) as caught:
        Registry().task_type("periodic_curve")
    message = str(caught.value)
    assert "[task].type is 'periodic_curve'" in message
    assert "none (no plugin providing them is installed)" in message
    assert "pip install skelarm-tasks-tracking" in message


def test_unknown_third_party_type_gets_no_install_hint(testplugin: ModuleType) -> None:
    with pytest.raises(UnknownTypeError) as caught:
        Registry.from_plugins(testplugin).controller("banana_law")
    assert "valid: " in str(caught.value)
    assert "pip install" not in str(caught.value)


# -- the default registry and the runtime API ----------------------------------------------
def test_tests_start_with_an_empty_default_registry() -> None:
    registry = skelarm.get_registry()
    assert registry.plugins == []
    assert skelarm.controller_types() == [] and skelarm.task_types() == []


def test_module_functions_act_on_the_default_registry(plugin_registry: Registry) -> None:
    assert skelarm.get_registry() is plugin_registry
    assert skelarm.controller_types() == sorted(TESTPLUGIN_CONTROLLERS)
    assert skelarm.task_types() == ["goal_pose"]
    assert list(skelarm.reference_builders()) == ["goal_pose"]


def test_runtime_registration_joins_the_default_registry(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    skelarm.register_controller("runtime_pd", testplugin.build_pd, summary="registered late")
    skelarm.register_task_type("runtime_task", summary="late task")
    skelarm.register_reference_builder("runtime_task", testplugin.goal_reference)
    assert "runtime_pd" in skelarm.controller_types()
    assert "runtime_task" in skelarm.task_types()
    assert plugin_registry.provider_of("controller", "runtime_pd") == RUNTIME_PROVIDER
    assert skelarm.reference_builders()["runtime_task"] is testplugin.goal_reference


def test_a_dedicated_reference_builder_replaces_the_task_types_own(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    def other_builder(task: skelarm.Task, skeleton: skelarm.Skeleton, dt: float) -> Any:
        return testplugin.goal_reference(task, skeleton, dt)

    skelarm.register_reference_builder("goal_pose", other_builder)
    assert plugin_registry.reference_builder("goal_pose") is other_builder


def test_build_controller_passes_the_simulator_step_and_rejects_dt_in_the_table(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    skeleton = skelarm.Skeleton(skelarm.ArmModel.from_links([0.3, 0.2], [1.0, 1.0], [0.01, 0.01]))
    task = skelarm.Task(
        type="goal_pose",
        target=skelarm.Target([0.3, 0.1]),
        reference_builder=testplugin.goal_reference,
    )
    spring: Any = skelarm.build_controller(
        {"type": "spring_test", "k": 7.0}, skeleton=skeleton, task=task
    )
    assert spring.k == 7.0
    np.testing.assert_array_equal(spring.target, [0.3, 0.1])
    tracker: Any = skelarm.build_controller("pd_test", skeleton=skeleton, task=task, dt=0.005)
    # pd_test builds its reference on the step it is given: samples 5 ms apart.
    assert tracker.reference.times[1] == 0.005
    with pytest.raises(
        skelarm.ConfigError, match=r"\[controller\]\.dt is set by \[simulator\]\.dt"
    ):
        skelarm.build_controller({"type": "spring_test", "dt": 0.01}, skeleton=skeleton, task=task)


# -- installed entry points ----------------------------------------------------------------
def test_entry_points_of_an_installed_distribution_are_discovered(
    fake_site: Any, testplugin_source: str
) -> None:
    fake_site.install(
        "skelarm-fake-goal",
        "1.2.3",
        {"fake_goal": "fake_goal_plugin"},
        {"fake_goal_plugin": testplugin_source},
    )
    registry = Registry.from_entry_points(only=["fake_goal"])
    (info,) = registry.plugins
    assert (info.name, info.distribution, info.version, info.error) == (
        "fake_goal",
        "skelarm-fake-goal",
        "1.2.3",
        None,
    )
    assert info.provides["controller"] == TESTPLUGIN_CONTROLLERS
    assert registry.provider_of("task type", "goal_pose") == "skelarm-fake-goal"
    assert registry.distributions["skelarm-fake-goal"] == "1.2.3"


def test_a_plugin_that_fails_to_import_is_reported_with_its_distribution_and_skipped(
    fake_site: Any, testplugin_source: str
) -> None:
    fake_site.install(
        "skelarm-fake-broken",
        "0.1",
        {"fake_broken": "fake_broken_plugin"},
        {"fake_broken_plugin": BROKEN_IMPORT},
    )
    fake_site.install(
        "skelarm-fake-goal",
        "1.0",
        {"fake_goal": "fake_goal_plugin"},
        {"fake_goal_plugin": testplugin_source},
    )
    registry = Registry.from_entry_points(only=["fake_broken", "fake_goal"], strict=False)
    by_name = {info.name: info for info in registry.plugins}
    broken = by_name["fake_broken"]
    assert broken.distribution == "skelarm-fake-broken" and broken.version == "0.1"
    assert broken.error is not None
    assert (
        "ModuleNotFoundError" in broken.error and "skelarm_no_such_module_anywhere" in broken.error
    )
    assert by_name["fake_goal"].error is None
    assert "pd_test" in registry.controllers


def test_strict_plugins_variable_re_raises_an_import_failure(
    fake_site: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake_site.install(
        "skelarm-fake-broken",
        "0.1",
        {"fake_broken": "fake_broken_plugin"},
        {"fake_broken_plugin": BROKEN_IMPORT},
    )
    monkeypatch.setenv("SKELARM_STRICT_PLUGINS", "1")
    with pytest.raises(ModuleNotFoundError, match="skelarm_no_such_module_anywhere"):
        Registry.from_entry_points(only=["fake_broken"])


@pytest.mark.parametrize(
    ("source", "fragment"),
    [
        (RAISING_HOOK, "RuntimeError: the controller table is on fire"),
        (WRONG_RECORDS, "expected ControllerSpec"),
    ],
)
def test_an_installed_plugin_whose_hook_fails_is_reported_with_its_distribution(
    fake_site: Any, source: str, fragment: str
) -> None:
    fake_site.install(
        "skelarm-fake-hook", "2.0", {"fake_hook": "fake_hook_plugin"}, {"fake_hook_plugin": source}
    )
    (info,) = Registry.from_entry_points(only=["fake_hook"], strict=False).plugins
    assert (info.name, info.distribution, info.version) == ("fake_hook", "skelarm-fake-hook", "2.0")
    assert info.error is not None and fragment in info.error


def test_duplicates_across_installed_distributions_name_both(
    fake_site: Any, testplugin_source: str
) -> None:
    fake_site.install(
        "skelarm-first", "1.0", {"a_first": "first_plugin"}, {"first_plugin": testplugin_source}
    )
    fake_site.install(
        "skelarm-second", "1.0", {"b_second": "second_plugin"}, {"second_plugin": testplugin_source}
    )
    registry = Registry.from_entry_points(only=["a_first", "b_second"], strict=False)
    first, second = registry.plugins
    assert first.error is None
    assert second.error is not None
    assert "skelarm-first" in second.error and "skelarm-second" in second.error
    assert registry.provider_of("controller", "pd_test") == "skelarm-first"


def _install_three(fake_site: Any, testplugin_source: str) -> None:
    empty = "import skelarm\n"
    fake_site.install(
        "skelarm-fake-a", "1.0", {"fake_a": "fake_a_plugin"}, {"fake_a_plugin": testplugin_source}
    )
    fake_site.install(
        "skelarm-fake-b", "1.0", {"fake_b": "fake_b_plugin"}, {"fake_b_plugin": empty}
    )
    fake_site.install(
        "skelarm-fake-c", "1.0", {"fake_c": "fake_c_plugin"}, {"fake_c_plugin": empty}
    )


def test_load_plugins_variable_is_an_allow_list_of_entry_point_or_distribution_names(
    fake_site: Any, testplugin_source: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_three(fake_site, testplugin_source)
    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", "fake_a, skelarm-fake-c")
    names = [info.name for info in Registry.from_entry_points().plugins]
    assert names == ["fake_a", "fake_c"]


def test_an_empty_load_plugins_variable_loads_nothing(
    fake_site: Any, testplugin_source: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_three(fake_site, testplugin_source)
    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", "")
    registry = Registry.from_entry_points()
    assert registry.plugins == [] and registry.controllers == {}


def test_disable_plugins_variable_skips_the_named_plugins(
    fake_site: Any, testplugin_source: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_three(fake_site, testplugin_source)
    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", "fake_a,fake_b,fake_c")
    monkeypatch.setenv("SKELARM_DISABLE_PLUGINS", "fake_b,skelarm-fake-a")
    names = [info.name for info in Registry.from_entry_points().plugins]
    assert names == ["fake_c"]


# -- the example third-party package -------------------------------------------------------
def test_the_example_plugin_is_discovered_through_its_own_entry_point(
    fake_site: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    entry_points = project["entry-points"]["skelarm"]
    # "Install" the example as an editable install would: its src/ on sys.path, its
    # metadata (name, version, entry points exactly as in its pyproject) in a dist-info.
    monkeypatch.syspath_prepend(str(EXAMPLE / "src"))
    fake_site.install(project["name"], project["version"], entry_points)
    (name,) = entry_points
    registry = Registry.from_entry_points(only=[name], strict=True)
    (info,) = registry.plugins
    assert info.distribution == "skelarm-example-gravity-comp"
    assert "gravity_comp_pd" in info.provides["controller"]
    log = skelarm.run_scenario(
        skelarm.load_scenario(EXAMPLE / "scenario.toml", registry=registry), duration=0.2
    )
    # Starting at rest on the held pose, gravity compensation leaves nothing to correct.
    np.testing.assert_allclose(log["q"], np.broadcast_to(log["q"][0], log["q"].shape), atol=1e-9)


# -- skelarm.testing ------------------------------------------------------------------------
def test_registry_fixture_installs_exactly_the_named_plugins(
    skelarm_registry: RegistryFactory, testplugin: ModuleType
) -> None:
    registry = skelarm_registry(testplugin)
    assert skelarm.get_registry() is registry
    assert [info.name for info in registry.plugins] == ["skelarm_testplugin"]


def test_registry_fixture_loads_installed_plugins_by_entry_point_or_distribution_name(
    skelarm_registry: RegistryFactory, fake_site: Any, testplugin_source: str
) -> None:
    _install_three(fake_site, testplugin_source)
    registry = skelarm_registry("fake_a", "skelarm-fake-c")
    assert [info.name for info in registry.plugins] == ["fake_a", "fake_c"]
    assert skelarm.controller_types() == sorted(TESTPLUGIN_CONTROLLERS)


def test_registry_fixture_refuses_a_plugin_name_that_is_not_installed(
    skelarm_registry: RegistryFactory,
) -> None:
    with pytest.raises(LookupError, match="'skelarm_nowhere'"):
        skelarm_registry("skelarm_nowhere")


def test_registry_fixture_is_strict_unless_told_otherwise() -> None:
    broken = _plugin("broken_hooks", skelarm_controllers=RuntimeError("boom"))
    with pytest.raises(RuntimeError, match="boom"):
        build_registry(broken)
    assert build_registry(broken, strict=False).errors[0].name == "broken_hooks"


def test_testing_plugin_isolates_each_test_from_installed_and_earlier_registries(
    pytester: pytest.Pytester,
) -> None:
    pytester.makeconftest('pytest_plugins = ["skelarm.testing"]\n')
    pytester.makepyfile(
        test_inner="""
        import skelarm
        from skelarm import ControllerSpec, Registry

        def test_first_installs_a_registry(skelarm_registry):
            reg = skelarm_registry()
            reg.register(ControllerSpec("leaky", lambda p, s, t: None))
            assert skelarm.controller_types() == ["leaky"]

        def test_second_sees_an_empty_registry_again():
            assert skelarm.get_registry().plugins == []
            assert skelarm.controller_types() == []
        """
    )
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2)
