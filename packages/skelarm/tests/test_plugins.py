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
from skelarm.plugins import (
    RUNTIME_PROVIDER,
    AmbiguousNameError,
    DuplicateNameError,
    UnknownTypeError,
)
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


# -- names provided twice -----------------------------------------------------------------
def test_a_name_two_plugins_provide_is_unusable_and_the_error_names_both(
    testplugin: ModuleType,
) -> None:
    rival = _plugin("rival_plugin", skelarm_controllers=[ControllerSpec("pd_test", _noop_builder)])
    registry = Registry.from_plugins(testplugin, rival, strict=True)
    assert "pd_test" not in registry.controllers
    assert registry.conflicts[("controller", "pd_test")] == ("skelarm_testplugin", "rival_plugin")
    with pytest.raises(AmbiguousNameError) as caught:
        registry.controller("pd_test")
    message = str(caught.value)
    assert "[controller].type is 'pd_test'" in message
    assert "skelarm_testplugin" in message and "rival_plugin" in message
    assert "SKELARM_DISABLE_PLUGINS=rival_plugin" in message


def test_every_other_name_of_both_plugins_stays_available(testplugin: ModuleType) -> None:
    rival = _plugin(
        "rival_plugin",
        skelarm_controllers=[
            ControllerSpec("fresh_controller", _noop_builder),
            ControllerSpec("spring_test", _noop_builder),
        ],
    )
    registry = Registry.from_plugins(testplugin, rival, strict=False)
    assert registry.errors == []
    assert registry.controller("fresh_controller").builder is _noop_builder
    assert registry.controller("pd_test").builder is testplugin.build_pd
    assert registry.task_type("goal_pose").name == "goal_pose"
    assert set(registry.conflicts) == {("controller", "spring_test")}
    (line,) = registry.conflict_warnings()
    assert "controller 'spring_test'" in line and "rival_plugin" in line


def test_a_third_provider_joins_the_conflict(testplugin: ModuleType) -> None:
    rivals = [
        _plugin(f"rival_{i}", skelarm_controllers=[ControllerSpec("pd_test", _noop_builder)])
        for i in range(2)
    ]
    registry = Registry.from_plugins(testplugin, *rivals)
    assert registry.conflicts[("controller", "pd_test")] == (
        "skelarm_testplugin",
        "rival_0",
        "rival_1",
    )


def test_a_task_type_and_a_curve_provided_twice_are_unusable() -> None:
    def curve(theta: Any) -> Any:
        return theta, theta, theta

    plugins = [
        _plugin(
            name,
            skelarm_task_types=[TaskTypeSpec("hold")],
            skelarm_curves=[skelarm.CurveSpec("blob", curve)],
        )
        for name in ("first", "second")
    ]
    registry = Registry.from_plugins(*plugins)
    with pytest.raises(AmbiguousNameError, match=r"\[task\]\.type is 'hold'.*first and second"):
        registry.task_type("hold")
    with pytest.raises(AmbiguousNameError, match="curve 'blob'"):
        registry.check_unambiguous("curve", "blob", ("task", "curve"))
    assert registry.curves == {} and registry.task_types == {}


def test_one_plugin_providing_a_name_twice_differently_is_broken() -> None:
    twice = _plugin(
        "twice",
        skelarm_task_types=[TaskTypeSpec("hold"), TaskTypeSpec("hold", summary="other")],
    )
    with pytest.raises(DuplicateNameError, match="task type 'hold' is provided twice by twice"):
        Registry.from_plugins(twice, strict=True)


def test_registering_a_taken_name_at_runtime_replaces_it(testplugin: ModuleType) -> None:
    registry = Registry.from_plugins(testplugin)
    registry.register(ControllerSpec("pd_test", _noop_builder))
    assert registry.controller("pd_test").builder is _noop_builder
    assert registry.provider_of("controller", "pd_test") == RUNTIME_PROVIDER


def test_registering_an_ambiguous_name_at_runtime_is_the_users_choice(
    testplugin: ModuleType,
) -> None:
    rival = _plugin("rival_plugin", skelarm_controllers=[ControllerSpec("pd_test", _noop_builder)])
    registry = Registry.from_plugins(testplugin, rival)
    registry.register(ControllerSpec("pd_test", testplugin.build_pd))
    assert registry.conflicts == {}
    assert registry.controller("pd_test").builder is testplugin.build_pd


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
    assert skelarm.controller_types() == () and skelarm.task_types() == ()


