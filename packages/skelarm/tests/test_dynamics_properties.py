"""Properties of the kernel's kinematics, dynamics and simulation loop.

Oracles here are independent of the code under test: a plain-numpy per-link kinetic
energy, central finite differences of positions and velocities, the identities
ID(FD(τ)) = τ and KE = ½ q̇ᵀMq̇, and conservation/dissipation of mechanical energy.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import ArrayLike, NDArray

from skelarm.control import Controller
from skelarm.dynamics import (
    bias_forces,
    forward_dynamics,
    gravity_torques,
    kinetic_energy,
    mass_matrix,
    potential_energy,
    rnea,
)
from skelarm.kinematics import forward_kinematics, jacobian, jdot_qdot, tip_position
from skelarm.model import ArmModel, Skeleton
from skelarm.recording import StateLog
from skelarm.simulate import SimulationError, simulate_controlled

FloatArray = NDArray[np.float64]
EXAMPLES = settings(max_examples=40, deadline=None)
FEW_EXAMPLES = settings(max_examples=15, deadline=None)
GRAVITY = np.array([0.0, -9.81])


# -- strategies ----------------------------------------------------------------------
def _floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def chains(draw: st.DrawFn, max_links: int = 6) -> ArmModel:
    """Random chains with a base link, COMs anywhere near the link (also off its axis)."""
    n = draw(st.integers(1, max_links))

    def per_link(low: float, high: float) -> list[float]:
        return draw(st.lists(_floats(low, high), min_size=n, max_size=n))

    lengths = per_link(0.1, 1.5)
    com = np.column_stack([per_link(-0.5, 1.5), per_link(-0.4, 0.4)])
    return ArmModel.from_links(
        lengths=lengths,
        masses=per_link(0.1, 3.0),
        inertias=per_link(0.01, 0.5),
        com=com,
        base_length=draw(_floats(0.0, 1.5)),
    )


def joint_vectors(n: int, bound: float) -> st.SearchStrategy[FloatArray]:
    return st.lists(_floats(-bound, bound), min_size=n, max_size=n).map(np.array)


@st.composite
def chains_and_states(
    draw: st.DrawFn,
) -> tuple[ArmModel, FloatArray, FloatArray, FloatArray]:
    """A chain and (q, q̇, q̈-or-τ) for it."""
    model = draw(chains())
    n = model.num_joints
    return (
        model,
        draw(joint_vectors(n, np.pi)),
        draw(joint_vectors(n, 3.0)),
        draw(joint_vectors(n, 5.0)),
    )


planar_vectors = st.lists(_floats(-10.0, 10.0), min_size=2, max_size=2).map(np.array)


# -- plain-numpy references ----------------------------------------------------------
def reference_kinetic_energy(model: ArmModel, q: FloatArray, dq: FloatArray) -> float:
    """Σ ½ m_i |v_ci|² + ½ I_i ω_i², link by link from COM and angular velocities."""
    energy = 0.0
    theta = 0.0
    omega = 0.0
    joint_velocity = np.zeros(2)  # of joint i in the world frame
    for i in range(model.num_joints):
        theta += q[i]
        omega += dq[i]
        rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        offset = rotation @ model.com[i]
        com_velocity = joint_velocity + omega * np.array([-offset[1], offset[0]])
        energy += 0.5 * model.masses[i] * com_velocity @ com_velocity
        energy += 0.5 * model.inertias[i] * omega**2
        segment = rotation @ np.array([model.lengths[i], 0.0])
        joint_velocity = joint_velocity + omega * np.array([-segment[1], segment[0]])
    return energy


def central_difference(f: Callable[[float], ArrayLike], h: float = 1e-6) -> FloatArray:
    """d f / d t at t = 0."""
    return (np.asarray(f(h)) - np.asarray(f(-h))) / (2.0 * h)


def numeric_gradient(f: Callable[[FloatArray], ArrayLike], q: FloatArray) -> FloatArray:
    """∂f/∂q_i by central differences, stacked along a new last axis of length n."""

    def partial(unit: FloatArray) -> FloatArray:
        return central_difference(lambda t: f(q + t * unit))

    return np.stack([partial(unit) for unit in np.eye(q.shape[0])], axis=-1)


# -- dynamics identities -------------------------------------------------------------
@EXAMPLES
@given(chains_and_states(), planar_vectors, planar_vectors, _floats(0.0, 2.0))
def test_inverse_dynamics_of_forward_dynamics_returns_the_torque(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
    gravity: FloatArray,
    f_tip: FloatArray,
    friction: float,
) -> None:
    model, q, dq, tau = case
    ddq = forward_dynamics(model, q, dq, tau, gravity=gravity, f_tip=f_tip, friction=friction)
    recovered = rnea(model, q, dq, ddq, gravity=gravity, f_tip=f_tip, friction=friction)
    np.testing.assert_allclose(recovered, tau, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(tau).max()))


@EXAMPLES
@given(chains_and_states())
def test_kinetic_energy_matches_per_link_reference_and_quadratic_form(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, dq, _ = case
    expected = reference_kinetic_energy(model, q, dq)
    energy = kinetic_energy(model, q, dq)
    assert isinstance(energy, float)
    assert energy == pytest.approx(expected, rel=1e-10, abs=1e-12)
    quadratic = 0.5 * dq @ mass_matrix(model, q) @ dq
    assert quadratic == pytest.approx(expected, rel=1e-10, abs=1e-12)


@EXAMPLES
@given(chains_and_states())
def test_mass_matrix_is_symmetric_positive_definite(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, _, _ = case
    M = mass_matrix(model, q)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0


@EXAMPLES
@given(chains_and_states(), planar_vectors)
def test_mass_matrix_columns_are_inverse_dynamics_of_unit_accelerations(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray], gravity: FloatArray
) -> None:
    # τ(q, q̇, e_j) − h(q, q̇) = M e_j: the two algorithms must describe one system.
    model, q, dq, _ = case
    h = bias_forces(model, q, dq, gravity=gravity)
    columns = np.column_stack(
        [rnea(model, q, dq, unit, gravity=gravity) - h for unit in np.eye(model.num_joints)]
    )
    np.testing.assert_allclose(columns, mass_matrix(model, q), rtol=1e-9, atol=1e-9)


@EXAMPLES
@given(chains_and_states(), planar_vectors, _floats(0.0, 2.0))
def test_bias_forces_with_scalar_friction_add_friction_times_velocity(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray], gravity: FloatArray, friction: float
) -> None:
    model, q, dq, _ = case
    difference = bias_forces(model, q, dq, gravity=gravity, friction=friction) - bias_forces(
        model, q, dq, gravity=gravity
    )
    np.testing.assert_allclose(difference, friction * dq, rtol=1e-12, atol=1e-12)


@EXAMPLES
@given(chains_and_states(), st.data())
def test_bias_forces_with_per_joint_friction_add_friction_times_velocity(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray], data: st.DataObject
) -> None:
    model, q, dq, _ = case
    friction = data.draw(joint_vectors(model.num_joints, 2.0).map(np.abs))
    difference = bias_forces(model, q, dq, friction=friction) - bias_forces(model, q, dq)
    np.testing.assert_allclose(difference, friction * dq, rtol=1e-12, atol=1e-12)


@EXAMPLES
@given(chains_and_states(), planar_vectors)
def test_gravity_torques_are_minus_the_gradient_of_potential_energy(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray], gravity: FloatArray
) -> None:
    model, q, _, _ = case
    gradient = numeric_gradient(lambda x: potential_energy(model, x, gravity), q)
    np.testing.assert_allclose(gravity_torques(model, q, gravity), gradient, rtol=1e-6, atol=1e-6)


# -- batching ------------------------------------------------------------------------
BATCH = (2, 3)


@st.composite
def batched_states(draw: st.DrawFn) -> tuple[ArmModel, FloatArray, FloatArray, FloatArray]:
    """A chain and states of shape (2, 3, n)."""
    model = draw(chains(max_links=4))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    shape = (*BATCH, model.num_joints)
    return (
        model,
        rng.uniform(-np.pi, np.pi, shape),
        rng.uniform(-3.0, 3.0, shape),
        rng.uniform(-5.0, 5.0, shape),
    )


def assert_batch_equals_loop(batched: ArrayLike, single: Callable[[int, int], ArrayLike]) -> None:
    """``batched[i, j]`` equals ``single(i, j)`` for every index of the (2, 3) batch."""
    expected = np.array(
        [[np.asarray(single(i, j)) for j in range(BATCH[1])] for i in range(BATCH[0])]
    )
    result = np.asarray(batched)
    assert result.shape == expected.shape
    np.testing.assert_allclose(result, expected, rtol=1e-12, atol=1e-12)


@FEW_EXAMPLES
@given(batched_states())
def test_batched_dynamics_equal_a_loop_of_single_calls(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, dq, x = case
    g, f, mu = GRAVITY, np.array([1.0, -2.0]), 0.3
    assert_batch_equals_loop(
        rnea(model, q, dq, x, gravity=g, f_tip=f, friction=mu),
        lambda i, j: rnea(model, q[i, j], dq[i, j], x[i, j], gravity=g, f_tip=f, friction=mu),
    )
    assert_batch_equals_loop(mass_matrix(model, q), lambda i, j: mass_matrix(model, q[i, j]))
    assert_batch_equals_loop(
        bias_forces(model, q, dq, gravity=g, friction=mu),
        lambda i, j: bias_forces(model, q[i, j], dq[i, j], gravity=g, friction=mu),
    )
    assert_batch_equals_loop(
        forward_dynamics(model, q, dq, x, gravity=g, f_tip=f, friction=mu),
        lambda i, j: forward_dynamics(
            model, q[i, j], dq[i, j], x[i, j], gravity=g, f_tip=f, friction=mu
        ),
    )
    assert_batch_equals_loop(
        gravity_torques(model, q, g), lambda i, j: gravity_torques(model, q[i, j], g)
    )
    assert_batch_equals_loop(
        kinetic_energy(model, q, dq), lambda i, j: kinetic_energy(model, q[i, j], dq[i, j])
    )
    assert_batch_equals_loop(
        potential_energy(model, q, g), lambda i, j: potential_energy(model, q[i, j], g)
    )


@FEW_EXAMPLES
@given(batched_states())
def test_batched_gravity_and_tip_force_apply_per_state(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, dq, x = case
    rng = np.random.default_rng(0)
    g = rng.uniform(-10.0, 10.0, (*BATCH, 2))
    f = rng.uniform(-10.0, 10.0, (*BATCH, 2))
    assert_batch_equals_loop(
        rnea(model, q, dq, x, gravity=g, f_tip=f),
        lambda i, j: rnea(model, q[i, j], dq[i, j], x[i, j], gravity=g[i, j], f_tip=f[i, j]),
    )
    assert_batch_equals_loop(
        forward_dynamics(model, q, dq, x, gravity=g, f_tip=f),
        lambda i, j: forward_dynamics(
            model, q[i, j], dq[i, j], x[i, j], gravity=g[i, j], f_tip=f[i, j]
        ),
    )


@FEW_EXAMPLES
@given(batched_states())
def test_batched_kinematics_equal_a_loop_of_single_calls(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, dq, ddq = case
    assert_batch_equals_loop(tip_position(model, q), lambda i, j: tip_position(model, q[i, j]))
    assert_batch_equals_loop(jacobian(model, q), lambda i, j: jacobian(model, q[i, j]))
    assert_batch_equals_loop(
        jdot_qdot(model, q, dq), lambda i, j: jdot_qdot(model, q[i, j], dq[i, j])
    )
    batched = forward_kinematics(model, q, dq, ddq)
    singles = [
        [forward_kinematics(model, q[i, j], dq[i, j], ddq[i, j]) for j in range(BATCH[1])]
        for i in range(BATCH[0])
    ]

    def single_field(name: str) -> Callable[[int, int], ArrayLike]:
        return lambda i, j: getattr(singles[i][j], name)

    for field in (
        "angles",
        "joints",
        "tip",
        "coms",
        "jacobian",
        "joint_velocities",
        "tip_velocity",
        "com_velocities",
        "joint_accelerations",
        "tip_acceleration",
        "com_accelerations",
    ):
        assert_batch_equals_loop(getattr(batched, field), single_field(field))


# -- kinematics against finite differences -------------------------------------------
@EXAMPLES
@given(chains_and_states())
def test_jacobian_matches_central_differences_of_tip_position(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, _, _ = case
    numeric = numeric_gradient(lambda x: tip_position(model, x), q)
    np.testing.assert_allclose(jacobian(model, q), numeric, rtol=1e-6, atol=1e-7)


@EXAMPLES
@given(chains_and_states())
def test_jdot_qdot_matches_derivative_of_tip_velocity_along_the_motion(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    # Along q(t) = q + t q̇ (so q̈ = 0) the tip velocity is J(q(t)) q̇ and its rate J̇ q̇.
    model, q, dq, _ = case
    numeric = central_difference(lambda t: jacobian(model, q + t * dq) @ dq)
    np.testing.assert_allclose(jdot_qdot(model, q, dq), numeric, rtol=1e-6, atol=1e-6)


@EXAMPLES
@given(chains_and_states())
def test_forward_kinematics_rates_match_finite_differences_along_a_trajectory(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    # q(t) = q + q̇ t + ½ q̈ t²: positions differentiate to the velocities at t = 0, and
    # velocities (evaluated at q(t), q̇(t)) differentiate to the accelerations.
    model, q, dq, ddq = case

    def state(t: float) -> tuple[FloatArray, FloatArray]:
        return q + dq * t + 0.5 * ddq * t * t, dq + ddq * t

    def rate(field: str, *, with_velocity: bool) -> FloatArray:
        """Central difference along the trajectory of one `Kinematics` field."""

        def value(t: float) -> ArrayLike:
            q_t, dq_t = state(t)
            kinematics = forward_kinematics(model, q_t, dq_t if with_velocity else None)
            return getattr(kinematics, field)

        return central_difference(value)

    now = forward_kinematics(model, q, dq, ddq)
    for position, velocity, acceleration in (
        ("joints", "joint_velocities", "joint_accelerations"),
        ("tip", "tip_velocity", "tip_acceleration"),
        ("coms", "com_velocities", "com_accelerations"),
    ):
        numeric_velocity = rate(position, with_velocity=False)
        numeric_acceleration = rate(velocity, with_velocity=True)
        np.testing.assert_allclose(getattr(now, velocity), numeric_velocity, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(
            getattr(now, acceleration), numeric_acceleration, rtol=1e-6, atol=1e-6
        )
    np.testing.assert_allclose(
        now.tip_acceleration,
        jacobian(model, q) @ ddq + jdot_qdot(model, q, dq),
        rtol=1e-9,
        atol=1e-9,
    )
    np.testing.assert_allclose(now.tip_velocity, jacobian(model, q) @ dq, rtol=1e-9, atol=1e-9)


# -- the simulation loop -------------------------------------------------------------
class ZeroTorque(Controller):
    """Applies no torque: the arm moves freely."""

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        return np.zeros(skeleton.num_joints)


class NaNAfter(Controller):
    """Zero torque until step ``step``, then NaN."""

    def __init__(self, step: int) -> None:
        self.step = step
        self.calls = 0

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        self.calls += 1
        value = np.nan if self.calls > self.step else 0.0
        return np.full(skeleton.num_joints, value)


def three_link() -> ArmModel:
    """A three-link arm with COMs slightly off the link axes, limits ±45°, ±60°, ±30°."""
    return ArmModel.from_links(
        lengths=[1.0, 0.8, 0.6],
        masses=[1.0, 0.8, 0.5],
        inertias=[0.1, 0.05, 0.03],
        com=[[0.5, 0.05], [0.4, -0.05], [0.3, 0.02]],
        limits=np.deg2rad([[-45.0, 45.0], [-60.0, 60.0], [-30.0, 30.0]]),
    )


def free_motion(dt: float, gravity: ArrayLike, friction: ArrayLike = 0.0) -> StateLog:
    skeleton = Skeleton(three_link(), q=[0.3, 0.5, -0.4], dq=[1.0, -2.0, 1.5])
    return simulate_controlled(
        skeleton,
        ZeroTorque(),
        duration=2.0,
        dt=dt,
        gravity=gravity,
        enforce_limits=False,
        friction=friction,
    )


def mechanical_energy(log: StateLog, gravity: ArrayLike) -> FloatArray:
    model = three_link()
    return np.asarray(
        kinetic_energy(model, log["q"], log["dq"]) + potential_energy(model, log["q"], gravity)
    )


@pytest.mark.parametrize("gravity", [(0.0, 0.0), (0.0, -9.81)], ids=["no-gravity", "gravity"])
def test_energy_drift_in_free_motion_is_bounded_and_shrinks_with_dt(
    gravity: tuple[float, float],
) -> None:
    model = three_link()
    drifts = []
    for dt in (0.004, 0.002, 0.001):
        log = free_motion(dt, gravity)
        energy = mechanical_energy(log, gravity)
        # Relative to the largest kinetic energy of the motion: the potential's zero is arbitrary.
        scale = np.max(kinetic_energy(model, log["q"], log["dq"]))
        drifts.append(np.abs(energy - energy[0]).max() / scale)
    # Semi-implicit Euler is symplectic and first order: the energy error stays bounded
    # (no secular growth) and roughly halves with dt.
    assert drifts[-1] < 0.02
    for coarse, fine in itertools.pairwise(drifts):
        assert fine < 0.7 * coarse


@pytest.mark.parametrize(
    "friction", [0.05, 0.5, (0.2, 0.05, 0.5)], ids=["light", "heavy", "per-joint"]
)
def test_friction_makes_energy_decrease_monotonically(friction: float | tuple[float, ...]) -> None:
    # Without gravity: there the discrete (semi-implicit Euler) energy oscillates by
    # O(dt) around the true one, which light friction does not outweigh every step.
    energy = mechanical_energy(free_motion(0.002, (0.0, 0.0), friction), (0.0, 0.0))
    assert np.all(np.diff(energy) < 0.0)


@FEW_EXAMPLES
@given(
    st.lists(_floats(-6.0, 6.0), min_size=3, max_size=3),
    st.lists(_floats(-0.7, 0.7), min_size=3, max_size=3),
)
def test_enforced_limits_keep_every_frame_in_range_and_stop_clipped_joints(
    dq0: list[float], q0_fraction: list[float]
) -> None:
    model = three_link()
    lower, upper = model.limits[:, 0], model.limits[:, 1]
    skeleton = Skeleton(model, q=np.asarray(q0_fraction) * upper, dq=dq0)
    # The arm starts near horizontal and would hang straight down at rest, far past
    # joint 1's -45° stop, so gravity drives some joint into a stop within ~0.9 s
    # from any of these starts; 1.5 s leaves margin.
    log = simulate_controlled(
        skeleton, ZeroTorque(), duration=1.5, dt=0.002, gravity=(0.0, -9.81), enforce_limits=True
    )
    q, dq = log["q"], log["dq"]
    assert np.all((q >= lower) & (q <= upper))
    at_stop = (q == lower) | (q == upper)
    assert at_stop.any()
    assert np.all(dq[at_stop] == 0.0)


def test_non_finite_torque_raises_with_time_step_and_the_frames_so_far() -> None:
    skeleton = Skeleton(three_link(), q=[0.1, 0.2, 0.3])
    with pytest.raises(SimulationError) as caught:
        simulate_controlled(skeleton, NaNAfter(step=10), duration=1.0, dt=0.002)
    error = caught.value
    assert error.step == 10
    assert error.time == pytest.approx(0.02)
    assert "step 10" in str(error)
    assert "t = 0.02 s" in str(error)
    assert len(error.log) == 10
    np.testing.assert_allclose(error.log.time, 0.002 * np.arange(10))
    np.testing.assert_array_equal(error.log["q"][0], [0.1, 0.2, 0.3])


@EXAMPLES
@given(_floats(0.0, 0.3), _floats(0.001, 0.05))
def test_run_has_one_frame_per_step_plus_the_final_frame(duration: float, dt: float) -> None:
    log = simulate_controlled(Skeleton(three_link()), ZeroTorque(), duration=duration, dt=dt)
    steps = round(duration / dt)
    assert len(log) == steps + 1
    np.testing.assert_allclose(log.time, dt * np.arange(steps + 1), rtol=1e-12, atol=1e-15)


def test_simulate_controlled_leaves_the_callers_skeleton_untouched() -> None:
    skeleton = Skeleton(three_link(), q=[0.3, -0.2, 0.1], dq=[1.0, -2.0, 0.5])
    q_before, dq_before = skeleton.q.copy(), skeleton.dq.copy()
    tip_before = skeleton.tip.copy()
    log = simulate_controlled(skeleton, ZeroTorque(), duration=0.2, dt=0.002, gravity=GRAVITY)
    assert not np.array_equal(log["q"][-1], q_before)  # the copy did move
    np.testing.assert_array_equal(skeleton.q, q_before)
    np.testing.assert_array_equal(skeleton.dq, dq_before)
    np.testing.assert_array_equal(skeleton.tip, tip_before)
