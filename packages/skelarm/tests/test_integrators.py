"""The plant step options: RK4, and joint limits as unilateral constraints.

Oracles independent of the kernels under test: Pinocchio's M (crba) and h (rnea) in a
brute-force KKT solve over every set of held joints (the complementarity problem has
exactly one solution, so the one consistent set is the answer), energy conservation
of a passive arm, and the physical facts a stop must respect (no joint past it, no
energy from an impact, no pulling).
"""

from __future__ import annotations

import importlib.util
import itertools
import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from skelarm import (
    ConfigError,
    Registry,
    Simulation,
    StateLog,
    compare_logs,
    export_scenario_toml,
    load_scenario,
    rerun_log,
    run_scenario,
    scenario_from_config,
)
from skelarm.control import Controller
from skelarm.dynamics import kinetic_energy, mass_matrix
from skelarm.integrators import (
    CLAMP,
    CONSTRAINT,
    NO_LIMITS,
    RK4,
    SEMI_IMPLICIT_EULER,
    constrained_forward_dynamics,
    impact,
    plant_step,
)
from skelarm.kernels import step_into
from skelarm.kinematics import tip_position
from skelarm.model import ArmModel, Skeleton

FloatArray = NDArray[np.float64]
ZERO2 = np.zeros(2)
EXAMPLES = settings(max_examples=40, deadline=None)
ROOT = Path(__file__).resolve().parents[3]


def _pinocchio_helper() -> ModuleType:
    path = Path(__file__).with_name("pinocchio_chain.py")
    spec = importlib.util.spec_from_file_location("skelarm_tests_pinocchio_chain", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_steps(
    model: ArmModel,
    q: FloatArray,
    dq: FloatArray,
    steps: int,
    *,
    integrator: int,
    limits: int,
    dt: float = 0.002,
    tau: FloatArray | None = None,
    force: Any = None,
) -> tuple[FloatArray, FloatArray]:
    """Frames (steps + 1, n) of q and q̇ from repeated `plant_step` calls."""
    n = model.num_joints
    tau = np.zeros(n) if tau is None else tau
    qs, dqs = [q.copy()], [dq.copy()]
    q, dq = q.copy(), dq.copy()
    for _ in range(steps):
        q_out, dq_out = np.empty(n), np.empty(n)
        f = ZERO2 if force is None else force(q)
        plant_step(
            model.packed, q, dq, tau, dt, ZERO2, f, np.zeros(n), integrator, limits, q_out, dq_out
        )
        q, dq = q_out, dq_out
        qs.append(q)
        dqs.append(dq)
    return np.array(qs), np.array(dqs)


def energies(model: ArmModel, qs: FloatArray, dqs: FloatArray) -> FloatArray:
    return np.array([kinetic_energy(model, q, dq) for q, dq in zip(qs, dqs, strict=True)])


# -- strategies -----------------------------------------------------------------------
def _floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False, allow_subnormal=False)


@st.composite
def limited_arms(draw: st.DrawFn, max_links: int = 5) -> ArmModel:
    """Random chains with joint limits somewhere inside (−π, π)."""
    n = draw(st.integers(2, max_links))

    def per_link(low: float, high: float) -> list[float]:
        return draw(st.lists(_floats(low, high), min_size=n, max_size=n))

    lengths = np.array(per_link(0.2, 1.0))
    lower = np.array(per_link(-2.5, -0.05))
    upper = np.array(per_link(0.05, 2.5))
    return ArmModel.from_links(
        lengths=lengths,
        masses=per_link(0.2, 2.0),
        inertias=per_link(0.01, 0.2),
        com=np.column_stack([lengths * np.array(per_link(0.2, 0.8)), per_link(-0.05, 0.05)]),
        limits=np.column_stack([lower, upper]),
    )


@st.composite
def states_at_stops(draw: st.DrawFn) -> tuple[ArmModel, FloatArray, FloatArray, FloatArray]:
    """An arm, a pose with at least one joint exactly on a stop, q̇ and τ."""
    model = draw(limited_arms())
    n = model.num_joints
    lower, upper = model.limits[:, 0], model.limits[:, 1]
    fractions = np.array(draw(st.lists(_floats(0.0, 1.0), min_size=n, max_size=n)))
    # lower + 1.0·(upper − lower) can round an ulp past upper: a start outside the limits.
    q = np.minimum(lower + fractions * (upper - lower), upper)
    on_stop = draw(st.lists(st.sampled_from([0, 1, 2]), min_size=n, max_size=n))
    on_stop[draw(st.integers(0, n - 1))] = draw(st.sampled_from([1, 2]))
    for i, where in enumerate(on_stop):
        if where:
            q[i] = lower[i] if where == 1 else upper[i]
    dq = np.array(draw(st.lists(_floats(-3.0, 3.0), min_size=n, max_size=n)))
    tau = np.array(draw(st.lists(_floats(-5.0, 5.0), min_size=n, max_size=n)))
    return model, q, dq, tau