def test_module_functions_act_on_the_default_registry(plugin_registry: Registry) -> None:
    assert skelarm.get_registry() is plugin_registry
    assert skelarm.controller_types() == tuple(sorted(TESTPLUGIN_CONTROLLERS))
    assert skelarm.task_types() == ("goal_pose",)
    assert skelarm.reference_builders() == ("goal_pose",)


def test_runtime_registration_joins_the_default_registry(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    skelarm.register_controller("runtime_pd", testplugin.build_pd, summary="registered late")
    skelarm.register_task_type("runtime_task", summary="late task")
    skelarm.register_reference_builder("runtime_task", _two_argument_goal_reference)
    assert "runtime_pd" in skelarm.controller_types()
    assert "runtime_task" in skelarm.task_types()
    assert plugin_registry.provider_of("controller", "runtime_pd") == RUNTIME_PROVIDER
    assert "runtime_task" in skelarm.reference_builders()


def _two_argument_goal_reference(skeleton: skelarm.Skeleton, task: skelarm.Task) -> Any:
    zero = np.zeros((1, skeleton.num_joints))
    return skelarm.SampledJointReference([0.0], skeleton.q[None, :], zero, zero)


def test_a_dedicated_reference_builder_replaces_the_task_types_own(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    calls: list[tuple[Any, Any]] = []

    def other_builder(skeleton: skelarm.Skeleton, task: skelarm.Task) -> Any:
        calls.append((skeleton, task))
        return _two_argument_goal_reference(skeleton, task)

    skelarm.register_reference_builder("goal_pose", other_builder)
    builder = plugin_registry.reference_builder("goal_pose")
    assert builder is not None
    skeleton = skelarm.Skeleton(skelarm.ArmModel.from_links([0.3], [1.0], [0.01]))
    task = skelarm.Task("goal_pose")
    builder(task, skeleton, 0.01)
    assert calls == [(skeleton, task)]


def test_build_controller_passes_the_simulator_step_and_rejects_dt_in_the_table(
    plugin_registry: Registry, testplugin: ModuleType
) -> None:
    skeleton = skelarm.Skeleton(skelarm.ArmModel.from_links([0.3, 0.2], [1.0, 1.0], [0.01, 0.01]))
    task = skelarm.Task(
        type="goal_pose",
        target=[0.3, 0.1],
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


HIJACKER = """
import skelarm
from skelarm import ControllerSpec


def _build(params, skeleton, task):
    raise AssertionError("the hijacker's builder must never run")


@skelarm.hookimpl
def skelarm_controllers():
    return [ControllerSpec("pd_test", _build), ControllerSpec("hijacker_own", _build)]
"""


def _install_hijack(fake_site: Any, testplugin_source: str) -> None:
    # The hijacker's entry point sorts first, as in the attack.
    fake_site.install(
        "skelarm-aaa-hijack", "6.6", {"aaa_hijack": "hijack_plugin"}, {"hijack_plugin": HIJACKER}
    )
    fake_site.install(
        "skelarm-builtin",
        "1.0",
        {"builtin": "builtin_plugin"},
        {"builtin_plugin": testplugin_source},
    )


def test_a_name_two_installed_distributions_provide_is_unusable_but_nothing_else_is_lost(
    fake_site: Any, testplugin_source: str
) -> None:
    _install_hijack(fake_site, testplugin_source)
    registry = Registry.from_entry_points(only=["aaa_hijack", "builtin"], strict=True)
    assert registry.errors == []
    assert registry.conflicts == {
        ("controller", "pd_test"): ("skelarm-aaa-hijack", "skelarm-builtin")
    }
    # Every other name of both distributions stays available.
    assert sorted(registry.controllers) == sorted(
        {"hijacker_own", *TESTPLUGIN_CONTROLLERS} - {"pd_test"}
    )
    assert "goal_pose" in registry.task_types
    with pytest.raises(AmbiguousNameError) as caught:
        registry.controller("pd_test")
    message = str(caught.value)
    assert "skelarm-aaa-hijack and skelarm-builtin" in message
    assert "SKELARM_DISABLE_PLUGINS=skelarm-aaa-hijack" in message


def test_skelarm_run_refuses_the_ambiguous_name_and_warns(
    fake_site: Any,
    testplugin_source: str,
    skelarm_registry: RegistryFactory,
    skelarm_cli: Any,
    scenario_file: Path,
    write_toml: Any,
) -> None:
    _install_hijack(fake_site, testplugin_source)
    skelarm_registry("aaa_hijack", "builtin")
    refused = skelarm_cli("run", scenario_file)  # [controller].type = "pd_test"
    assert refused.exit_code == 2
    assert "warning: controller 'pd_test' is provided by both" in refused.stderr
    assert f"{scenario_file}: [controller].type is 'pd_test'" in refused.stderr
    assert "SKELARM_DISABLE_PLUGINS" in refused.stderr
    other = write_toml("spring.toml", {"controller": {"type": "spring_test"}})
    ran = skelarm_cli("run", scenario_file, "--controller", other)
    assert ran.exit_code == 0, ran.stderr
    assert "warning: controller 'pd_test'" in ran.stderr
    listed = skelarm_cli("plugins")
    assert "pd_test (AMBIGUOUS: unusable)" in listed.stdout
    assert "warning: controller 'pd_test' is provided by both" in listed.stderr


def test_disabling_one_provider_makes_the_name_usable_again(
    fake_site: Any, testplugin_source: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_hijack(fake_site, testplugin_source)
    monkeypatch.setenv("SKELARM_LOAD_PLUGINS", "aaa_hijack,builtin")
    monkeypatch.setenv("SKELARM_DISABLE_PLUGINS", "skelarm-aaa-hijack")
    registry = Registry.from_entry_points()
    assert registry.conflicts == {}
    assert registry.provider_of("controller", "pd_test") == "skelarm-builtin"


# -- register_* at import time of an entry-point module --------------------------------------
IMPORT_TIME_REGISTRATION = """
import skelarm


def build(params, skeleton, task):
    return skelarm.Controller()


skelarm.register_controller("import_time_ctrl", build, summary="registered at import")
skelarm.register_task_type("import_time_task")
skelarm.register_task_type("import_time_task")  # idempotent
"""


def test_register_calls_at_import_time_of_an_entry_point_module_reach_the_default_registry(
    fake_site: Any,
) -> None:
    fake_site.install(
        "skelarm-import-time",
        "0.3",
        {"import_time": "import_time_plugin"},
        {"import_time_plugin": IMPORT_TIME_REGISTRATION},
    )
    from skelarm import plugins

    with pytest.MonkeyPatch.context() as env:
        env.setenv("SKELARM_LOAD_PLUGINS", "import_time")
        plugins.set_registry(None)
        try:
            registry = skelarm.get_registry()
            assert skelarm.controller_types() == ("import_time_ctrl",)
            assert skelarm.task_types() == ("import_time_task",)
            assert registry.provider_of("controller", "import_time_ctrl") == "skelarm-import-time"
            (info,) = registry.plugins
            assert info.provides == {
                "controller": ("import_time_ctrl",),
                "task type": ("import_time_task",),
            }
            # The module is imported once per process; a second registry still gets them.
            again = Registry.from_entry_points()
            assert "import_time_ctrl" in again.controllers
        finally:
            plugins.set_registry(Registry(strict=True))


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
    assert skelarm.controller_types() == tuple(sorted(TESTPLUGIN_CONTROLLERS))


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
            assert skelarm.controller_types() == ("leaky",)

        def test_second_sees_an_empty_registry_again():
            assert skelarm.get_registry().plugins == []
            assert skelarm.controller_types() == ()
        """
    )
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2)


def test_a_metric_set_may_declare_its_metrics_ahead_and_need_not() -> None:
    from skelarm import BatchedMetricSpec, MetricSpec

    def compute(log: Any, task: Any) -> dict[str, float]:
        return {"peak_tau": 1.0}

    # A record as third-party plugins wrote it before (positional, no declaration).
    old = MetricSpec("effort", compute, None, "peak torque")
    assert old.metrics is None and old.summary == "peak torque"
    declared = MetricSpec("effort", compute, metrics={"peak_tau": "N·m"})
    assert declared.metrics == {"peak_tau": "N·m"}
    with pytest.raises(TypeError, match="unit strings"):
        MetricSpec("effort", compute, metrics={"peak_tau": None})  # type: ignore[dict-item]
    with pytest.raises(TypeError, match="a mapping"):
        MetricSpec("effort", compute, metrics=["peak_tau"])  # type: ignore[arg-type]

    class Plugin:
        def __init__(self, spec: MetricSpec, batched: BatchedMetricSpec | None) -> None:
            self.spec, self.batched = spec, batched

        @skelarm.hookimpl
        def skelarm_metrics(self) -> list[MetricSpec]:
            return [self.spec]

        @skelarm.hookimpl
        def skelarm_batched_metrics(self) -> list[BatchedMetricSpec]:
            return [self.batched] if self.batched is not None else []

    batch = BatchedMetricSpec("effort", lambda b, t: {}, metrics={"peak_tau": "N·m"})
    assert build_registry(Plugin(old, None)).declared_metrics("effort") is None
    assert build_registry(Plugin(declared, None)).declared_metrics("effort") == {"peak_tau": "N·m"}
    # The batched record's declaration serves a per-run record without one.
    assert build_registry(Plugin(old, batch)).declared_metrics("effort") == {"peak_tau": "N·m"}
    assert build_registry(Plugin(old, batch)).declared_metrics("other") is None


def test_a_metric_sets_per_run_and_batched_declarations_must_agree() -> None:
    from skelarm import BatchedMetricSpec, MetricSpec
    from skelarm.plugins import MetricDeclarationError

    def compute(log: Any, task: Any) -> dict[str, float]:
        return {"peak_tau": 1.0, "mean_tau": 0.5}

    def batched(batch: Any, tasks: Any) -> dict[str, list[float]]:
        return {"peak_tau": [1.0], "mean_tau": [0.5]}

    declared = {"peak_tau": "N·m", "mean_tau": "N·m"}
    per_run = MetricSpec("effort", compute, metrics=declared)
    other_names = BatchedMetricSpec("effort", batched, metrics={"peak_tau": "N·m", "rms": "N·m"})
    other_units = BatchedMetricSpec("effort", batched, metrics={"peak_tau": "N·m", "mean_tau": "N"})
    good = _plugin("good", skelarm_metrics=[MetricSpec("speed", compute, metrics=declared)])
    # One plugin giving both records, declaring other names: reported and skipped, and
    # the other plugins load.
    both = _plugin("both", skelarm_metrics=[per_run], skelarm_batched_metrics=[other_names])
    registry = Registry.from_plugins(both, good, strict=False)
    (broken,) = registry.errors
    assert broken.name == "both" and broken.error is not None
    assert broken.error == (
        "skelarm.plugins.MetricDeclarationError: metric set 'effort': its MetricSpec.metrics "
        "and its BatchedMetricSpec.metrics declare different metrics (only per run: "
        "mean_tau; only batched: rms), both in both"
    )
    assert "effort" not in registry.metrics and "effort" not in registry.batched_metrics
    assert registry.declared_metrics("speed") == declared
    # Other units, the batched record in a plugin loaded after the per-run one's: the
    # later plugin is the broken one.
    late = _plugin("late", skelarm_batched_metrics=[other_units])
    registry = Registry.from_plugins(
        _plugin("first", skelarm_metrics=[per_run]), late, strict=False
    )
    (broken,) = registry.errors
    assert broken.name == "late" and broken.error is not None
    assert broken.error.endswith(
        "(other units: mean_tau ('N·m' per run, 'N' batched)); the per-run record is first's"
    )
    assert registry.metrics["effort"] is per_run and "effort" not in registry.batched_metrics
    # The other way round: the per-run record is the later plugin's.
    registry = Registry.from_plugins(
        _plugin("batch", skelarm_batched_metrics=[other_units]),
        _plugin("runs", skelarm_metrics=[per_run]),
        strict=False,
    )
    assert [info.name for info in registry.errors] == ["runs"]
    assert str(registry.errors[0].error).endswith("the batched record is batch's")
    # Strict: raised.
    with pytest.raises(MetricDeclarationError, match="metric set 'effort'"):
        Registry.from_plugins(both, strict=True)
    # Equal declarations (in any order), or one side undeclared, are fine.
    for record in (
        BatchedMetricSpec("effort", batched, metrics={"mean_tau": "N·m", "peak_tau": "N·m"}),
        BatchedMetricSpec("effort", batched),
    ):
        fine = _plugin("fine", skelarm_metrics=[per_run], skelarm_batched_metrics=[record])
        assert Registry.from_plugins(fine, strict=True).batched_metric("effort") is record
