"""The task-space → joint reference conversion: on the path, consistent, on the grid."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from skelarm import (
    ArmModel,
    ConfigError,
    SampledJointReference,
    Skeleton,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    tip_position,
)
from skelarm_tasks_reaching.reference import (
    joint_reference_from_tip_path,
    joint_references_along_lines,
    reference_grid,
    straight_line_path,
)
from skelarm_tasks_reaching.schedules import evaluate_schedule

DT = 0.002


def two_link() -> Skeleton:
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], [[0.5, 0.0], [0.4, 0.0]])
    return Skeleton(model, np.deg2rad([34.4, 57.3]))


def four_link() -> Skeleton:
    model = ArmModel.from_links(
        [0.45, 0.4, 0.3, 0.2], [1.2, 1.0, 0.6, 0.3], [0.02, 0.015, 0.006, 0.002]
    )
    return Skeleton(model, np.deg2rad([10.0, 40.0, 30.0, 15.0]))


def reach(
    skeleton: Skeleton, target: list[float], duration: float = 2.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, SampledJointReference]:
    times = reference_grid(duration, DT)
    p, dp, ddp = straight_line_path(skeleton.tip, target, times, duration, "minimum_jerk")
    return times, p, dp, ddp, joint_reference_from_tip_path(skeleton, times, p, dp, ddp)


def test_grid_is_the_loops_k_times_dt() -> None:
    times = reference_grid(2.0, DT)
    assert times.shape == (1001,)
    assert all(times[k] == k * DT for k in range(1001))


def test_straight_line_path_runs_from_start_to_target_on_a_line() -> None:
    times = reference_grid(1.0, 0.01)
    p, dp, ddp = straight_line_path([0.0, 1.0], [2.0, 0.0], times, 1.0, "cubic")
    np.testing.assert_allclose(p[0], [0.0, 1.0])
    np.testing.assert_allclose(p[-1], [2.0, 0.0])
    # Every point, velocity and acceleration is along the direction (2, −1).
    for array in (p - [0.0, 1.0], dp, ddp):
        np.testing.assert_allclose(array[:, 0] + 2.0 * array[:, 1], 0.0, atol=1e-12)


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_reference_tip_follows_the_path(make: Callable[[], Skeleton]) -> None:
    skeleton = make()
    _, p, _, _, ref = reach(skeleton, [0.2, 0.85] if skeleton.num_joints == 4 else [0.55, 1.21])
    np.testing.assert_allclose(tip_position(skeleton.model, ref.q), p, atol=1e-9)


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_reference_starts_exactly_at_the_initial_pose(make: Callable[[], Skeleton]) -> None:
    skeleton = make()
    *_, ref = reach(skeleton, [0.2, 0.85] if skeleton.num_joints == 4 else [0.55, 1.21])
    np.testing.assert_array_equal(ref.q[0], skeleton.q)
    np.testing.assert_array_equal(ref.rate[0], np.zeros(skeleton.num_joints))


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_rates_and_accelerations_are_the_derivatives_of_the_positions(
    make: Callable[[], Skeleton],
) -> None:
    skeleton = make()
    *_, ref = reach(skeleton, [0.2, 0.85] if skeleton.num_joints == 4 else [0.55, 1.21])
    q, dq, ddq = ref.q, ref.rate, ref.accel
    # Central differences are accurate to O(dt²) ≈ 1e-6 here; a q̈ without the
    # null-space term of d(J⁺)/dt is off by ~2e-2 on the four-joint arm.
    fd_rate = (q[2:] - q[:-2]) / (2 * DT)
    fd_accel = (dq[2:] - dq[:-2]) / (2 * DT)
    np.testing.assert_allclose(dq[1:-1], fd_rate, atol=2e-5)
    np.testing.assert_allclose(ddq[1:-1], fd_accel, atol=5e-5)


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_reference_reproduces_the_tip_velocity_and_acceleration(
    make: Callable[[], Skeleton],
) -> None:
    skeleton = make()
    _, _, dp, ddp, ref = reach(skeleton, [0.2, 0.85] if skeleton.num_joints == 4 else [0.55, 1.21])
    kin = forward_kinematics(skeleton.model, ref.q, ref.rate, ref.accel)
    assert kin.tip_velocity is not None and kin.tip_acceleration is not None
    np.testing.assert_allclose(kin.tip_velocity, dp, atol=1e-9)
    np.testing.assert_allclose(kin.tip_acceleration, ddp, atol=1e-9)


def test_redundant_reference_moves_at_minimum_joint_speed() -> None:
    skeleton = four_link()
    *_, ref = reach(skeleton, [0.2, 0.85])
    # q̇ = J⁺ṗ lies in the row space of J: it has no component in J's null space.
    J = jacobian(skeleton.model, ref.q)
    JT = np.swapaxes(J, -1, -2)
    projector = np.eye(4) - JT @ np.linalg.inv(J @ JT) @ J
    null_part = np.einsum("kij,kj->ki", projector, ref.rate)
    assert np.max(np.abs(null_part)) < 1e-9


def test_reference_holds_the_final_pose_after_the_motion() -> None:
    skeleton = two_link()
    *_, ref = reach(skeleton, [0.55, 1.21])
    q, dq, ddq = ref.sample(5.0)
    np.testing.assert_array_equal(q, ref.q[-1])
    assert not np.any(dq) and not np.any(ddq)


def test_unreachable_target_is_reported_at_the_given_key() -> None:
    skeleton = two_link()
    times = reference_grid(1.0, 0.01)
    p, dp, ddp = straight_line_path(skeleton.tip, [3.0, 0.0], times, 1.0, "linear")
    with pytest.raises(
        ConfigError, match=r"\[task\]\.target asks for a tip path the arm cannot follow"
    ):
        joint_reference_from_tip_path(skeleton, times, p, dp, ddp, key_path=("task", "target"))


def test_single_joint_arm_is_rejected() -> None:
    skeleton = Skeleton(ArmModel.from_links([1.0], [1.0], [0.1]))
    times = reference_grid(1.0, 0.1)
    p, dp, ddp = straight_line_path(skeleton.tip, [1.0, 0.0], times, 1.0, "linear")
    with pytest.raises(ConfigError, match="at least 2 joints"):
        joint_reference_from_tip_path(skeleton, times, p, dp, ddp)


def python_loop_positions(
    skeleton: Skeleton, times: np.ndarray, p: np.ndarray, dp: np.ndarray, ddp: np.ndarray
) -> np.ndarray:
    """The reference positions as they were built before the loop was compiled: one
    `inverse_kinematics` call per sample, warm-started by the flow prediction. The oracle
    the compiled loop must match bit for bit."""
    from skelarm.ik import _predict

    model = skeleton.model
    q = np.empty((times.shape[0], model.num_joints))
    guess = np.array(skeleton.q, dtype=np.float64)
    for k in range(times.shape[0]):
        if k > 0:
            h = float(times[k] - times[k - 1])
            guess = np.empty(model.num_joints)
            _predict(model.packed, q[k - 1], h, dp[k - 1], ddp[k - 1], dp[k], ddp[k], guess)
        result = inverse_kinematics(model, p[k], q0=guess, tolerance=1e-11, damping=1e-12)
        assert result.residual_norm <= 1e-6
        q[k] = result.q
    return q


@pytest.mark.parametrize(
    ("make", "target"),
    [(two_link, [0.55, 1.21]), (two_link, [1.6, -0.3]), (four_link, [0.2, 0.85])],
)
def test_compiled_reference_positions_are_the_python_loops_bit_for_bit(
    make: Callable[[], Skeleton], target: list[float]
) -> None:
    skeleton = make()
    times, p, dp, ddp, ref = reach(skeleton, target)
    expected = python_loop_positions(skeleton, times, p, dp, ddp)
    assert ref.q.tobytes() == expected.tobytes()


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_joint_rates_are_one_function_in_either_tier_and_any_thread_split(
    make: Callable[[], Skeleton],
) -> None:
    from skelarm import lazyjit
    from skelarm_tasks_reaching import reference

    skeleton = make()
    rng = np.random.default_rng(3)
    count = 9000  # two threads' worth of samples
    q = skeleton.q + rng.uniform(-0.3, 0.3, (count, skeleton.num_joints))
    V, A = rng.normal(size=(count, 2)), rng.normal(size=(count, 2)) * 5.0
    with lazyjit.compiling():
        compiled = reference.joint_rates(skeleton.model, q, V, A)
        split = reference.joint_rates(skeleton.model, q, V, A, threads=2)
    interpreted = (np.empty_like(q), np.empty_like(q))
    rows = slice(0, 300)  # interpreted, a few hundred samples suffice
    lazyjit.python_function(reference._rates_kernel)(
        skeleton.model.lengths, q[rows], V[rows], A[rows], *interpreted
    )
    for a, b, c in zip(compiled, split, interpreted, strict=True):
        assert a.tobytes() == b.tobytes()
        assert a[rows].tobytes() == c[:300].tobytes()
    # Against an independent formulation: q̇ = pinv(J) ṗ, and J q̈ = p̈ − J̇q̇ with J̇q̇
    # from a central difference of J along q̇.
    model = skeleton.model
    J = jacobian(model, q)
    dq, ddq = compiled
    np.testing.assert_allclose(dq, np.einsum("kij,kj->ki", np.linalg.pinv(J), V), atol=1e-10)
    h = 1e-6
    jdot = (jacobian(model, q + h * dq) - jacobian(model, q - h * dq)) / (2 * h)
    residual = np.einsum("kij,kj->ki", J, ddq) + np.einsum("kij,kj->ki", jdot, dq) - A
    assert np.max(np.abs(residual)) < 1e-6


@pytest.mark.parametrize("make", [two_link, four_link], ids=["two_link", "four_link"])
def test_straight_references_are_the_tip_path_conversion_bit_for_bit(
    make: Callable[[], Skeleton], monkeypatch: pytest.MonkeyPatch
) -> None:
    from skelarm import lazyjit

    skeleton = make()
    other = skeleton.clone()
    other.set_pose(skeleton.q + 0.2)
    arms = [skeleton, other, skeleton, other]
    reach = skeleton.model.reach
    targets = [[0.3 * reach, 0.5 * reach], [0.1 * reach, 0.6 * reach], [4 * reach, 0.0], [0.5, 0.2]]
    methods = ["lm_sugihara", "sr_inverse", "lm_sugihara", "pseudoinverse"]
    times = reference_grid(0.6, DT)
    schedule = evaluate_schedule("quintic", times, 0.6)
    arguments = (
        [a.model for a in arms], times, schedule, [a.tip for a in arms], targets,
        [a.q for a in arms], methods,
    )  # fmt: skip
    with lazyjit.compiling():
        compiled = joint_references_along_lines(*arguments, threads=2)
    with monkeypatch.context() as patch:
        patch.setattr(lazyjit, "prefer_python", lambda *_: True)
        interpreted = joint_references_along_lines(*arguments)
    for v, arm in enumerate(arms):
        p, dp, ddp = straight_line_path(arm.tip, targets[v], times, 0.6, "quintic")
        if v == 2:  # out of reach: left to the conversion, which says why
            assert interpreted[v] is None and compiled[v] is None
            with pytest.raises(ConfigError, match="cannot follow"):
                joint_reference_from_tip_path(arm, times, p, dp, ddp, ik_method=methods[v])
            continue
        alone = joint_reference_from_tip_path(arm, times, p, dp, ddp, ik_method=methods[v])
        for built in (interpreted[v], compiled[v]):
            assert built is not None
            for name in ("times", "value", "rate", "accel"):
                assert getattr(built, name).tobytes() == getattr(alone, name).tobytes(), name