def stop_sides(model: ArmModel, q: FloatArray) -> FloatArray:
    """+1 at a lower stop, −1 at an upper stop, 0 elsewhere."""
    return np.where(q <= model.limits[:, 0], 1.0, np.where(q >= model.limits[:, 1], -1.0, 0.0))


def kkt_oracle(
    M: FloatArray, b: FloatArray, sides: FloatArray, candidates: list[int]
) -> tuple[FloatArray, list[int]]:
    """The x of M x = b + r over every held set A ⊆ candidates (x_A = 0 by a Lagrange
    multiplier r_A): the one set whose r pushes and whose free candidates do not move
    into their stops. Plain numpy, no pivoting."""
    n = b.shape[0]
    consistent = []
    for size in range(len(candidates) + 1):
        for held in itertools.combinations(candidates, size):
            S = np.zeros((len(held), n))
            for row, j in enumerate(held):
                S[row, j] = 1.0
            K = np.block([[M, -S.T], [S, np.zeros((len(held), len(held)))]])
            solution = np.linalg.solve(K, np.concatenate([b, np.zeros(len(held))]))
            x, r = solution[:n], solution[n:]
            pushes = all(sides[j] * r[row] >= -1e-9 for row, j in enumerate(held))
            free_ok = all(sides[j] * x[j] >= -1e-9 for j in candidates if j not in held)
            if pushes and free_ok:
                consistent.append((x, list(held)))
    assert consistent, "the complementarity problem has a solution for positive definite M"
    return consistent[0]


# -- defaults are today's step ----------------------------------------------------------
def test_default_codes_are_exactly_the_semi_implicit_euler_hard_stop_step() -> None:
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0], [0.4, 0]])
    q, dq, tau = np.array([3.1, 1.0]), np.array([40.0, -3.0]), np.array([2.0, -1.0])
    for limits, enforce in ((CLAMP, True), (NO_LIMITS, False)):
        expected_q, expected_dq = np.empty(2), np.empty(2)
        step_into(
            model.packed,
            q,
            dq,
            tau,
            0.01,
            ZERO2,
            ZERO2,
            np.zeros(2),
            enforce,
            expected_q,
            expected_dq,
        )
        got_q, got_dq = np.empty(2), np.empty(2)
        plant_step(
            model.packed,
            q,
            dq,
            tau,
            0.01,
            ZERO2,
            ZERO2,
            np.zeros(2),
            SEMI_IMPLICIT_EULER,
            limits,
            got_q,
            got_dq,
        )
        assert got_q.tobytes() == expected_q.tobytes() and got_dq.tobytes() == expected_dq.tobytes()


@pytest.mark.parametrize("integrator", [SEMI_IMPLICIT_EULER, RK4])
def test_constraint_runs_are_bit_identical_to_clamp_runs_until_a_stop_is_touched(
    integrator: int,
) -> None:
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0], [0.4, 0]])
    q0, dq0 = np.array([0.3, 1.0]), np.array([1.0, -1.0])
    clamp = run_steps(model, q0, dq0, 500, integrator=integrator, limits=CLAMP)
    constraint = run_steps(model, q0, dq0, 500, integrator=integrator, limits=CONSTRAINT)
    assert np.all(np.abs(clamp[0]) < np.pi - 0.1)  # no stop touched
    assert clamp[0].tobytes() == constraint[0].tobytes()
    assert clamp[1].tobytes() == constraint[1].tobytes()


# -- RK4 --------------------------------------------------------------------------------
def test_rk4_keeps_a_passive_two_link_arms_energy_where_semi_implicit_euler_drifts() -> None:
    # The seed reach arm, no friction, no gravity, no limits, 5 s at dt = 2 ms.
    model = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], com=[[0.5, 0], [0.4, 0]])
    q0, dq0 = np.array([0.3, 1.0]), np.array([6.5, -6.5])
    initial = kinetic_energy(model, q0, dq0)
    drift = {}
    for integrator in (SEMI_IMPLICIT_EULER, RK4):
        qs, dqs = run_steps(model, q0, dq0, 2500, integrator=integrator, limits=NO_LIMITS)
        drift[integrator] = np.max(np.abs(energies(model, qs, dqs) - initial)) / initial
    assert drift[RK4] < 1e-6
    assert drift[SEMI_IMPLICIT_EULER] > 0.1  # ~16 %: the check above can fail


