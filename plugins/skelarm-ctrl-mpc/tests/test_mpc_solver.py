"""The MPC problem: dynamics derivatives, cost, exact gradient, bounds, optimality."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from skelarm import ArmModel, forward_dynamics, rnea, tip_position
from skelarm.dynamics import semi_implicit_euler_step
from skelarm_ctrl_mpc import MPCProblem, shift_warm_start
from skelarm_ctrl_mpc.solver import dynamics_jacobians, rnea_derivatives

GRAVITY = np.array([0.4, -9.81])
FRICTION = np.array([0.3, 0.1, 0.2])


@pytest.fixture
def arm() -> ArmModel:
    return ArmModel.from_links(
        [1.0, 0.8, 0.5],
        [1.0, 0.8, 0.4],
        [0.1, 0.05, 0.02],
        com=[[0.5, 0.02], [0.4, -0.03], [0.25, 0.0]],
        limits=[[-2.0, 2.0], [-0.5, 2.5], [-1.0, 1.0]],
        base_length=0.2,
    )


def _central(f: Callable[[np.ndarray], Any], x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of f w.r.t. every entry of x (stacked along a new last axis)."""
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = eps
        step = e.reshape(x.shape)
        cols.append((np.asarray(f(x + step)) - np.asarray(f(x - step))) / (2 * eps))
    return np.stack(cols, axis=-1)


def _problem(arm: ArmModel, cost: str = "joint_reference", **kw: Any) -> MPCProblem:
    args: dict[str, Any] = dict(
        horizon=5,
        dt=0.01,
        q_weight=[10.0, 5.0, 2.0] if cost == "joint_reference" else 10.0,
        dq_weight=[1.0, 0.5, 2.0],
        tau_weight=0.01,
        terminal_weight=50.0,
        limit_weight=[30.0, 20.0, 10.0],
        dtau_weight=0.2,
        cost=cost,
        gravity=GRAVITY,
        friction=FRICTION,
    )
    args.update(kw)
    return MPCProblem(arm, **args)


def _rnea_jacobian_by_differences(
    arm: ArmModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
) -> np.ndarray:
    """[∂τ/∂q, ∂τ/∂q̇] of skelarm.rnea by central differences, shape (n, 2n)."""
    by_q = _central(lambda x: rnea(arm, x, dq, ddq, GRAVITY, friction=FRICTION), q)
    by_dq = _central(lambda x: rnea(arm, q, x, ddq, GRAVITY, friction=FRICTION), dq)
    return np.hstack([by_q, by_dq])


def test_rnea_derivatives_match_finite_differences(arm: ArmModel) -> None:
    rng = np.random.default_rng(1)
    for q, dq, ddq in rng.normal(size=(3, 3, 3)):
        exact = rnea_derivatives(arm, q, dq, ddq, GRAVITY, FRICTION)
        np.testing.assert_allclose(exact, _rnea_jacobian_by_differences(arm, q, dq, ddq), atol=1e-7)


def test_forward_dynamics_jacobians_match_finite_differences(arm: ArmModel) -> None:
    rng = np.random.default_rng(2)
    q, dq, tau = rng.normal(size=(3, 3))
    Aq, Adq, B = dynamics_jacobians(arm, q, dq, tau, GRAVITY, FRICTION)
    fd = lambda q_, dq_, t_: forward_dynamics(arm, q_, dq_, t_, GRAVITY, friction=FRICTION)  # noqa: E731
    np.testing.assert_allclose(Aq, _central(lambda x: fd(x, dq, tau), q), atol=1e-6)
    np.testing.assert_allclose(Adq, _central(lambda x: fd(q, x, tau), dq), atol=1e-6)
    np.testing.assert_allclose(B, _central(lambda x: fd(q, dq, x), tau), atol=1e-6)


def test_prediction_is_the_plant_step_bit_for_bit(arm: ArmModel) -> None:
    problem = _problem(arm)
    rng = np.random.default_rng(3)
    q, dq = rng.normal(scale=0.3, size=(2, 3))
    U = rng.normal(size=(5, 3))
    Q, DQ = problem.rollout(q, dq, U)
    for k in range(5):
        q, dq = semi_implicit_euler_step(
            arm, q, dq, U[k], 0.01, gravity=GRAVITY, friction=FRICTION, enforce_limits=False
        )
        assert np.array_equal(Q[k + 1], q) and np.array_equal(DQ[k + 1], dq)


