"""The stage-wise (Riccati) solver against the condensed one, finite differences and the box."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import skelarm_ctrl_mpc.plugin
import skelarm_tasks_reaching.plugin
from skelarm import (
    ArmModel,
    Registry,
    compare_logs,
    kernels,
    rerun_log,
    run_scenario,
    scenario_from_config,
    tip_position,
)
from skelarm.config import load_toml
from skelarm_ctrl_mpc import (
    MPCProblem,
    shift_into,
    shift_warm_start,
    solve_mpc,
    solve_mpc_condensed,
    solve_mpc_riccati,
    workspace_size,
)

ROOT = Path(__file__).resolve().parents[3]
REGISTRY = Registry.from_plugins(skelarm_tasks_reaching.plugin, skelarm_ctrl_mpc.plugin)
GRAVITY = np.array([0.3, -9.81])


def _random_arm(rng: np.random.Generator, n: int) -> ArmModel:
    lengths = rng.uniform(0.2, 0.6, n)
    return ArmModel.from_links(
        lengths,
        rng.uniform(0.3, 1.5, n),
        rng.uniform(0.005, 0.05, n),
        com=np.column_stack([lengths * rng.uniform(0.3, 0.7, n), rng.uniform(-0.02, 0.02, n)]),
        limits=np.column_stack([rng.uniform(-2.0, -0.5, n), rng.uniform(0.5, 2.0, n)]),
        base_length=0.1,
    )


def _random_problem(
    seed: int, n: int, N: int, *, bounded: bool, cost: str
) -> tuple[ArmModel, dict[str, Any], dict[str, Any]]:
    """An arm, MPCProblem keywords and solve inputs (state, warm start, references)."""
    rng = np.random.default_rng(seed)
    arm = _random_arm(rng, n)
    tip = cost == "tip_target"
    problem = dict(
        horizon=N,
        dt=0.01,
        q_weight=rng.uniform(5.0, 50.0) if tip else rng.uniform(1.0, 20.0, n),
        dq_weight=rng.uniform(0.05, 1.0, n),
        tau_weight=rng.uniform(1e-3, 1e-2, n),
        terminal_weight=rng.uniform(10.0, 100.0) if tip else rng.uniform(10.0, 100.0, n),
        limit_weight=rng.uniform(10.0, 100.0, n),
        dtau_weight=rng.uniform(0.0, 0.1, n),
        tau_max=rng.uniform(0.5, 3.0, n) if bounded else None,
        cost=cost,
        gravity=GRAVITY,
        friction=rng.uniform(0.0, 0.3, n),
        max_iter=300,  # far targets from random guesses: up to ~120 iterations
    )
    q0 = rng.uniform(-0.6, 0.6, n)
    goal = q0 + rng.uniform(-0.8, 0.8, n)
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    inputs = dict(
        q=q0,
        dq=rng.normal(scale=0.5, size=n),
        warm_start=rng.normal(scale=1.0, size=(N, n)),
        q_ref=q0 + s * (goal - q0),
        dq_ref=np.tile((goal - q0) / (N * 0.01), (N + 1, 1)),
        target=tip_position(arm, goal),
        tau_prev=rng.normal(scale=0.5, size=n),
    )
    return arm, problem, inputs


def _solve(arm: ArmModel, problem: dict[str, Any], inputs: dict[str, Any], solver: str) -> Any:
    p = MPCProblem(arm, solver=solver, **problem)
    kw = dict(inputs)
    return p.solve(kw.pop("q"), kw.pop("dq"), kw.pop("warm_start"), **kw)


CASES = [
    # seed, joints, horizon, bounded, cost
    (0, 2, 5, False, "joint_reference"),
    (1, 2, 60, True, "joint_reference"),
    (2, 3, 23, True, "tip_target"),
    (3, 4, 40, False, "tip_target"),
    (4, 5, 12, True, "joint_reference"),
    (5, 6, 30, True, "tip_target"),
    (6, 8, 17, False, "joint_reference"),
    (7, 8, 45, True, "joint_reference"),
    (8, 8, 60, True, "tip_target"),
]


@pytest.mark.parametrize(("seed", "n", "N", "bounded", "cost"), CASES)
def test_riccati_reaches_the_condensed_optimum(
    seed: int, n: int, N: int, bounded: bool, cost: str
) -> None:
    arm, problem, inputs = _random_problem(seed, n, N, bounded=bounded, cost=cost)
    dense = _solve(arm, problem, inputs, "condensed")
    staged = _solve(arm, problem, inputs, "riccati")
    assert dense.converged and staged.converged
    assert staged.cost == pytest.approx(dense.cost, rel=1e-9)
    np.testing.assert_allclose(staged.q[-1], dense.q[-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(staged.dq[-1], dense.dq[-1], rtol=0, atol=1e-6)
    if bounded:
        tau_max = problem["tau_max"]
        assert np.all(np.abs(staged.tau) <= tau_max)
        assert np.any(np.abs(staged.tau) == tau_max), "the case should exercise the bound"


def _central(f: Any, x: np.ndarray, eps: float) -> np.ndarray:
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = eps
        cols.append(
            (np.asarray(f(x + e.reshape(x.shape))) - np.asarray(f(x - e.reshape(x.shape))))
            / (2 * eps)
        )
    return np.stack(cols, axis=-1)


def _residuals(arm: ArmModel, p: MPCProblem, inputs: dict[str, Any], U: np.ndarray) -> np.ndarray:
    """r(U) with J = ‖r‖², written out from the cost's definition (the GN oracle)."""
    w_q, w_dq, w_tau, w_f, w_lim, w_dtau = np.sqrt(p.weights)
    Q, DQ = p.rollout(inputs["q"], inputs["dq"], U)
    N = U.shape[0]
    lo, hi = arm.limits[:, 0], arm.limits[:, 1]
    r = []
    for k in range(N + 1):  # stage 0 is a constant of U, but part of J
        wk = w_f if k == N else w_q
        if p.cost_mode == "joint_reference":
            r.append(wk * (Q[k] - inputs["q_ref"][k]))
            if k < N:
                r.append(w_dq * (DQ[k] - inputs["dq_ref"][k]))
        else:
            r.append(wk[0] * (tip_position(arm, Q[k]) - inputs["target"]))
            if k < N:
                r.append(w_dq * DQ[k])
        r.append(w_lim * (np.minimum(Q[k] - lo, 0.0) + np.maximum(Q[k] - hi, 0.0)))
    previous = np.vstack([inputs["tau_prev"], U[:-1]])
    r.append((w_tau * U).ravel())
    r.append((w_dtau * (U - previous)).ravel())
    return np.concatenate([np.ravel(v) for v in r])