def test_rk4_converges_at_fourth_order() -> None:
    model = ArmModel.from_links([1.0, 0.8, 0.5], [1.0, 0.8, 0.4], [0.1, 0.05, 0.02])
    q0, dq0, tau = (
        np.array([0.3, 1.0, -0.5]),
        np.array([2.0, -1.0, 3.0]),
        np.array([1.0, 0.5, -0.2]),
    )
    fine = run_steps(model, q0, dq0, 1600, integrator=RK4, limits=NO_LIMITS, dt=0.5 / 1600, tau=tau)
    errors = []
    for steps in (25, 50):
        qs, _ = run_steps(
            model, q0, dq0, steps, integrator=RK4, limits=NO_LIMITS, dt=0.5 / steps, tau=tau
        )
        errors.append(np.max(np.abs(qs[-1] - fine[0][-1])))
    assert 12.0 < errors[0] / errors[1] < 20.0  # 2⁴ = 16 when halving dt


# -- constraint limits: the dynamics ------------------------------------------------------
@EXAMPLES
@given(states_at_stops())
def test_constrained_accelerations_match_a_kkt_solve_with_pinocchios_dynamics(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    pin = pytest.importorskip("pinocchio")
    chain_helper = _pinocchio_helper()
    model, q, dq, tau = case
    sides = stop_sides(model, q)
    dq = np.where(sides != 0, 0.0, dq)  # resting on the stops
    chain = chain_helper.planar_chain(model)
    data = chain.createData()
    M = chain_helper.full_mass_matrix(chain, data, q)
    h = pin.rnea(chain, data, q, dq, np.zeros_like(q))
    candidates = [j for j in range(model.num_joints) if sides[j] != 0]
    expected, _ = kkt_oracle(M, tau - h, sides, candidates)
    ddq = np.empty(model.num_joints)
    constrained_forward_dynamics(
        model.packed, q, dq, tau, ZERO2, ZERO2, np.zeros(model.num_joints), ddq
    )
    np.testing.assert_allclose(ddq, expected, rtol=1e-9, atol=1e-9)


@EXAMPLES
@given(states_at_stops())
def test_an_impact_is_the_inelastic_impulse_and_never_adds_kinetic_energy(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
) -> None:
    model, q, dq, _ = case
    sides = stop_sides(model, q)
    M = mass_matrix(model, q)
    after = dq.copy()
    hit = impact(model.packed, q, after)
    assert hit == bool(np.any(sides * dq < 0))
    if not hit:
        assert after.tobytes() == dq.tobytes()
        return
    candidates = [j for j in range(model.num_joints) if sides[j] != 0]
    expected, _ = kkt_oracle(M, M @ dq, sides, candidates)
    np.testing.assert_allclose(after, expected, rtol=1e-9, atol=1e-9)
    assert np.all(sides * after >= -1e-12)  # nothing moves into a stop
    impulse = M @ (after - dq)
    assert np.all(sides * impulse >= -1e-9)  # the stop only pushes
    assert kinetic_energy(model, q, after) <= kinetic_energy(model, q, dq) * (1 + 1e-12)


def test_zeroing_one_velocity_can_add_kinetic_energy_but_the_impulse_cannot() -> None:
    # Coupled joints moving against each other: zeroing joint 2's velocity (clamp)
    # frees energy the coupling was holding. The case the constraint model exists for.
    model = ArmModel.from_links(
        [1.0, 1.0],
        [1.0, 1.0],
        [0.01, 0.01],
        com=[[0.5, 0], [0.5, 0]],
        limits=[[-3.0, 3.0], [-0.5, 0.5]],
    )
    q = np.array([0.0, 0.5])
    dq = np.array([-2.0, 1.0])
    before = kinetic_energy(model, q, dq)
    clamped = kinetic_energy(model, q, np.array([dq[0], 0.0]))
    after = dq.copy()
    impact(model.packed, q, after)
    assert clamped > before
    assert kinetic_energy(model, q, after) < before


@settings(max_examples=25, deadline=None)
@given(limited_arms(max_links=4), st.data())
def test_under_zero_torque_kinetic_energy_never_rises_at_a_stop(
    arm: ArmModel, data: st.DataObject
) -> None:
    n = arm.num_joints
    lower, upper = arm.limits[:, 0], arm.limits[:, 1]
    fractions = np.array(data.draw(st.lists(_floats(0.05, 0.95), min_size=n, max_size=n)))
    q0 = lower + fractions * (upper - lower)
    dq0 = np.array(data.draw(st.lists(_floats(-4.0, 4.0), min_size=n, max_size=n)))
    qs, dqs = run_steps(arm, q0, dq0, 400, integrator=RK4, limits=CONSTRAINT)
    energy = energies(arm, qs, dqs)
    at_stop = np.any((qs <= lower) | (qs >= upper), axis=1)
    rises = (energy[1:] - energy[:-1]) / max(energy[0], 1e-12)
    # RK4 alone errs by ~1e-6 per step on these brisk random arms; a stop adds nothing.
    assert np.all(rises[at_stop[1:] | at_stop[:-1]] <= 1e-5)
    assert np.all((qs >= lower) & (qs <= upper))


def _four_unit_links(upper: float) -> ArmModel:
    lengths = np.ones(4)
    return ArmModel.from_links(
        lengths=lengths,
        masses=np.ones(4),
        inertias=np.full(4, 0.125),
        com=np.column_stack([0.5 * lengths, np.zeros(4)]),
        limits=[[-2.2528914226679606, upper], [-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]],
    )


# Hypothesis found this start (random seeds, not the derandomized CI profile): joint 1's
# fraction 1.0 of its range gave q = lower + (upper − lower) = 2.0000000000000004, one ulp
# past its upper stop, so frame 0 was outside whatever the step did. The strategy now
# starts inside; the start is this arm resting on every stop.
_ROUNDED_START = (
    _four_unit_links(2.0),
    np.array([2.0, -1.0, -1.0, -1.0]),
    np.zeros(4),
    np.zeros(4),
)


@settings(max_examples=30, deadline=None)
@given(
    states_at_stops(),
    st.sampled_from([SEMI_IMPLICIT_EULER, RK4]),
    st.sampled_from([CLAMP, CONSTRAINT]),
)
@example(_ROUNDED_START, SEMI_IMPLICIT_EULER, CONSTRAINT)
@example(_ROUNDED_START, RK4, CONSTRAINT)
def test_q_stays_inside_the_limits_every_frame(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray], integrator: int, limits: int
) -> None:
    model, q, dq, tau = case
    qs, dqs = run_steps(
        model, q, dq * 5.0, 150, integrator=integrator, limits=limits, tau=tau * 4.0
    )
    assert np.all(np.isfinite(qs)) and np.all(np.isfinite(dqs))
    assert np.all((qs >= model.limits[:, 0]) & (qs <= model.limits[:, 1]))


