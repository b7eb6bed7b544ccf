"""The compiled whole-run loop (`skelarm.compiled`) against the Python loop, through a
third-party controller that offers a compiled law (``skelarm_compiled_plugin.py``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from skelarm import (
    Controller,
    ControllerError,
    SimulationError,
    compare_logs,
    rerun_log,
    run_scenario,
    scenario_from_config,
    simulate_controlled,
)
from skelarm.compiled import (
    sample_joint_reference,
    sample_joint_reference_from,
    sample_joint_reference_into,
    tip_jacobian,
)
from skelarm.control import SampledJointReference
from skelarm.kinematics import forward_kinematics
from skelarm.model import ArmModel, Skeleton
from skelarm.testing import RegistryFactory

PLUGIN_PATH = Path(__file__).with_name("skelarm_compiled_plugin.py")


def _load_plugin() -> ModuleType:
    name = "skelarm_compiled_plugin"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, PLUGIN_PATH)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.fixture
def registry(skelarm_registry: RegistryFactory, testplugin: ModuleType) -> Any:
    return skelarm_registry(testplugin, _load_plugin())


def _config(make_config: Any, **controller: Any) -> dict[str, Any]:
    config = make_config()
    config["controller"] = {"type": "spring_compiled", **controller}
    return config


def _both(config: dict[str, Any], registry: Any, **kwargs: Any) -> tuple[Any, Any]:
    compiled = run_scenario(
        scenario_from_config(config, registry=registry), loop="compiled", **kwargs
    )
    python = run_scenario(
        scenario_from_config(config, registry=registry), python_loop=True, **kwargs
    )
    return compiled, python


def test_a_third_party_compiled_law_runs_compiled_and_matches_the_python_loop(
    registry: Any, make_config: Any
) -> None:
    compiled, python = _both(_config(make_config), registry)
    assert compiled.extra["run"]["loop"] == "compiled"
    assert python.extra["run"]["loop"] == "python"
    assert compare_logs(compiled, python) == []
    assert len(compiled) == 101
    # The update ran once per frame before the law; the scalar channel is a scalar.
    np.testing.assert_array_equal(compiled["steps"], np.arange(1, 102))
    assert compiled.info("goal").columns == ("q1", "q2")
    assert compiled.channels == python.channels


def test_each_path_reruns_bit_identically(registry: Any, make_config: Any) -> None:
    config = _config(make_config)
    scenario = scenario_from_config(config, registry=registry)
    first, second = run_scenario(scenario), run_scenario(scenario)
    assert compare_logs(first, second) == []
    assert compare_logs(rerun_log(first, registry=registry), first) == []


@pytest.mark.parametrize(
    ("keys", "quantity", "step", "frames"),
    [({"nan_at": 0.1}, "tau", 50, 50), ({"blow_up_at": 0.1}, "state", 50, 51)],
)
def test_divergence_raises_like_the_python_loop(
    registry: Any, make_config: Any, keys: dict[str, float], quantity: str, step: int, frames: int
) -> None:
    errors = []
    for loop in ("compiled", "interpreted", "python"):
        scenario = scenario_from_config(_config(make_config, **keys), registry=registry)
        with pytest.raises(SimulationError) as caught:
            run_scenario(scenario, loop=loop, enforce_limits=False)
        errors.append(caught.value)
    compiled, interpreted, python = errors
    assert str(compiled) == str(interpreted) == str(python)
    assert f"(step {step})" in str(compiled)
    assert (compiled.quantity, compiled.step, compiled.time) == (quantity, step, python.time)
    assert (interpreted.quantity, interpreted.step) == (quantity, step)
    assert len(compiled.log) == len(interpreted.log) == len(python.log) == frames
    assert compare_logs(compiled.log, python.log) == []
    assert compare_logs(interpreted.log, python.log) == []


def test_an_external_tip_force_acts_and_is_logged_on_the_compiled_path(
    registry: Any, make_config: Any
) -> None:
    config = _config(make_config)
    steps = 100
    push = np.zeros((steps + 1, 2))
    push[20:60] = [3.0, -2.0]
    push[steps] = [1.0, 1.0]  # the final frame's row is logged, never integrated
    compiled, python = _both(config, registry, external_force=push)
    assert compiled.extra["run"]["loop"] == "compiled"
    assert compare_logs(compiled, python) == []
    np.testing.assert_array_equal(compiled["f_ext"], push)
    unpushed = run_scenario(scenario_from_config(config, registry=registry))
    assert not np.array_equal(unpushed["q"], compiled["q"])
    # rerun_log replays the recorded pushes (through the compiled loop).
    assert compare_logs(rerun_log(compiled, registry=registry), compiled) == []


def test_progress_is_reported_and_does_not_change_the_run(registry: Any, make_config: Any) -> None:
    config = _config(make_config)
    calls: list[tuple[int, int]] = []
    with_progress = run_scenario(
        scenario_from_config(config, registry=registry), progress=lambda d, t: calls.append((d, t))
    )
    plain = run_scenario(scenario_from_config(config, registry=registry))
    assert compare_logs(with_progress, plain) == []
    assert calls[-1] == (100, 100)
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)


def test_a_controller_without_a_compiled_law_runs_the_python_loop(
    plugin_registry: Any, make_config: Any
) -> None:
    log = run_scenario(scenario_from_config(make_config(), registry=plugin_registry))
    assert log.extra["run"]["loop"] == "python"


def test_a_compiled_law_returning_none_falls_back_to_the_python_loop() -> None:
    class Declines(Controller):
        resets = 0

        def reset(self, skeleton: Skeleton) -> None:
            self.resets += 1

        def compiled_law(self) -> None:
            return None

        def control(self, t: float, skeleton: Skeleton) -> np.ndarray:
            return np.zeros(skeleton.num_joints)

    arm = Skeleton(ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05]))
    controller = Declines()
    log = simulate_controlled(arm, controller, duration=0.01, dt=0.002)
    assert log.extra["run"]["loop"] == "python"
    assert len(log) == 6


def test_sample_joint_reference_is_the_python_sampler_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.001, 0.01, 40))
    values = [rng.normal(size=(40, 3)) for _ in range(3)]
    reference = SampledJointReference(times, *values)
    table = np.ascontiguousarray(np.column_stack([times, *values]))
    probes = np.concatenate([times, rng.uniform(times[0] - 0.05, times[-1] + 0.05, 200)])
    out = [np.empty(3) for _ in range(3)]
    for t in probes:
        sample_joint_reference(table, float(t), *out)
        for got, expected in zip(out, reference.sample(float(t)), strict=True):
            np.testing.assert_array_equal(got, expected)


def test_the_cursor_sampler_is_the_sampler_for_any_cursor() -> None:
    # A run moving forward (the cursor then walks), jumps back and forth (it searches),
    # sample times, times between and outside the table, and cursors of any value.
    rng = np.random.default_rng(4)
    times = np.cumsum(rng.uniform(0.001, 0.01, 40))
    table = np.ascontiguousarray(np.column_stack([times, rng.normal(size=(40, 6))]))
    forward = np.sort(rng.uniform(times[0] - 0.02, times[-1] + 0.02, 300))
    probes = np.concatenate([times, forward, rng.permutation(forward), times[::-1]])
    cursor = np.zeros(1)
    got, expected = [np.empty(2) for _ in range(3)], [np.empty(2) for _ in range(3)]
    for t in probes:
        sample_joint_reference(table, float(t), *expected)
        sample_joint_reference_from(table, float(t), cursor, *got)
        for a, b in zip(got, expected, strict=True):
            np.testing.assert_array_equal(a, b)
    for hint in (-3.0, 0.0, 0.5, 7.0, 39.0, 40.0, 1e9, np.nan, np.inf):
        for t in (times[0], times[5] + 1e-4, times[-1], times[-1] + 1.0, times[0] - 1.0):
            cursor[0] = hint
            sample_joint_reference(table, float(t), *expected)
            sample_joint_reference_from(table, float(t), cursor, *got)
            for a, b in zip(got, expected, strict=True):
                np.testing.assert_array_equal(a, b)


def test_the_flat_sampler_is_the_cursor_sampler_in_one_array() -> None:
    # q_r, q̇_r, q̈_r at out[at:at + 3n], the cursor at out[at + 3n], nothing else touched.
    rng = np.random.default_rng(6)
    times = np.cumsum(rng.uniform(0.001, 0.01, 40))
    table = np.ascontiguousarray(np.column_stack([times, rng.normal(size=(40, 6))]))
    forward = np.sort(rng.uniform(times[0] - 0.02, times[-1] + 0.02, 300))
    probes = np.concatenate([times, forward, rng.permutation(forward), times[::-1]])
    cursor = np.zeros(1)
    expected = [np.empty(2) for _ in range(3)]
    at = 3
    out = np.full(at + 7 + 2, -5.0)
    for t in probes:
        sample_joint_reference_from(table, float(t), cursor, *expected)
        sample_joint_reference_into(table, float(t), out, at)
        np.testing.assert_array_equal(out[at : at + 6], np.concatenate(expected))
        assert out[at + 6] == cursor[0]
        assert set(out[:at]) == set(out[at + 7 :]) == {-5.0}


def test_tip_jacobian_matches_forward_kinematics() -> None:
    model = ArmModel.from_links(
        [1.0, 0.8, 0.5], [1.0, 0.8, 0.3], [0.1, 0.05, 0.02], base_length=0.2
    )
    rng = np.random.default_rng(5)
    for q in rng.uniform(-2.0, 2.0, (50, 3)):
        tip, jac = np.empty(2), np.empty((2, 3))
        tip_jacobian(model.packed, model.base_length, q, tip, jac)
        kin = forward_kinematics(model, q)
        np.testing.assert_array_equal(tip, kin.tip)
        np.testing.assert_allclose(jac, kin.jacobian, atol=1e-15)


@pytest.mark.parametrize("integrator", ["semi_implicit_euler", "rk4"])
@pytest.mark.parametrize("limits", ["clamp", "constraint"])
def test_both_plant_options_run_bit_identically_on_both_paths(
    registry: Any, make_config: Any, integrator: str, limits: str
) -> None:
    # A goal far past the stops: the arm runs into them and is held there.
    config = _config(make_config, offset=4.0, k=50.0)
    compiled, python = _both(config, registry, integrator=integrator, limits=limits)
    assert compiled.extra["run"]["loop"] == "compiled"
    assert compare_logs(compiled, python) == []
    model = scenario_from_config(config, registry=registry).skeleton.model
    assert np.any(
        np.isclose(compiled["q"], model.limits[:, 1])
        | np.isclose(compiled["q"], model.limits[:, 0])
    )


def test_the_documented_example_runs_compiled(tmp_path: Path) -> None:
    text = (Path(__file__).parents[3] / "docs" / "plugins.md").read_text(encoding="utf-8")
    section = text.split("## Compiled laws")[1]
    example = section.split("```python\n")[1].split("```")[0]
    (tmp_path / "hold_plugin.py").write_text(example, encoding="utf-8")
    spec = importlib.util.spec_from_file_location("hold_plugin", tmp_path / "hold_plugin.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    arm = Skeleton(ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05]), q=[0.3, 0.4])
    compiled = simulate_controlled(arm, module.Hold(), duration=0.1, loop="compiled")
    python = simulate_controlled(arm, module.Hold(), duration=0.1, python_loop=True)
    assert compiled.extra["run"]["loop"] == "compiled"
    assert compare_logs(compiled, python) == []
    np.testing.assert_array_equal(compiled["steps"], np.arange(1, 52))


@pytest.mark.parametrize("key", ["raise_at", "update_raise_at"])
def test_a_raising_law_stops_the_compiled_run_like_the_python_loop(
    registry: Any, make_config: Any, key: str, capfd: pytest.CaptureFixture[str]
) -> None:
    # numba cannot propagate an exception out of a first-class function: unhandled, the
    # compiled loop printed "Exception ignored" every step and finished a wrong run.
    errors = []
    for loop in ("compiled", "interpreted", "python"):
        scenario = scenario_from_config(_config(make_config, **{key: 0.1}), registry=registry)
        with pytest.raises(ControllerError) as caught:
            run_scenario(scenario, loop=loop)
        errors.append(caught.value)
    compiled, interpreted, python = errors
    assert str(compiled) == str(interpreted) == str(python)
    assert interpreted.plugin == python.plugin
    assert (interpreted.step, len(interpreted.log)) == (50, 50)
    assert type(interpreted.__cause__) is type(python.__cause__)
    assert compare_logs(interpreted.log, python.log) == []
    assert "(step 50) computing the torque" in str(compiled)
    assert compiled.plugin == python.plugin == "SpringCompiled (skelarm_compiled_plugin)"
    assert (compiled.step, compiled.time) == (python.step, python.time) == (50, 50 * 0.002)
    assert type(compiled.__cause__) is type(python.__cause__)
    assert len(compiled.log) == len(python.log) == 50
    assert compare_logs(compiled.log, python.log) == []
    assert "Exception ignored" not in capfd.readouterr().err


@pytest.mark.parametrize("integrator", ["semi_implicit_euler", "rk4"])
@pytest.mark.parametrize("limits", ["clamp", "constraint"])
def test_both_plant_options_run_bit_identically_interpreted(
    registry: Any, make_config: Any, integrator: str, limits: str
) -> None:
    config = _config(make_config, offset=4.0, k=50.0)
    logs = [
        run_scenario(
            scenario_from_config(config, registry=registry),
            loop=loop,
            integrator=integrator,
            limits=limits,
        )
        for loop in ("compiled", "interpreted")
    ]
    assert [log.extra["run"]["loop"] for log in logs] == ["compiled", "interpreted"]
    assert compare_logs(*logs) == []


def test_a_loop_the_controller_cannot_run_is_a_clear_error(
    plugin_registry: Any, registry: Any, make_config: Any
) -> None:
    plain = scenario_from_config(make_config(), registry=plugin_registry)
    for loop in ("compiled", "interpreted"):
        with pytest.raises(ValueError, match=f"loop='{loop}' needs a controller with a compiled"):
            run_scenario(plain, loop=loop)
    scenario = scenario_from_config(_config(make_config), registry=registry)
    with pytest.raises(ValueError, match="loop must be one of 'auto', 'compiled'"):
        run_scenario(scenario, loop="jit")
    with pytest.raises(ValueError, match="python_loop=True contradicts loop='compiled'"):
        run_scenario(scenario, python_loop=True, loop="compiled")


@pytest.mark.parametrize("joints", [1, 2, 3])
def test_a_reference_table_holds_each_sample_as_one_row(joints: int) -> None:
    from skelarm.compiled import joint_reference_table
    from skelarm.control import SampledJointReference

    rng = np.random.default_rng(joints)
    times = np.cumsum(rng.random(7))
    value, rate, accel = (rng.standard_normal((7, joints)) for _ in range(3))
    # Also as read-only strided views of one array (kept as they are: a study's batch
    # of references shares its results so).
    shared = rng.standard_normal((7, 3, joints + 1))
    shared.flags.writeable = False
    views = (shared[:, 0, 1:], shared[:, 1, :joints], shared[::-1, 2, 1:][::-1])
    for arrays in ((value, rate, accel), views):
        table = joint_reference_table(SampledJointReference(times, *arrays))
        assert table is not None and table.flags.c_contiguous and table.dtype == np.float64
        assert np.array_equal(table, np.column_stack([times, *arrays]))


def test_a_read_only_reference_is_shared_until_the_law_is_called() -> None:
    from skelarm.compiled import CompiledLaw, no_update

    spring_law = _load_plugin().spring_law
    params = [1.0, 1.0, *[np.inf] * 4, 0.0, 0.0]  # k, d, no faults, the goal
    table = np.arange(12.0).reshape(4, 3)
    table.flags.writeable = False
    laws = [
        CompiledLaw(spring_law, no_update, params=params, state=[0.0], reference=table,
                    work=[0.0], num_joints=2)
        for _ in range(2)
    ]  # fmt: skip
    assert all(law.reference is table for law in laws)  # built without copying it
    model = ArmModel.from_links([1.0, 1.0], [1.0, 1.0], [0.1, 0.1])
    laws[0].control(0.0, model.packed, np.zeros(2), np.zeros(2))  # called
    laws[1].functions()  # handed to a compiled loop
    for law in laws:  # now its own writable copy, the same rows
        assert law.reference is not table and law.reference.flags.writeable
        assert np.array_equal(law.reference, table) and law.reference.flags.c_contiguous
    writable = np.arange(12.0).reshape(4, 3)
    law = CompiledLaw(spring_law, no_update, params=params, state=[0.0], reference=writable,
                      num_joints=2)  # fmt: skip
    assert law.reference is not writable  # the caller's writable array: copied at once