@pytest.mark.parametrize(("seed", "cost"), [(11, "joint_reference"), (12, "tip_target")])
@pytest.mark.parametrize("solver", ["riccati", "condensed"])
def test_gradient_and_gauss_newton_step_match_finite_differences(
    seed: int, cost: str, solver: str
) -> None:
    n, N = 3, 8
    arm, problem, inputs = _random_problem(seed, n, N, bounded=True, cost=cost)
    problem["tau_max"] = np.full(n, 1.5)
    p = MPCProblem(arm, solver=solver, **problem)
    U = np.clip(inputs["warm_start"] * 2.0, -1.5, 1.5)  # some torques on the bound
    kw = {k: inputs[k] for k in ("q_ref", "dq_ref", "target", "tau_prev")}
    r = _residuals(arm, p, inputs, U)
    assert float(r @ r) == pytest.approx(p.cost(inputs["q"], inputs["dq"], U, **kw), rel=1e-12)
    grad, step, free = p.gauss_newton_step(inputs["q"], inputs["dq"], U, **kw)
    # Gradient: central differences of J itself.
    numeric = _central(lambda x: p.cost(inputs["q"], inputs["dq"], x, **kw), U, 1e-6).reshape(
        U.shape
    )
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-7 * np.abs(grad).max())
    # Step: the GN system 2 JᵀJ d = −2 Jᵀ r on the free torques, J by central differences.
    jac = _central(lambda x: _residuals(arm, p, inputs, x), U, 1e-6)
    F = free.ravel()
    assert 0 < F.sum() < F.size, "the case should have an active set"
    H = 2.0 * jac.T @ jac
    expected = np.zeros(U.size)
    expected[F] = np.linalg.solve(H[np.ix_(F, F)], -2.0 * jac[:, F].T @ r)
    np.testing.assert_allclose(
        step.ravel(), expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max()
    )
    # The active set: on a bound with the gradient pushing outward.
    on_hi, on_lo = U >= 1.5, U <= -1.5
    np.testing.assert_array_equal(~free, (on_hi & (grad < 0)) | (on_lo & (grad > 0)))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 5),
    N=st.integers(1, 25),
    cost=st.sampled_from(["joint_reference", "tip_target"]),
    scale=st.floats(0.05, 10.0),
)
def test_riccati_never_exceeds_the_torque_bound(
    seed: int, n: int, N: int, cost: str, scale: float
) -> None:
    arm, problem, inputs = _random_problem(seed, n, N, bounded=True, cost=cost)
    problem["tau_max"] = problem["tau_max"] * scale
    problem["max_iter"] = 5
    inputs["warm_start"] = inputs["warm_start"] * 20.0  # far outside the box
    result = _solve(arm, problem, inputs, "riccati")
    assert np.all(np.abs(result.tau) <= problem["tau_max"])
    assert np.isfinite(result.cost)


def test_workspace_smaller_than_workspace_size_is_refused() -> None:
    arm, problem, inputs = _random_problem(0, 2, 5, bounded=False, cost="joint_reference")
    p = MPCProblem(arm, solver="riccati", **problem)
    floats, ints = workspace_size(5, 2, "riccati")
    assert p._work.size == floats and p._iwork.size == ints
    p._work = np.zeros(floats - 1)
    with pytest.raises(ValueError, match="workspace_size"):
        p.solve(inputs["q"], inputs["dq"], inputs["warm_start"], q_ref=inputs["q_ref"])


