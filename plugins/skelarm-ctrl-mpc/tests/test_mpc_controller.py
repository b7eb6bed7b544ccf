"""`JointSpaceMPC` in the loop: shapes, warm start, regulation, bounds, channels, configs."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import skelarm_ctrl_mpc.law as mpc_law
import skelarm_ctrl_mpc.plugin
import skelarm_ctrl_mpc.solver as mpc_solver
import skelarm_tasks_reaching.plugin
from skelarm import (
    ArmModel,
    ConfigError,
    Registry,
    SampledJointReference,
    Simulation,
    Skeleton,
    StateLog,
    compare_logs,
    rerun_log,
    run_scenario,
    scenario_from_config,
    simulate_controlled,
)
from skelarm.config import load_toml
from skelarm.dynamics import semi_implicit_euler_step
from skelarm.specs import ReferenceBuilder
from skelarm.task import Task
from skelarm_ctrl_mpc import VOLATILE_CHANNELS, JointSpaceMPC, build_mpc, shift_warm_start

ROOT = Path(__file__).resolve().parents[3]
DT = 0.01
Q0 = np.deg2rad([34.4, 57.3])
TARGET = np.array([0.55, 1.21])


def _arm(limits: Any = None) -> ArmModel:
    return ArmModel.from_links(
        [1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0.0], [0.4, 0.0]], limits=limits
    )


def _hold(q_goal: np.ndarray) -> ReferenceBuilder:
    """A reference builder that asks for a fixed pose from t = 0 (a step to regulate)."""

    def builder(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
        zero = np.zeros((1, skeleton.num_joints))
        return SampledJointReference(np.zeros(1), np.asarray(q_goal)[None], zero, zero)

    return builder


def _task(q_goal: Any = (0.9, 0.6), **kw: Any) -> Task:
    return Task(
        type="reaching",
        target=TARGET,
        duration=2.0,
        reference_builder=_hold(np.array(q_goal)),
        **kw,
    )


def _build(params: dict[str, Any], skeleton: Skeleton, task: Task | None = None) -> JointSpaceMPC:
    return build_mpc({"dt": DT, **params}, skeleton, task or _task())


def _run(
    params: dict[str, Any],
    *,
    q0: Any = Q0,
    task: Task | None = None,
    duration: float = 2.0,
    **sim: Any,
) -> tuple[StateLog, JointSpaceMPC]:
    skeleton = Skeleton(_arm(sim.pop("limits", None)), q0)
    controller = _build(params, skeleton, task)
    return simulate_controlled(skeleton, controller, duration=duration, dt=DT, **sim), controller


def test_control_returns_one_torque_per_joint_and_update_shifts_the_solution() -> None:
    skeleton = Skeleton(_arm(), Q0)
    mpc = _build({"horizon": 8}, skeleton)
    mpc.reset(skeleton)
    mpc.update(0.0, skeleton, DT)
    tau = mpc.control(0.0, skeleton)
    solution = mpc.solution
    assert tau.shape == (2,) and solution is not None and solution.shape == (8, 2)
    np.testing.assert_array_equal(tau, solution[0])
    mpc.update(DT, skeleton, DT)
    np.testing.assert_array_equal(mpc.warm_start, shift_warm_start(solution))
    np.testing.assert_array_equal(mpc.warm_start[:-1], solution[1:])


def _minimum_jerk(q_goal: Any, duration: float = 2.0) -> ReferenceBuilder:
    """A reference builder: minimum-jerk joint motion from the start pose to ``q_goal``."""

    def builder(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
        t = np.arange(round(duration / dt) + 1) * dt
        u = t / duration
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
        dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
        span = np.asarray(q_goal) - skeleton.q
        return SampledJointReference(
            t, skeleton.q + s[:, None] * span, ds[:, None] * span, dds[:, None] * span
        )

    return builder


def test_shifted_warm_start_is_nearly_optimal_on_a_moving_reference() -> None:
    skeleton = Skeleton(_arm(), Q0)
    builder = _minimum_jerk([0.9, 0.6])
    reference = builder(_task(), skeleton, DT)
    task = Task(type="reaching", target=TARGET, duration=2.0, reference_builder=builder)
    N = 20
    mpc = _build({"horizon": N, "max_iter": 50}, skeleton, task)
    log = simulate_controlled(skeleton, mpc, duration=1.0, dt=DT)
    # The plant's next step under the torque just chosen, and the controller's shift.
    q, dq = semi_implicit_euler_step(mpc.model, log["q"][-1], log["dq"][-1], log["tau"][-1], DT)
    mpc.update(1.0 + DT, Skeleton(_arm(), q, dq), DT)
    samples = [reference.sample((100 + 1 + k) * DT) for k in range(N + 1)]
    kw = dict(q_ref=np.array([s[0] for s in samples]), dq_ref=np.array([s[1] for s in samples]),
              tau_prev=mpc.previous_torque)  # fmt: skip
    best = mpc.problem.solve(q, dq, mpc.warm_start, **kw)
    assert best.converged
    warm_gap = mpc.problem.cost(q, dq, mpc.warm_start, **kw) - best.cost
    cold_gap = mpc.problem.cost(q, dq, np.zeros((N, 2)), **kw) - best.cost
    assert 0 <= warm_gap < 1e-2 * cold_gap


def test_regulates_to_a_constant_joint_reference() -> None:
    log, _ = _run({"horizon": 20}, duration=3.0)
    np.testing.assert_allclose(log["q"][-1], [0.9, 0.6], atol=2e-3)
    assert np.abs(log["dq"][-1]).max() < 1e-2


def test_feedforward_tau_reference_removes_the_gravity_sag() -> None:
    sim = {"gravity": (0.0, -9.81), "friction": 0.5}
    model = {"gravity": [0.0, -9.81], "friction": 0.5, "horizon": 20}

    def final_error(params: dict[str, Any]) -> float:
        log, _ = _run(params, duration=5.0, **sim)
        return float(np.abs(log["q"][-1] - [0.9, 0.6]).max())

    assert final_error({**model, "tau_reference": "feedforward"}) < 5e-4
    assert final_error(model) > 2e-3  # the textbook ‖τ‖² trades position for torque
    # Without the scenario's gravity in the prediction, the feed-forward cannot help.
    assert final_error({"horizon": 20, "tau_reference": "feedforward"}) > 1e-2


def test_torque_bound_is_never_exceeded() -> None:
    tau_max = [4.0, 1.5]
    log, _ = _run({"tau_max": tau_max, "horizon": 10}, q0=[0.0, 0.0])
    tau = log["tau"]
    assert np.all(np.abs(tau) <= tau_max)
    assert np.any(np.abs(tau[:, 1]) == 1.5), "the bound should be active in this reach"


def test_limit_weight_keeps_the_prediction_inside_the_joint_limits() -> None:
    # The reference asks joint 2 for 1.5 rad but its limit is 1.0 rad; the plant has no
    # hard stops, so only the MPC's limit penalty can keep the joint in range.
    limits = [[-np.pi, np.pi], [-1.0, 1.0]]
    task = _task(q_goal=(0.9, 1.5))
    start = (0.6, 0.5)
    free, _ = _run({}, q0=start, task=task, limits=limits, enforce_limits=False)
    guarded, _ = _run(
        {"limit_weight": 1e4}, q0=start, task=task, limits=limits, enforce_limits=False
    )
    assert free["q"][:, 1].max() > 1.3
    assert guarded["q"][:, 1].max() < 1.002


def test_dtau_weight_smooths_the_torque() -> None:
    plain, _ = _run({"horizon": 10})
    smooth, _ = _run({"horizon": 10, "dtau_weight": 1.0})
    variation = lambda log: np.abs(np.diff(log["tau"], axis=0)).sum()  # noqa: E731
    assert variation(smooth) < 0.5 * variation(plain)


def test_logs_its_channels_every_frame() -> None:
    log, controller = _run({})
    frames = len(log)
    for name, shape in [("q_ref", (frames, 2)), ("error", (frames, 2)), ("solve_time", (frames,)),
                        ("iterations", (frames,)), ("cost", (frames,)), ("converged", (frames,))]:  # fmt: skip
        assert log[name].shape == shape, name
    assert set(controller.channel_info()) <= set(log.channels)
    assert np.all(log["solve_time"] > 0) and np.all(log["converged"] == 1.0)
    np.testing.assert_array_equal(log["error"], log["q_ref"] - log["q"])
    assert log.info("solve_time").unit == "s"


def test_rerun_is_identical_except_the_wall_clock_channel() -> None:
    first, _ = _run({"tau_max": 3.0, "dtau_weight": 0.1})
    second, _ = _run({"tau_max": 3.0, "dtau_weight": 0.1})
    assert compare_logs(first, second, skip=("solve_time",)) == []


def test_tip_target_reaches_without_a_joint_reference() -> None:
    task = Task(
        type="reaching", target=TARGET, tolerance=0.02, duration=2.0
    )  # no reference builder
    log, controller = _run(
        {"cost": "tip_target", "horizon": 20, "q_weight": 100.0, "dq_weight": 0.1, "tau_max": 5.0},
        task=task,
    )
    assert np.linalg.norm(log["tip"][-1] - TARGET) < 2e-3
    assert "q_ref" not in log.channels
    np.testing.assert_allclose(log["tip_error"], TARGET - log["tip"], atol=1e-15)
    assert controller.channel_info()["tip_ref"].unit == "m"


def test_tip_target_follows_a_moved_target() -> None:
    task = Task(type="reaching", target=TARGET, duration=2.0)
    skeleton = Skeleton(_arm(), Q0)
    mpc = _build(
        {"cost": "tip_target", "horizon": 20, "q_weight": 100.0, "dq_weight": 0.1}, skeleton, task
    )
    moved = np.array([0.2, 1.4])
    mpc.set_target(moved)
    log = simulate_controlled(skeleton, mpc, duration=2.0, dt=DT)
    assert np.linalg.norm(log["tip"][-1] - moved) < 2e-3


def test_weights_up_to_the_bound_solve_the_same_problem() -> None:
    # Scaling every weight alike leaves the optimum unchanged: near MAX_WEIGHT the solver
    # still converges on every step to the torques of the default weights (1e308 did not).
    weights = {"q_weight": 10.0, "dq_weight": 1.0, "tau_weight": 0.001, "terminal_weight": 50.0}
    plain, _ = _run(weights, duration=0.3)
    scaled, _ = _run({k: v * 1e98 for k, v in weights.items()}, duration=0.3)
    assert np.all(scaled["converged"] == 1)
    np.testing.assert_allclose(scaled["tau"], plain["tau"], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("params", "path", "message"),
    [
        ({"horizon": 0}, "[controller].horizon", "must be >= 1"),
        ({"horizon": 2.5}, "[controller].horizon", "must be an integer"),
        ({"max_iter": 0}, "[controller].max_iter", "must be >= 1"),
        ({"q_weight": -1.0}, "[controller].q_weight", "must be >= 0"),
        ({"dq_weight": [1.0, 2.0, 3.0]}, "[controller].dq_weight", "one per joint"),
        ({"tau_max": 0.0}, "[controller].tau_max", "must be > 0"),
        ({"tau_max": -1}, "[controller].tau_max", "must be > 0, got -1.0"),
        ({"tau_max": [1.0, -2.0]}, "[controller].tau_max", "must be > 0, got [1.0, -2.0]"),
        ({"q_weight": 1e308}, "[controller].q_weight", "must be <= 1e+100, got 1e+308"),
        ({"dtau_weight": [0.1, 1e200]}, "[controller].dtau_weight", "must be <= 1e+100"),
        ({"tau_max": "big"}, "[controller].tau_max", "must be a number"),
        ({"cost": "energy"}, "[controller].cost", "must be one of"),
        ({"tau_reference": "gravity"}, "[controller].tau_reference", "must be one of"),
        ({"solver": "dense"}, "[controller].solver", "must be one of 'condensed', 'riccati'"),
        ({"solver": 1}, "[controller].solver", "must be a string"),
        ({"cost": "tip_target", "q_weight": [1.0, 2.0]}, "[controller].q_weight", "one number"),
        ({"horizont": 5}, "[controller]", "unknown key 'horizont'"),
    ],
)
def test_bad_keys_are_config_errors_at_their_path(
    params: dict[str, Any], path: str, message: str
) -> None:
    with pytest.raises(ConfigError) as info:
        _build(params, Skeleton(_arm(), Q0))
    assert path in str(info.value) and message in str(info.value)


# --------------------------------------------------------------------------------------
# End to end with the reaching task type
# --------------------------------------------------------------------------------------
REGISTRY = Registry.from_plugins(skelarm_tasks_reaching.plugin, skelarm_ctrl_mpc.plugin)


def _reach_config(controller: dict[str, Any]) -> dict[str, Any]:
    config = copy.deepcopy(load_toml(ROOT / "examples" / "reach.toml"))
    config["controller"] = controller
    config["simulator"]["dt"] = DT
    return config


@pytest.mark.parametrize("example", ["mpc.toml", "mpc_tip_target.toml"])
def test_example_controllers_reach_the_seed_target(example: str) -> None:
    table = load_toml(ROOT / "examples" / "controllers" / example)["controller"]
    scenario = scenario_from_config(_reach_config(table), registry=REGISTRY)
    log = run_scenario(scenario)
    assert np.linalg.norm(log["tip"][-1] - TARGET) < 0.02  # the seed target's tolerance
    assert np.all(log["converged"] == 1.0)


def test_rerun_of_a_scenario_log_reproduces_it_apart_from_solve_time() -> None:
    config = _reach_config({"type": "mpc", "tau_max": 2.0, "dtau_weight": 0.1})
    config["simulator"]["gravity"] = [0.0, -9.81]
    log = run_scenario(scenario_from_config(config, registry=REGISTRY))
    again = rerun_log(log, registry=REGISTRY)
    assert compare_logs(log, again, skip=VOLATILE_CHANNELS) == []
    assert REGISTRY.controller("mpc").volatile_channels == VOLATILE_CHANNELS == ("solve_time",)


def test_scenario_gravity_reaches_the_prediction() -> None:
    config = _reach_config({"type": "mpc", "horizon": 20, "tau_reference": "feedforward"})
    config["simulator"]["gravity"] = [0.0, -9.81]
    log = run_scenario(scenario_from_config(config, registry=REGISTRY))
    assert np.linalg.norm(log["tip"][-1] - TARGET) < 2e-3


def test_defaults_track_the_reaching_reference() -> None:
    log = run_scenario(scenario_from_config(_reach_config({"type": "mpc"}), registry=REGISTRY))
    assert np.abs(log["error"]).max() < 5e-3
    assert np.linalg.norm(log["tip"][-1] - TARGET) < 2e-3


def test_joint_reference_mpc_retargets_through_the_task() -> None:
    scenario = scenario_from_config(_reach_config({"type": "mpc"}), registry=REGISTRY)
    mpc = scenario.build_controller()
    assert isinstance(mpc, JointSpaceMPC)
    sim = Simulation(scenario.skeleton, mpc, dt=DT)
    for _ in range(50):
        sim.step()
    moved = np.array([0.3, 1.3])
    mpc.set_target(moved)
    for _ in range(250):
        sim.step()
    assert np.linalg.norm(sim.skeleton.tip - moved) < 2e-3
    sim.reset()  # back to t = 0: the new target's reach starts over from the initial pose
    for _ in range(250):
        sim.step()
    assert np.linalg.norm(sim.skeleton.tip - moved) < 2e-3


def test_off_grid_times_interpolate_the_reference_table_linearly() -> None:
    skeleton = Skeleton(_arm(), Q0)
    builder = _minimum_jerk([0.9, 0.6])
    task = Task(type="reaching", target=TARGET, duration=2.0, reference_builder=builder)
    mpc = _build({"horizon": 4}, skeleton, task)
    reference = builder(task, skeleton, DT)
    rows = np.array([reference.sample(k * DT)[0] for k in range(9)])
    mpc.control(3.25 * DT, skeleton)  # a quarter step past the grid point k = 3
    q_ref, _, _ = mpc.horizon_reference
    expected = 0.75 * rows[3:8] + 0.25 * rows[4:9]
    np.testing.assert_allclose(q_ref, expected, rtol=0, atol=1e-15)
    mpc.control(3 * DT, skeleton)  # on the grid: the table's rows themselves
    np.testing.assert_array_equal(mpc.horizon_reference[0], rows[3:8])


class _SwappedSolver(JointSpaceMPC):
    """A subclass that swaps the solver (here: the same one, called through Python)."""

    def solve_horizon(self, q: np.ndarray, dq: np.ndarray) -> Any:
        return super().solve_horizon(q, dq)


def test_a_swapped_solver_runs_the_python_loop_around_the_same_law() -> None:
    skeleton = Skeleton(_arm(), Q0)
    params = {"horizon": 8, "tau_max": 3.0, "dtau_weight": 0.1}
    plain = simulate_controlled(
        skeleton, _build(params, skeleton), duration=1.0, dt=DT, loop="compiled"
    )
    swapped_mpc = build_mpc(
        {"dt": DT, **params}, skeleton, _task(), controller_class=_SwappedSolver
    )
    assert swapped_mpc.compiled_law() is None
    swapped = simulate_controlled(skeleton, swapped_mpc, duration=1.0, dt=DT)
    assert plain.extra["run"]["loop"] == "compiled" and swapped.extra["run"]["loop"] == "python"
    assert compare_logs(plain, swapped, skip=VOLATILE_CHANNELS) == []
    assert np.all(swapped["solve_time"] > 0)


@pytest.mark.parametrize("solver", ["riccati", "condensed"])
def test_the_solver_is_chosen_in_python_so_a_run_compiles_only_its_own(solver: str) -> None:
    # The compiled loop gets the law of the configured solver, which calls that solver
    # alone (solve_mpc, which reads the solver at run time, would compile both).
    mpc = _build({"solver": solver}, Skeleton(_arm(), Q0))
    law = mpc.compiled_law()
    assert law is not None
    expected = mpc_law.mpc_law if solver == "riccati" else mpc_law.mpc_law_condensed
    assert law.law is expected is mpc_law.law_function(solver)
    assert mpc_solver.solver_function(solver) is getattr(mpc_solver, f"solve_mpc_{solver}")
    names = law.law.py_func.__code__.co_names
    assert f"solve_mpc_{solver}" in names
    assert "solve_mpc" not in names
    other = "condensed" if solver == "riccati" else "riccati"
    assert f"solve_mpc_{other}" not in names


@pytest.mark.parametrize("cost", ["joint_reference", "tip_target"])
def test_the_solver_arguments_are_the_views_of_the_laws_arrays(cost: str) -> None:
    # The per-step functions index the flat arrays at `_params_layout`/`_work_layout`
    # offsets; the views (set-up code, the controller's properties) carve the same
    # regions: the solver's 20 arguments are those views, on the same memory.
    mpc = _build({"cost": cost, "horizon": 4}, Skeleton(_arm(), Q0))
    law = mpc.compiled_law()
    assert law is not None
    arguments = mpc_law._solver_arguments(law.params, law.state, law.work)
    P, weights, lo, hi, gravity, friction, settings, target = mpc_law.params_views(law.params)
    _, tau_prev, _ = mpc_law.state_views(law.params, law.state)
    q0, dq0, Qr, DQr, Tr, U, Q, DQ, _, _, _, _, swork, siwork = mpc_law.work_views(
        law.params, law.work
    )
    expected = (P, weights, lo, hi, gravity, friction, settings, q0, dq0, Qr, DQr, Tr, target,
                tau_prev, U, Q, DQ, swork, siwork)  # fmt: skip
    views = arguments[:1] + arguments[2:]
    assert arguments[1] == law.params[4]  # the base length
    for view, region in zip(views, expected, strict=True):
        assert view.shape == region.shape and view.dtype == region.dtype
        assert view.__array_interface__["data"][0] == region.__array_interface__["data"][0]
    # The law writes through its offsets what the views then read.
    tau = mpc.control(0.0, Skeleton(_arm(), Q0, [0.1, -0.2]))
    np.testing.assert_array_equal(q0, Q0)
    np.testing.assert_array_equal(dq0, [0.1, -0.2])
    np.testing.assert_array_equal(tau, U[0])
    if cost == "joint_reference":
        rows = np.minimum(np.arange(Qr.shape[0]), law.reference.shape[0] - 1)
        np.testing.assert_array_equal(Qr, law.reference[rows, :2])
        np.testing.assert_array_equal(DQr, law.reference[rows, 2:4])
