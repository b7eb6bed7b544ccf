"""skelarm's dynamics against Pinocchio (rnea / crba / aba) on random planar chains.

The chains have 1–12 links, a random base link, and COMs off the link axis so every
term of the planar recursions (including the cross-axis COM offset) is exercised.
SPEC §5: agreement to 1e-9.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from skelarm.dynamics import (
    bias_forces,
    forward_dynamics,
    gravity_torques,
    mass_matrix,
    rnea,
)
from skelarm.kinematics import jacobian, tip_position
from skelarm.model import ArmModel
from skelarm.testing import missing_tool

try:
    import pinocchio as pin
except ImportError:
    missing_tool("Pinocchio (the dynamics oracle) is not installed")

FloatArray = NDArray[np.float64]
SPEC_TOLERANCE = 1e-9  # SPEC §5: agreement with Pinocchio to 1e-9
STATES_PER_CHAIN = 6
CHAIN_CASES = [(n, seed) for n in range(1, 13) for seed in (0, 1)]


def _load_helper() -> ModuleType:
    # Test directories are not packages (pytest runs in importlib mode), so the shared
    # Pinocchio builder is loaded by path; the benchmark script does the same.
    path = Path(__file__).with_name("pinocchio_chain.py")
    spec = importlib.util.spec_from_file_location("skelarm_tests_pinocchio_chain", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


chain_helper = _load_helper()


def assert_matches(actual: ArrayLike, expected: ArrayLike) -> None:
    """Agreement to the spec's tolerance (relative, with the same absolute floor)."""
    np.testing.assert_allclose(
        np.asarray(actual), np.asarray(expected), rtol=SPEC_TOLERANCE, atol=SPEC_TOLERANCE
    )


def random_chain(rng: np.random.Generator, n: int) -> ArmModel:
    """A random chain whose COMs sit off the link axis (|cy| ≥ 0.05 m)."""
    lengths = rng.uniform(0.1, 1.5, n)
    cx = lengths * rng.uniform(-0.3, 1.3, n)
    cy = rng.choice([-1.0, 1.0], n) * rng.uniform(0.05, 0.4, n)
    return ArmModel.from_links(
        lengths=lengths,
        masses=rng.uniform(0.1, 3.0, n),
        inertias=rng.uniform(0.001, 0.5, n),
        com=np.column_stack([cx, cy]),
        base_length=rng.uniform(0.0, 1.5),
    )


def random_gravity(rng: np.random.Generator) -> FloatArray:
    """A gravity vector of Earth's magnitude in a random in-plane direction."""
    angle = rng.uniform(-np.pi, np.pi)
    return 9.81 * np.array([np.cos(angle), np.sin(angle)])