def test_tip_target_cost_is_the_squared_tip_distance(arm: ArmModel) -> None:
    problem = _problem(
        arm, "tip_target", horizon=1, q_weight=0.0, dq_weight=0.0, tau_weight=0.0,
        terminal_weight=1.0, limit_weight=0.0, dtau_weight=0.0,
    )  # fmt: skip
    q, dq, tau = np.array([0.3, 0.5, -0.2]), np.array([0.1, 0.0, 0.4]), np.array([1.0, -0.5, 0.2])
    target = np.array([1.1, 1.3])
    q1, _ = semi_implicit_euler_step(
        arm, q, dq, tau, 0.01, gravity=GRAVITY, friction=FRICTION, enforce_limits=False
    )
    expected = float(np.sum((tip_position(arm, q1) - target) ** 2))
    assert problem.cost(q, dq, tau[None], target=target) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("cost", ["joint_reference", "tip_target"])
def test_exact_gradient_matches_finite_differences(arm: ArmModel, cost: str) -> None:
    problem = _problem(arm, cost)
    rng = np.random.default_rng(4)
    # Start near the upper limit of joint 2 so the limit penalty is active on some stages.
    q = np.array([0.2, 2.45, 0.3])
    dq = np.array([0.5, 3.0, -1.0])
    U = rng.normal(scale=3.0, size=(5, 3))
    kw: dict[str, Any] = dict(q_ref=rng.normal(size=(6, 3)), dq_ref=rng.normal(size=(6, 3)), target=np.array([0.9, 1.4]),
              tau_prev=rng.normal(size=3))  # fmt: skip
    cost_value, grad, _ = problem.cost_and_gradient(q, dq, U, **kw)
    Q, _ = problem.rollout(q, dq, U)
    assert np.any(Q[:, 1] > 2.5), "the limit term should be exercised"
    numeric = _central(lambda x: problem.cost(q, dq, x, **kw), U, eps=1e-6).reshape(U.shape)
    assert cost_value == pytest.approx(problem.cost(q, dq, U, **kw), rel=1e-14)
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-7 * np.abs(grad).max())


def test_gauss_newton_hessian_is_symmetric_positive_definite(arm: ArmModel) -> None:
    problem = _problem(arm)
    rng = np.random.default_rng(5)
    _, _, H = problem.cost_and_gradient(
        np.zeros(3), np.zeros(3), rng.normal(size=(5, 3)), q_ref=np.ones((6, 3)), hessian=True
    )
    assert H is not None
    np.testing.assert_array_equal(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0


def test_solution_satisfies_the_box_kkt_conditions(arm: ArmModel) -> None:
    tau_max = np.array([3.0, 2.0, 1.0])
    problem = _problem(arm, tau_max=tau_max, max_iter=50)
    q, dq = np.array([0.1, 0.5, 0.0]), np.zeros(3)
    q_ref = np.tile([1.0, -0.2, 0.5], (6, 1))  # far away: the bounds must bind
    result = problem.solve(q, dq, np.zeros((5, 3)), q_ref=q_ref, dq_ref=np.zeros((6, 3)))
    U = result.tau
    assert result.converged
    assert np.all(np.abs(U) <= tau_max)
    at_upper, at_lower = np.equal(U, tau_max), np.equal(U, -tau_max)
    assert np.any(at_upper | at_lower), "the test needs saturated torques"
    _, grad, _ = problem.cost_and_gradient(q, dq, U, q_ref=q_ref, dq_ref=np.zeros((6, 3)))
    free = ~(at_upper | at_lower)
    scale = np.abs(grad).max()
    assert np.all(np.abs(grad[free]) <= 1e-4 * scale)
    # On a bound the gradient must push outward (moving inward cannot lower J).
    assert np.all(grad[at_upper] <= 1e-9 * scale) and np.all(grad[at_lower] >= -1e-9 * scale)


def test_unconstrained_solution_is_a_stationary_point(arm: ArmModel) -> None:
    problem = _problem(arm, "tip_target")
    q, dq = np.array([0.4, 0.9, 0.1]), np.array([0.2, -0.1, 0.0])
    target = np.array([1.0, 1.2])
    result = problem.solve(q, dq, np.zeros((5, 3)), target=target, tau_prev=np.zeros(3))
    _, grad, _ = problem.cost_and_gradient(q, dq, result.tau, target=target, tau_prev=np.zeros(3))
    _, grad0, _ = problem.cost_and_gradient(
        q, dq, np.zeros((5, 3)), target=target, tau_prev=np.zeros(3)
    )
    assert result.converged
    assert np.abs(grad).max() <= 1e-4 * np.abs(grad0).max()
    assert result.cost < problem.cost(q, dq, np.zeros((5, 3)), target=target, tau_prev=np.zeros(3))


def test_shift_warm_start_moves_one_step_and_repeats_the_last() -> None:
    U = np.arange(12.0).reshape(4, 3)
    shifted = shift_warm_start(U)
    assert shifted.shape == (4, 3)
    np.testing.assert_array_equal(shifted, [[3, 4, 5], [6, 7, 8], [9, 10, 11], [9, 10, 11]])


def test_problem_rejects_an_unknown_cost(arm: ArmModel) -> None:
    with pytest.raises(ValueError, match="cost must be one of"):
        _problem(arm, "energy")
