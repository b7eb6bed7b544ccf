"""Inverse kinematics: round trips through FK, limits, statuses, the method laws, 2-link IK.

The oracle for every tip position is `skelarm.kinematics` (an independent numpy FK and
Jacobian), never the IK kernel's own forward pass.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import skelarm.ik
import skelarm.kinematics
from skelarm.ik import IK_METHODS, IK_STATUSES, IKResult, inverse_kinematics, two_link_ik
from skelarm.kinematics import forward_kinematics, jacobian, tip_position
from skelarm.model import ArmModel, Skeleton

DAMPED = ("lm_sugihara", "lm", "sr_inverse")
WIDE = 2 * math.pi  # "generous" limits: never in the way of a round trip


def arm(lengths, limits=None, base_length=0.0) -> ArmModel:
    n = len(lengths)
    return ArmModel.from_links(
        lengths, [1.0] * n, [0.1] * n, limits=limits, base_length=base_length
    )


def wide_arm(lengths, base_length=0.0) -> ArmModel:
    return arm(lengths, np.tile([-WIDE, WIDE], (len(lengths), 1)), base_length)


def manipulability(model: ArmModel, q: np.ndarray) -> float:
    (a, b), (_, c) = jacobian(model, q) @ jacobian(model, q).T
    return math.sqrt(max(a * c - b * b, 0.0))  # √det(JJᵀ), without LAPACK's warnings


@st.composite
def posed_arms(draw, min_links=2, max_links=6):
    """A generously-limited arm, a pose q_true and a start q0 near it."""
    n = draw(st.integers(min_links, max_links))
    lengths = draw(st.lists(st.floats(0.2, 1.5), min_size=n, max_size=n))
    base = draw(st.floats(0.0, 0.5))
    q_true = np.array(draw(st.lists(st.floats(-2.5, 2.5), min_size=n, max_size=n)))
    offset = np.array(draw(st.lists(st.floats(-0.4, 0.4), min_size=n, max_size=n)))
    return wide_arm(lengths, base), q_true, q_true + offset


# -- round trips ---------------------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(posed=posed_arms(), method=st.sampled_from(IK_METHODS))
def test_ik_of_fk_target_reaches_it_with_every_method(posed, method) -> None:
    model, q_true, q0 = posed
    assume(method != "nr" or model.num_joints == 2)
    # Well-conditioned targets only: near a singular solution the undamped methods
    # converge linearly and the round trip would be a test of patience.
    assume(manipulability(model, q_true) > 0.05 * model.reach**2)
    if method not in ("lm_sugihara", "lm"):
        # Barely damped, these take a huge first step from a near-singular start and may
        # land anywhere (on a limit, in another basin): their nature, not a bug.
        assume(manipulability(model, q0) > 0.05 * model.reach**2)
    target = tip_position(model, q_true)

    result = inverse_kinematics(model, target, method=method, q0=q0)

    assert result.status == "converged"
    assert result.success
    reached = tip_position(model, result.q)
    assert np.linalg.norm(reached - target) <= 1e-6
    assert result.residual_norm == pytest.approx(np.linalg.norm(target - reached), abs=1e-12)
    assert result.joint_limits_hit == ()


@settings(max_examples=40, deadline=None)
@given(posed=posed_arms(min_links=2, max_links=2), elbow=st.sampled_from(["up", "down"]))
def test_ik_from_two_link_closed_form_start_converges_immediately(posed, elbow) -> None:
    model, q_true, _ = posed
    target = tip_position(model, q_true)
    result = inverse_kinematics(model, target, q0=two_link_ik(model, target, elbow=elbow))
    assert result.success
    assert result.iterations <= 1


def test_skeleton_pose_is_the_default_start_and_the_skeleton_is_left_alone() -> None:
    model = wide_arm([1.0, 0.7, 0.5], base_length=0.1)
    q_start = np.array([0.4, 0.9, -0.6])
    skeleton = Skeleton(model, q=q_start)
    target = tip_position(model, [0.6, 0.6, -0.3])

    from_skeleton = inverse_kinematics(skeleton, target)
    from_model = inverse_kinematics(model, target, q0=q_start)

    assert from_skeleton.success
    np.testing.assert_array_equal(from_skeleton.q, from_model.q)
    assert from_skeleton.iterations == from_model.iterations
    np.testing.assert_array_equal(skeleton.q, q_start)


def test_bare_model_starts_from_zeros() -> None:
    model = wide_arm([1.0, 1.0])
    target = [1.2, 0.8]
    assert (
        inverse_kinematics(model, target).q.tolist()
        == inverse_kinematics(model, target, q0=[0.0, 0.0]).q.tolist()
    )


# -- the law of each method -----------------------------------------------------------------
def _textbook_step(method: str, model: ArmModel, q: np.ndarray, e: np.ndarray, damping: float):
    """One step of each documented law, written the long way (n×n solves, SVD pinv)."""
    J = jacobian(model, q)
    n = model.num_joints
    if method == "lm_sugihara":
        lam = 0.5 * e @ e + damping
        return np.linalg.solve(J.T @ J + lam * np.eye(n), J.T @ e)
    if method == "lm":
        return np.linalg.solve(J.T @ J + damping * np.eye(n), J.T @ e)
    if method == "sr_inverse":
        w = manipulability(model, q)
        w0 = 0.025 * model.reach**2
        k = damping * (1 - w / w0) ** 2 if w < w0 else 0.0
        return J.T @ np.linalg.solve(J @ J.T + k * np.eye(2), e)
    if method == "pseudoinverse":
        return np.linalg.pinv(J) @ e
    return np.linalg.solve(J, e)  # nr


@pytest.mark.parametrize(
    ("method", "lengths", "q_true"),
    [
        ("lm_sugihara", [1.0, 0.8, 0.5], [0.3, 0.8, -0.5]),
        ("lm", [1.0, 0.8, 0.5], [0.3, 0.8, -0.5]),
        ("pseudoinverse", [1.0, 0.8, 0.5], [0.3, 0.8, -0.5]),
        ("sr_inverse", [1.0, 0.8, 0.5], [0.3, 0.8, -0.5]),  # far from singular: k = 0
        ("sr_inverse", [1.0, 1.0], [0.4, 0.05]),  # w < w0: damped
        ("nr", [1.0, 0.8], [0.3, 1.1]),
    ],
)
def test_first_step_follows_the_documented_law(method, lengths, q_true) -> None:
    model = wide_arm(lengths, base_length=0.3)
    target = tip_position(model, q_true)
    q0 = np.array(q_true) + 0.03
    damping = 0.02  # large enough to tell λ = E + w̄ from λ = w̄ and to damp sr_inverse
    e = target - tip_position(model, q0)

    result = inverse_kinematics(
        model, target, method=method, q0=q0, max_iterations=1, damping=damping
    )

    # Near the solution the full step reduces the error, so no backtracking happens.
    assert result.iterations == 1
    expected = q0 + _textbook_step(method, model, q0, e, damping)
    np.testing.assert_allclose(result.q, expected, rtol=0, atol=1e-10)


def test_sr_inverse_damping_is_active_near_a_singularity() -> None:
    # Guards the previous test: at this pose w < w0, so sr_inverse differs from pinv.
    model = wide_arm([1.0, 1.0], base_length=0.3)
    q0 = np.array([0.43, 0.08])
    assert manipulability(model, q0) < 0.025 * model.reach**2
    target = tip_position(model, [0.4, 0.05])
    sr = inverse_kinematics(
        model, target, method="sr_inverse", q0=q0, max_iterations=1, damping=0.02
    )
    pinv = inverse_kinematics(
        model, target, method="pseudoinverse", q0=q0, max_iterations=1, damping=0.02
    )
    assert np.max(np.abs(sr.q - pinv.q)) > 1e-4


# -- limits --------------------------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(
    data=st.data(),
    n=st.integers(1, 5),
    method=st.sampled_from(IK_METHODS),
)
def test_every_result_is_within_the_limits_and_reports_the_joints_on_them(data, n, method) -> None:
    assume(method != "nr" or n == 2)
    lengths = data.draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n))
    lo = data.draw(st.lists(st.floats(-2.0, 0.0), min_size=n, max_size=n))
    hi = data.draw(st.lists(st.floats(0.05, 2.0), min_size=n, max_size=n))
    model = arm(lengths, np.column_stack([lo, hi]))
    target = data.draw(st.tuples(st.floats(-4, 4), st.floats(-4, 4)))
    q0 = data.draw(st.lists(st.floats(-4, 4), min_size=n, max_size=n))

    result = inverse_kinematics(model, target, method=method, q0=q0)

    assert np.all(result.q >= model.limits[:, 0])
    assert np.all(result.q <= model.limits[:, 1])
    on_limit = (result.q == model.limits[:, 0]) | (result.q == model.limits[:, 1])
    assert result.joint_limits_hit == tuple(np.flatnonzero(on_limit))
    assert result.status in IK_STATUSES
    assert result.residual_norm == pytest.approx(
        np.linalg.norm(np.asarray(target) - tip_position(model, result.q)), abs=1e-12
    )
    assert result.success == (result.residual_norm <= 1e-6)


@pytest.mark.parametrize("method", ["lm_sugihara", "lm", "sr_inverse", "pseudoinverse"])
def test_target_needing_a_joint_beyond_its_limit_ends_on_that_limit(method) -> None:
    # Straight up needs q1 ≈ π/2, but joint 1 stops at 0.3 rad.
    model = arm([1.0, 1.0], limits=[[-0.3, 0.3], [-math.pi, math.pi]])
    target = np.array([0.0, 1.9])

    result = inverse_kinematics(model, target, method=method, q0=[0.0, 0.5])

    assert not result.success
    assert result.status != "converged"
    assert result.q[0] == 0.3
    assert result.joint_limits_hit == (0,)
    # Best possible with joint 1 pinned: the elbow circle's closest point to the target.
    elbow = np.array([math.cos(0.3), math.sin(0.3)])
    assert result.residual_norm == pytest.approx(np.linalg.norm(target - elbow) - 1.0, abs=1e-6)


def test_start_outside_the_limits_is_clipped_first() -> None:
    model = arm([1.0, 1.0], limits=[[-1.0, 1.0], [-1.0, 1.0]])
    start = np.array([0.5, 0.7])
    target = tip_position(model, start)
    result = inverse_kinematics(model, target, q0=[0.5, 3.0], max_iterations=0)
    assert result.q.tolist() == [0.5, 1.0]
    assert result.joint_limits_hit == (1,)
    assert result.status == "max_iterations"


# -- statuses ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("method", "max_iterations"), [("lm_sugihara", 100), ("sr_inverse", 100), ("lm", 1000)]
)
def test_unreachable_target_stalls_pointing_at_it(method, max_iterations) -> None:
    model = wide_arm([0.5, 0.4, 0.3], base_length=0.2)
    joint1 = np.array([0.2, 0.0])
    direction = np.array([math.cos(0.7), math.sin(0.7)])
    target = joint1 + 2.0 * direction

    result = inverse_kinematics(
        model, target, method=method, q0=[0.1, 0.5, -0.4], max_iterations=max_iterations
    )

    # Fixed small damping is a poor model of a large-residual problem: lm gets there,
    # slowly, and may use up its budget first.
    assert result.status == "stalled" or (method == "lm" and result.status == "max_iterations")
    assert not result.success
    assert result.residual_norm == pytest.approx(2.0 - model.reach, abs=1e-9)
    tip = tip_position(model, result.q)
    np.testing.assert_allclose(tip, joint1 + model.reach * direction, atol=1e-6)


def test_pseudoinverse_on_an_unreachable_target_ends_singular_at_the_stretched_arm() -> None:
    model = wide_arm([0.5, 0.4, 0.3])
    target = 2.0 * np.array([math.cos(0.7), math.sin(0.7)])
    result = inverse_kinematics(model, target, method="pseudoinverse", q0=[0.1, 0.5, -0.4])
    assert result.status == "singular"
    assert result.residual_norm == pytest.approx(2.0 - model.reach, abs=1e-9)


@pytest.mark.parametrize("method", ["pseudoinverse", "nr"])
def test_undamped_methods_report_singular_on_a_straight_arm(method) -> None:
    # Straight along +x with the target on that line: J has rank 1 and Jᵀe = 0.
    model = wide_arm([1.0, 1.0])
    result = inverse_kinematics(model, [1.0, 0.0], method=method, q0=[0.0, 0.0])
    assert result.status == "singular"
    assert result.iterations == 0
    assert result.q.tolist() == [0.0, 0.0]
    assert result.residual_norm == pytest.approx(1.0)


@pytest.mark.parametrize("method", DAMPED)
def test_damped_methods_fold_a_straight_arm_towards_a_target_on_its_line(method) -> None:
    model = wide_arm([1.0, 1.0, 0.5])
    target = np.array([1.2, 0.0])
    result = inverse_kinematics(model, target, method=method, q0=[0.0, 0.0, 0.0])
    assert result.success
    assert np.linalg.norm(tip_position(model, result.q) - target) <= 1e-6


def test_iteration_budget_exhausted_reports_max_iterations() -> None:
    model = wide_arm([1.0, 1.0])
    result = inverse_kinematics(model, [0.3, 1.4], q0=[-1.0, 0.3], max_iterations=1)
    assert result.status == "max_iterations"
    assert result.iterations == 1
    assert not result.success


def test_warm_start_from_the_answer_takes_no_iterations() -> None:
    model = wide_arm([0.8, 0.6, 0.4], base_length=0.1)
    target = np.array([0.7, 0.9])
    first = inverse_kinematics(model, target, q0=[0.3, 0.6, 0.4])
    assert first.success
    again = inverse_kinematics(model, target, q0=first.q)
    assert again.success
    assert again.iterations == 0
    np.testing.assert_array_equal(again.q, first.q)


def test_warm_start_along_a_sampled_path_takes_few_iterations() -> None:
    # The reaching task's use: one IK per reference sample, warm-started from the last.
    model = wide_arm([1.0, 0.8])
    result = inverse_kinematics(model, [1.0, 0.5], q0=[0.2, 0.9])
    path = np.linspace([1.0, 0.5], [0.4, 1.3], 200)
    for point in path:
        result = inverse_kinematics(model, point, q0=result.q)
        assert result.success
        assert result.iterations <= 3


# -- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 3])
def test_nr_needs_exactly_two_joints(n) -> None:
    model = wide_arm([1.0] * n)
    with pytest.raises(ValueError, match=rf"'nr'.*{n} joints"):
        inverse_kinematics(model, [0.5, 0.5], method="nr")


def test_unknown_method_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown IK method 'newton'") as info:
        inverse_kinematics(wide_arm([1.0, 1.0]), [0.5, 0.5], method="newton")
    for name in IK_METHODS:
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"target": [1.0]}, "target"),
        ({"target": [1.0, math.nan]}, "target"),
        ({"target": [0.5, 0.5], "q0": [0.0]}, "q0 needs 2"),
        ({"target": [0.5, 0.5], "q0": [0.0, math.inf]}, "q0 needs 2"),
        ({"target": [0.5, 0.5], "damping": -1.0}, "damping"),
        ({"target": [0.5, 0.5], "max_iterations": -1}, "max_iterations"),
    ],
)
def test_bad_input_is_a_value_error_naming_it(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        inverse_kinematics(wide_arm([1.0, 1.0]), **kwargs)


# -- result and re-export ------------------------------------------------------------------
def test_result_pose_is_read_only_and_success_tracks_status() -> None:
    result = inverse_kinematics(wide_arm([1.0, 1.0]), [1.0, 1.0], q0=[0.2, 1.0])
    assert isinstance(result, IKResult)
    with pytest.raises(ValueError):
        result.q[0] = 1.0
    assert result.success == (result.status == "converged")


def test_kinematics_re_exports_the_ik_api() -> None:
    assert skelarm.kinematics.inverse_kinematics is skelarm.ik.inverse_kinematics
    assert skelarm.kinematics.IKResult is skelarm.ik.IKResult
    assert skelarm.kinematics.two_link_ik is skelarm.ik.two_link_ik


# -- analytic two-link IK ------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(
    lengths=st.tuples(st.floats(0.2, 1.5), st.floats(0.2, 1.5)),
    base=st.floats(0.0, 0.5),
    q=st.tuples(st.floats(-3.1, 3.1), st.floats(0.01, 3.1)),
)
def test_both_elbows_reach_the_target_with_opposite_q2(lengths, base, q) -> None:
    model = arm(list(lengths), base_length=base)
    target = tip_position(model, q)

    up = two_link_ik(model, target, elbow="up")
    down = two_link_ik(model, target, elbow="down")

    np.testing.assert_allclose(tip_position(model, up), target, atol=1e-9)
    np.testing.assert_allclose(tip_position(model, down), target, atol=1e-9)
    assert up[1] <= 0.0 <= down[1]
    assert up[1] == pytest.approx(-down[1])
    assert np.all(np.abs(up) <= math.pi) and np.all(np.abs(down) <= math.pi)


def test_elbow_up_puts_the_elbow_above_the_line_of_an_arm_pointing_right() -> None:
    model = arm([1.0, 1.0], base_length=0.5)
    target = [2.0, 0.0]  # 1.5 m to the right of joint 1
    elbow_up = forward_kinematics(model, two_link_ik(model, target, elbow="up")).joints[1]
    elbow_down = forward_kinematics(model, two_link_ik(model, target, elbow="down")).joints[1]
    assert elbow_up[1] > 0.0
    assert elbow_down[1] < 0.0


@pytest.mark.parametrize(("target", "distance"), [([3.5, 0.0], "3.3"), ([0.2, 0.1], "0.1 m")])
def test_two_link_ik_unreachable_target_names_distance_and_annulus(target, distance) -> None:
    model = arm([1.0, 0.6], base_length=0.2)
    with pytest.raises(ValueError, match=r"annulus \[0\.4, 1\.6\] m") as info:
        two_link_ik(model, target)
    assert distance in str(info.value)


def test_two_link_ik_returns_the_raw_solution_even_outside_the_limits() -> None:
    model = arm([1.0, 1.0], limits=[[-math.pi, math.pi], [0.0, math.pi]])
    q = two_link_ik(model, [1.0, 1.0], elbow="up")
    assert q[1] < 0.0  # outside joint 2's [0, π]: the caller decides
    np.testing.assert_allclose(tip_position(model, q), [1.0, 1.0], atol=1e-12)


def test_two_link_ik_rejects_other_arms_and_elbows() -> None:
    with pytest.raises(ValueError, match="2-link arm, this one has 3"):
        two_link_ik(arm([1.0, 1.0, 1.0]), [1.0, 1.0])
    with pytest.raises(ValueError, match="elbow must be 'up' or 'down'"):
        two_link_ik(arm([1.0, 1.0]), [1.0, 1.0], elbow="left")


# -- IK along a path: one compiled call --------------------------------------------------
def _circle_path(center, radius, count, dt):
    times = np.arange(count) * dt
    w = 2.0
    phase = w * times
    p = np.column_stack([center[0] + radius * np.cos(phase), center[1] + radius * np.sin(phase)])
    dp = np.column_stack([-radius * w * np.sin(phase), radius * w * np.cos(phase)])
    ddp = -(w**2) * (p - np.asarray(center))
    return times, p, dp, ddp


@pytest.mark.parametrize("method", ["lm_sugihara", "sr_inverse", "pseudoinverse"])
def test_ik_along_a_path_is_the_per_sample_loop_bit_for_bit(method) -> None:
    model = ArmModel.from_links([0.45, 0.4, 0.3], [1.0, 1.0, 1.0], [0.01, 0.01, 0.01])
    times, p, dp, ddp = _circle_path((0.5, 0.4), 0.15, 300, 0.01)
    start = inverse_kinematics(model, p[0], q0=[0.3, 0.6, 0.4], tolerance=1e-12).q
    solved = skelarm.ik.inverse_kinematics_along_path(
        model, times, p, dp, ddp, start, method=method, tolerance=1e-11, damping=1e-9
    )
    assert solved.failed is None
    q = np.empty((300, 3))
    guess = start
    for k in range(300):
        if k > 0:
            h = float(times[k] - times[k - 1])
            guess = np.empty(3)
            skelarm.ik._predict(
                model.packed, q[k - 1], h, dp[k - 1], ddp[k - 1], dp[k], ddp[k], guess
            )
        result = inverse_kinematics(
            model, p[k], method=method, q0=guess, tolerance=1e-11, damping=1e-9
        )
        q[k] = result.q
        assert solved.residual_norm[k] == result.residual_norm
    assert solved.q.tobytes() == q.tobytes()
    assert not solved.q.flags.writeable


def test_ik_along_a_path_stops_at_the_first_sample_out_of_reach() -> None:
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05])
    times = np.linspace(0.0, 1.0, 51)
    p = np.column_stack([0.5 + 2.0 * times, np.full(51, 0.3)])  # leaves the 1.8 m reach
    dp = np.column_stack([np.full(51, 2.0), np.zeros(51)])
    solved = skelarm.ik.inverse_kinematics_along_path(
        model, times, p, dp, np.zeros((51, 2)), [0.0, 1.0], path_tolerance=1e-6
    )
    reach = np.hypot(p[:, 0], p[:, 1]) <= 1.8
    assert solved.failed == int(np.argmin(reach))
    assert solved.residual_norm[solved.failed] > 1e-6
    assert np.all(solved.residual_norm[: solved.failed] <= 1e-6)


def test_ik_along_a_path_rejects_what_inverse_kinematics_rejects() -> None:
    model = ArmModel.from_links([1.0, 0.8, 0.5], [1.0, 0.8, 0.5], [0.1, 0.05, 0.02])
    times, p, dp, ddp = _circle_path((0.5, 0.4), 0.15, 5, 0.01)
    with pytest.raises(ValueError, match="'nr'"):
        skelarm.ik.inverse_kinematics_along_path(model, times, p, dp, ddp, [0, 0, 0], method="nr")
    with pytest.raises(ValueError, match="q0 needs 3"):
        skelarm.ik.inverse_kinematics_along_path(model, times, p, dp, ddp, [0, 0])
    p[2] = np.nan
    with pytest.raises(ValueError, match="target must be 2 finite numbers"):
        skelarm.ik.inverse_kinematics_along_path(model, times, p, dp, ddp, [0.1, 0.2, 0.3])


def test_ik_along_many_paths_is_each_path_alone_bit_for_bit() -> None:
    # Arms of one joint count but different links, methods and start poses; two threads
    # share the paths out, and each result is the single call's, whichever thread ran it.
    models = [
        ArmModel.from_links([0.45, 0.4, 0.3], [1.0, 1.0, 1.0], [0.01, 0.01, 0.01]),
        ArmModel.from_links([0.5, 0.35, 0.3], [1.0, 0.8, 0.5], [0.02, 0.01, 0.01]),
    ]
    methods = ["lm_sugihara", "sr_inverse", "pseudoinverse", "lm", "lm_sugihara"]
    paths, starts, arms = [], [], []
    for v in range(len(methods)):
        model = models[v % 2]
        times, p, dp, ddp = _circle_path((0.5, 0.3 + 0.05 * v), 0.1 + 0.02 * v, 200, 0.01)
        start = inverse_kinematics(model, p[0], q0=[0.3, 0.6, 0.4], tolerance=1e-12).q
        paths.append((p, dp, ddp))
        starts.append(start)
        arms.append(model)
    # The last path leaves the arms' reach: it fails where the single call fails.
    far = paths[-1][0].copy()
    far[120:, 0] += 2.0
    paths[-1] = (far, *paths[-1][1:])
    stacked = [np.stack([path[i] for path in paths]) for i in range(3)]
    for threads in (1, 2):
        solved = skelarm.ik.inverse_kinematics_along_paths(
            arms,
            times,
            *stacked,
            np.stack(starts),
            methods=methods,
            tolerance=1e-11,
            damping=1e-9,
            path_tolerance=1e-6,
            threads=threads,
        )
        for v, result in enumerate(solved):
            alone = skelarm.ik.inverse_kinematics_along_path(
                arms[v],
                times,
                *paths[v],
                starts[v],
                method=methods[v],
                tolerance=1e-11,
                damping=1e-9,
                path_tolerance=1e-6,
            )
            assert result.failed == alone.failed
            rows = len(times) if alone.failed is None else alone.failed + 1
            assert result.q[:rows].tobytes() == alone.q[:rows].tobytes()
            assert result.residual_norm[:rows].tobytes() == alone.residual_norm[:rows].tobytes()
            assert not result.q.flags.writeable
    assert solved[-1].failed == 120


def test_ik_along_many_paths_rejects_what_one_path_rejects() -> None:
    two = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05])
    three = ArmModel.from_links([1.0, 0.8, 0.5], [1.0, 0.8, 0.5], [0.1, 0.05, 0.02])
    times, p, dp, ddp = _circle_path((0.5, 0.4), 0.15, 5, 0.01)
    one = [a[None] for a in (p, dp, ddp)]
    with pytest.raises(ValueError, match="unknown IK method"):
        skelarm.ik.inverse_kinematics_along_paths([two], times, *one, [[0, 0]], methods="x")
    with pytest.raises(ValueError, match="'nr'"):
        skelarm.ik.inverse_kinematics_along_paths([three], times, *one, [[0, 0, 0]], methods="nr")
    with pytest.raises(ValueError, match="3 joints, path 1's has 2"):
        both = [np.concatenate([a, a]) for a in one]
        skelarm.ik.inverse_kinematics_along_paths([three, two], times, *both, [[0, 0, 0]] * 2)
    with pytest.raises(ValueError, match="q0 needs shape"):
        skelarm.ik.inverse_kinematics_along_paths([two], times, *one, [[0, 0, 0]])
    one[0][0, 2] = np.nan
    with pytest.raises(ValueError, match="target must be 2 finite numbers"):
        skelarm.ik.inverse_kinematics_along_paths([two], times, *one, [[0.1, 0.2]])