@numba.njit
def _compiled_loop(
    P, base, weights, lo, hi, gravity, friction, settings_, q, dq, Qr, DQr, Tr, target,
    tau_prev, U, Q, DQ, work, iwork, steps, dt, taus,
):  # fmt: skip
    """A compiled receding-horizon loop over solve_mpc: the use the kernel's run loop makes."""
    f_tip = np.zeros(2)
    q_next = np.empty(q.size)
    dq_next = np.empty(q.size)
    for s in range(steps):
        solve_mpc(
            P, base, weights, lo, hi, gravity, friction, settings_, q, dq, Qr, DQr, Tr, target,
            tau_prev, U, Q, DQ, work, iwork,
        )  # fmt: skip
        taus[s] = U[0]
        tau_prev[:] = U[0]
        kernels.step_into(P, q, dq, U[0], dt, gravity, f_tip, friction, False, q_next, dq_next)
        q[:] = q_next
        dq[:] = dq_next
        shift_into(U)


def test_solve_mpc_runs_inside_compiled_code_bit_for_bit() -> None:
    arm, problem, inputs = _random_problem(21, 3, 12, bounded=True, cost="tip_target")
    p = MPCProblem(arm, **problem)
    steps = 15
    # Python loop over MPCProblem.solve.
    q, dq, U, prev = (
        inputs["q"].copy(),
        inputs["dq"].copy(),
        inputs["warm_start"],
        inputs["tau_prev"],
    )
    expected = []
    for _ in range(steps):
        res = p.solve(q, dq, U, target=inputs["target"], tau_prev=prev)
        expected.append(res.tau[0])
        prev = res.tau[0]
        q, dq = _plant_step(arm, q, dq, res.tau[0], p)
        U = shift_warm_start(res.tau)
    # The same loop compiled, on the problem's own arrays.
    p._load(
        inputs["q"],
        inputs["dq"],
        inputs["warm_start"],
        None,
        None,
        None,
        inputs["target"],
        inputs["tau_prev"],
    )
    taus = np.empty((steps, 3))
    _compiled_loop(*p.solver_arguments(), steps, p.dt, taus)
    np.testing.assert_array_equal(taus, np.array(expected))


def _plant_step(
    arm: ArmModel, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, p: MPCProblem
) -> Any:
    q_next, dq_next = np.empty_like(q), np.empty_like(q)
    kernels.step_into(
        np.ascontiguousarray(arm.packed), q, dq, np.array(tau), p.dt, p.gravity, np.zeros(2),
        p.friction, False, q_next, dq_next,
    )  # fmt: skip
    return q_next, dq_next


def _example(arm: str, controller: str, solver: str) -> dict[str, Any]:
    config = copy.deepcopy(load_toml(ROOT / "examples" / f"{arm}.toml"))
    table = load_toml(ROOT / "examples" / "controllers" / f"{controller}.toml")["controller"]
    config["controller"] = {**table, "solver": solver}
    return config


@pytest.mark.parametrize("arm", ["reach", "reach_four_joint"])
@pytest.mark.parametrize("controller", ["mpc", "mpc_tip_target"])
def test_shipped_examples_reach_the_same_optimum_with_both_solvers(
    arm: str, controller: str
) -> None:
    logs = {
        solver: run_scenario(
            scenario_from_config(_example(arm, controller, solver), registry=REGISTRY)
        )
        for solver in ("condensed", "riccati")
    }
    dense, staged = logs["condensed"], logs["riccati"]
    np.testing.assert_allclose(staged["q"][-1], dense["q"][-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(staged["dq"][-1], dense["dq"][-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(staged["cost"], dense["cost"], rtol=1e-9, atol=0)
    assert np.all(staged["converged"] == 1.0)
    tau_max = _example(arm, controller, "riccati")["controller"]["tau_max"]
    assert np.all(np.abs(staged["tau"]) <= tau_max)
    # One compiled specialisation per solver serves the compiled law on both loop paths
    # and MPCProblem.solve (issue 16: no second compile for read-only arrays).
    scenario = scenario_from_config(_example(arm, controller, "riccati"), registry=REGISTRY)
    python = run_scenario(scenario, python_loop=True)
    assert compare_logs(python, staged, skip=("solve_time",)) == []
    assert staged.extra["run"]["loop"] == "compiled"
    assert len(solve_mpc_riccati.signatures) == 1
    assert len(solve_mpc_condensed.signatures) == 1


def test_riccati_rerun_is_bit_identical_apart_from_solve_time() -> None:
    config = _example("reach_four_joint", "mpc_tip_target", "riccati")
    config["controller"]["tau_reference"] = "feedforward"
    log = run_scenario(scenario_from_config(config, registry=REGISTRY))
    again = rerun_log(log, registry=REGISTRY)
    assert compare_logs(log, again, skip=("solve_time",)) == []
    assert compare_logs(log, again) != [], "solve_time is wall-clock: it should differ"