@settings(max_examples=30, deadline=None)
@given(
    states_at_stops(),
    st.sampled_from([SEMI_IMPLICIT_EULER, RK4]),
    st.sampled_from([CLAMP, CONSTRAINT]),
    st.sampled_from([-1, 1]),
)
def test_a_start_an_ulp_past_a_stop_is_back_inside_after_one_step(
    case: tuple[ArmModel, FloatArray, FloatArray, FloatArray],
    integrator: int,
    limits: int,
    side: int,
) -> None:
    # The rounding above, on purpose: every plant step puts q back inside the limits.
    model, q, dq, tau = case
    joint = 0
    stop = model.limits[joint, 0 if side < 0 else 1]
    q = q.copy()
    q[joint] = np.nextafter(stop, side * np.inf)
    qs, dqs = run_steps(model, q, dq, 1, integrator=integrator, limits=limits, tau=tau)
    assert np.all(np.isfinite(qs[1])) and np.all(np.isfinite(dqs[1]))
    assert np.all((qs[1] >= model.limits[:, 0]) & (qs[1] <= model.limits[:, 1]))


# -- the sandbox case: a four-joint arm pulled 710 N away from a stop --------------------
def test_a_four_joint_arm_pulled_away_from_a_stop_leaves_it_with_constraint_limits() -> None:
    # The arm of examples/reach_four_joint.toml, joint 3 on its upper stop (80°) and
    # joint 4 on its lower one (−30°); the sandbox's drag spring (300 N/m) pulls the tip
    # with 710 N. Held on joint 4, the arm's motion pulls joint 3 off its stop (the KKT
    # oracle says so); the clamp decides from the unconstrained dynamics, where joint 4
    # would move too, and keeps joint 3 pinned.
    model = Skeleton.from_toml(ROOT / "examples" / "reach_four_joint.toml").model
    q0 = np.deg2rad([100.0, 52.0, 80.0, -30.0])
    direction = np.deg2rad(102.0)
    pull = 710.0 * np.array([np.cos(direction), np.sin(direction)])
    anchor = tip_position(model, q0) + pull / 300.0

    def spring(q: FloatArray) -> FloatArray:
        return 300.0 * (anchor - tip_position(model, q))

    clamp, _ = run_steps(
        model, q0, np.zeros(4), 100, integrator=SEMI_IMPLICIT_EULER, limits=CLAMP, force=spring
    )
    held, _ = run_steps(
        model, q0, np.zeros(4), 100, integrator=SEMI_IMPLICIT_EULER, limits=CONSTRAINT, force=spring
    )
    upper = model.limits[2, 1]
    assert np.all(clamp[:, 2] == upper)  # today: locked against the stop for 0.2 s
    assert held[1, 2] < upper  # leaves on the first step
    assert held[-1, 2] < upper - 0.5
    sim = Simulation(Skeleton(model, q0), _ZeroTorque(4), limits="constraint")
    sim.step(spring(q0))
    assert sim.skeleton.q[2] == held[1, 2]  # the loop the GUI drives takes the same step