def random_state(rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(q, q̇, q̈ or τ) with angles over the full circle and brisk rates."""
    return rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-5.0, 5.0, n)


@pytest.fixture(params=CHAIN_CASES, ids=[f"n{n}-seed{s}" for n, s in CHAIN_CASES])
def case(request: pytest.FixtureRequest) -> tuple[np.random.Generator, ArmModel]:
    n, seed = request.param
    rng = np.random.default_rng(1000 * n + seed)
    return rng, random_chain(rng, n)


@pytest.mark.parametrize("with_gravity", [False, True], ids=["no-gravity", "gravity"])
def test_rnea_matches_pinocchio_rnea(
    case: tuple[np.random.Generator, ArmModel], with_gravity: bool
) -> None:
    rng, model = case
    # None (not a zero vector) so the gravity-free fast path is the one compared.
    gravity = random_gravity(rng) if with_gravity else None
    chain = chain_helper.planar_chain(model, (0.0, 0.0) if gravity is None else gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, ddq = random_state(rng, model.num_joints)
        expected = pin.rnea(chain, data, q, dq, ddq)
        assert_matches(rnea(model, q, dq, ddq, gravity=gravity), expected)


def test_rnea_with_tip_force_matches_pinocchio_rnea_with_fext(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    rng, model = case
    gravity = random_gravity(rng)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, ddq = random_state(rng, model.num_joints)
        f_tip = rng.uniform(-10.0, 10.0, 2)
        expected = pin.rnea(chain, data, q, dq, ddq, chain_helper.tip_force(chain, data, q, f_tip))
        assert_matches(rnea(model, q, dq, ddq, gravity=gravity, f_tip=f_tip), expected)


def test_tip_force_enters_rnea_as_minus_jacobian_transpose_times_force(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    # Independent of the fext construction: Pinocchio's own tip-frame Jacobian
    # (world-aligned axes) maps the planar force to joint torques.
    rng, model = case
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, ddq = random_state(rng, model.num_joints)
        f_tip = rng.uniform(-10.0, 10.0, 2)
        frame_jacobian = chain_helper.tip_frame_jacobian(chain, data, q)
        expected = pin.rnea(chain, data, q, dq, ddq) - frame_jacobian.T @ f_tip
        assert_matches(rnea(model, q, dq, ddq, f_tip=f_tip), expected)


def test_mass_matrix_matches_symmetrised_pinocchio_crba(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    rng, model = case
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, _, _ = random_state(rng, model.num_joints)
        expected = chain_helper.full_mass_matrix(chain, data, q)
        assert_matches(mass_matrix(model, q), expected)


@pytest.mark.parametrize("with_gravity", [False, True], ids=["no-gravity", "gravity"])
def test_forward_dynamics_matches_pinocchio_aba(
    case: tuple[np.random.Generator, ArmModel], with_gravity: bool
) -> None:
    rng, model = case
    # None (not a zero vector) so the gravity-free fast path is the one compared.
    gravity = random_gravity(rng) if with_gravity else None
    chain = chain_helper.planar_chain(model, (0.0, 0.0) if gravity is None else gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, tau = random_state(rng, model.num_joints)
        expected = pin.aba(chain, data, q, dq, tau)
        assert_matches(forward_dynamics(model, q, dq, tau, gravity=gravity), expected)


def test_forward_dynamics_with_tip_force_matches_pinocchio_aba_with_fext(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    rng, model = case
    gravity = random_gravity(rng)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, tau = random_state(rng, model.num_joints)
        f_tip = rng.uniform(-10.0, 10.0, 2)
        expected = pin.aba(chain, data, q, dq, tau, chain_helper.tip_force(chain, data, q, f_tip))
        assert_matches(forward_dynamics(model, q, dq, tau, gravity=gravity, f_tip=f_tip), expected)


def test_bias_forces_match_pinocchio_nonlinear_effects(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    rng, model = case
    gravity = random_gravity(rng)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, dq, _ = random_state(rng, model.num_joints)
        expected = pin.nonLinearEffects(chain, data, q, dq)
        assert_matches(bias_forces(model, q, dq, gravity=gravity), expected)


def test_gravity_torques_match_pinocchio_generalized_gravity(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    rng, model = case
    gravity = random_gravity(rng)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, _, _ = random_state(rng, model.num_joints)
        expected = pin.computeGeneralizedGravity(chain, data, q)
        assert_matches(gravity_torques(model, q, gravity), expected)


def test_batched_rnea_matches_pinocchio_per_state() -> None:
    # The batch path runs a different compiled entry point; pin it to the oracle too.
    rng = np.random.default_rng(7)
    model = random_chain(rng, 4)
    gravity = random_gravity(rng)
    chain = chain_helper.planar_chain(model, gravity)
    data = chain.createData()
    q, dq, ddq = (rng.uniform(-3.0, 3.0, (3, 5, 4)) for _ in range(3))
    expected = np.array(
        [[pin.rnea(chain, data, q[i, j], dq[i, j], ddq[i, j]) for j in range(5)] for i in range(3)]
    )
    assert_matches(rnea(model, q, dq, ddq, gravity=gravity), expected)


def test_tip_position_and_jacobian_match_pinocchio_tip_frame(
    case: tuple[np.random.Generator, ArmModel],
) -> None:
    # Pins the geometry conventions the dynamics comparison relies on, base link included.
    rng, model = case
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    for _ in range(STATES_PER_CHAIN):
        q, _, _ = random_state(rng, model.num_joints)
        pin.framesForwardKinematics(chain, data, q)
        tip_id = chain.getFrameId(chain_helper.TIP_FRAME)
        assert_matches(tip_position(model, q), data.oMf[tip_id].translation[:2])
        frame_jacobian = chain_helper.tip_frame_jacobian(chain, data, q)
        assert_matches(jacobian(model, q), frame_jacobian)


def test_batched_tip_position_matches_pinocchio_per_state() -> None:
    # A stack of states (a log's q, say) takes the numpy path, not the per-state kernel.
    rng = np.random.default_rng(11)
    model = random_chain(rng, 3)
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    tip_id = chain.getFrameId(chain_helper.TIP_FRAME)
    q = rng.uniform(-3.0, 3.0, (4, 6, 3))
    expected = np.empty((4, 6, 2))
    for i in range(4):
        for j in range(6):
            pin.framesForwardKinematics(chain, data, q[i, j])
            expected[i, j] = data.oMf[tip_id].translation[:2]
    assert_matches(tip_position(model, q), expected)
