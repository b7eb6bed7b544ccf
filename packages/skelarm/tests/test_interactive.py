"""skelarm.interactive: a push on a link as Jₚᵀ F (checked against finite differences of
the point's position), and interactive logs replayed by rerun_log — a hostile retarget
list is refused with its key path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skelarm import ArmModel, ConfigError, Simulation, Skeleton, forward_kinematics
from skelarm.interactive import point_force_torque, retargets_of
from skelarm.recording import StateLog

MODEL = ArmModel.from_links(
    lengths=[0.6, 0.5, 0.4],
    masses=[1.0, 0.8, 0.5],
    inertias=[0.05, 0.03, 0.01],
    com=[[0.3, 0.02], [0.25, 0.0], [0.2, -0.01]],
    base_length=0.1,
)


def _point(model: ArmModel, q: np.ndarray, link: int, s: float) -> np.ndarray:
    kin = forward_kinematics(model, q)
    angle = kin.angles[link]
    return kin.joints[link] + s * np.array([np.cos(angle), np.sin(angle)])


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    link=st.integers(0, 2),
    fraction=st.floats(0.0, 1.0),
    force=st.lists(st.floats(-50.0, 50.0), min_size=2, max_size=2),
)
def test_point_force_torque_is_the_virtual_work_of_the_force(q, link, fraction, force):
    model = MODEL
    q = np.array(q)
    s = fraction * float(model.lengths[link])
    tau = point_force_torque(model, q, link, s, force)
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        dp = (_point(model, q + e, link, s) - _point(model, q - e, link, s)) / (2 * h)
        assert tau[j] == pytest.approx(float(np.dot(force, dp)), abs=1e-6)


def test_a_push_at_the_tip_as_a_joint_torque_moves_the_plant_like_the_tip_force():
    from skelarm import Controller

    class Zero(Controller):
        def control(self, t, skeleton):
            return np.zeros(3)

    sk = Skeleton(MODEL, q=[0.3, 0.5, -0.2])
    force = np.array([3.0, -2.0])
    a = Simulation(sk, Zero(), record_external_torque=True)
    b = Simulation(sk, Zero(), record_external_force=True)
    for _ in range(50):
        tau = point_force_torque(MODEL, a.skeleton.q, 2, float(MODEL.lengths[2]), force)
        a.step(None, tau)
        b.step(force)
    np.testing.assert_allclose(a.skeleton.q, b.skeleton.q, atol=1e-10)
    assert a.log.info("tau_ext").unit == "N·m" and a.log["tau_ext"].shape == (50, 3)


@pytest.mark.parametrize(
    "entries",
    [
        [{"step": 0, "target": 1}],
        [{"step": 10**9, "target": 1}],
        [{"step": 5, "target": 7}],
        [{"step": 5, "target": True}],
        [{"step": 8, "target": 1}, {"step": 4, "target": 0}],
        ["nonsense"],
        # the older [time, target] form with a time that is not a finite number
        [["abc", 1]],
        [[float("inf"), 1]],
        [[float("nan"), 1]],
        [[10**400, 1]],
        [[True, 1]],
    ],
)
def test_a_hostile_retarget_list_is_refused_with_its_key_path(entries):
    log = StateLog(extra={"run": {"dt": 0.002, "interactive": {"retargets": entries}}})
    with pytest.raises(ConfigError, match=r"run.*interactive.*retargets"):
        retargets_of(log, steps=100, targets=3)