class _ZeroTorque(Controller):
    def __init__(self, n: int) -> None:
        self.n = n

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        return np.zeros(self.n)


# -- scenarios: keys, errors, metadata, re-runs ------------------------------------------
def _limited_config(make_config: Any, **simulator: Any) -> dict[str, Any]:
    """The test plugin's PD scenario driven into tight joint limits."""
    config = make_config(
        task={"type": "goal_pose", "goal": [60.0, 70.0], "duration": 0.4, "target": [0.3, 0.2]},
        controller={"type": "pd_test", "kp": 60.0, "kd": 2.0},
    )
    config["skeleton"]["link"][0]["limits"] = [-20.0, 30.0]
    config["skeleton"]["link"][1]["limits"] = [-40.0, 35.0]
    config["simulator"] = simulator
    return config


@pytest.mark.parametrize(
    "options",
    [
        {"integrator": "rk4"},
        {"limits": "constraint"},
        {"integrator": "rk4", "limits": "constraint"},
    ],
    ids=["rk4", "constraint", "both"],
)
def test_each_option_reruns_and_exports_bit_for_bit(
    plugin_registry: Registry, make_config: Any, tmp_path: Path, options: dict[str, str]
) -> None:
    scenario = scenario_from_config(_limited_config(make_config, **options))
    log = run_scenario(scenario)
    run = log.extra["run"]
    assert run["integrator"] == options.get("integrator", "semi_implicit_euler")
    assert run["limits"] == options.get("limits", "clamp")
    assert np.any(log["q"] >= np.deg2rad(30.0) - 1e-12)  # the run does reach a stop
    assert compare_logs(log, rerun_log(StateLog.load(log.save(tmp_path / "run.sklog.npz")))) == []
    exported = export_scenario_toml(log, tmp_path / "exported.toml")
    again = run_scenario(load_scenario(exported))
    assert compare_logs(log, again) == []
    default = run_scenario(scenario_from_config(_limited_config(make_config)))
    assert compare_logs(log, default) != []  # the option changed the run


def test_run_keywords_override_the_simulator_table(
    plugin_registry: Registry, make_config: Any
) -> None:
    scenario = scenario_from_config(_limited_config(make_config, limits="constraint"))
    log = run_scenario(scenario, integrator="rk4", limits="clamp")
    assert (log.extra["run"]["integrator"], log.extra["run"]["limits"]) == ("rk4", "clamp")
    same = run_scenario(scenario_from_config(_limited_config(make_config, integrator="rk4")))
    assert compare_logs(log, same) == []


def test_default_runs_record_the_defaults_and_export_without_the_new_keys(
    plugin_registry: Registry, make_config: Any, tmp_path: Path
) -> None:
    log = run_scenario(scenario_from_config(_limited_config(make_config)))
    assert (log.extra["run"]["integrator"], log.extra["run"]["limits"]) == (
        "semi_implicit_euler",
        "clamp",
    )
    exported = tomllib.loads(export_scenario_toml(log, tmp_path / "exported.toml").read_text())
    assert "integrator" not in exported["simulator"] and "limits" not in exported["simulator"]


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        (
            "integrator",
            "euler",
            "[simulator].integrator must be one of 'semi_implicit_euler', 'rk4', got 'euler' (str)",
        ),
        (
            "limits",
            "soft",
            "[simulator].limits must be one of 'clamp', 'constraint', got 'soft' (str)",
        ),
        ("limits", 1, "[simulator].limits must be one of 'clamp', 'constraint', got 1 (int)"),
    ],
)
def test_bad_option_values_are_config_errors_naming_the_key(
    plugin_registry: Registry, make_config: Any, key: str, value: Any, message: str
) -> None:
    with pytest.raises(ConfigError) as error:
        scenario_from_config(_limited_config(make_config, **{key: value}), source="arm.toml")
    assert str(error.value) == f"arm.toml: {message}"
