"""The IK reference's joint-acceleration term on a 3-joint arm (one redundant joint).

Two-joint arms have no null space and the four-joint test arm has two redundant joints;
a three-joint arm is the case a wrong index or a dropped null-space term of d(J⁺)/dt
slipped through (issue 18 item 12). Checked against finite differences and forward
kinematics (independent oracles), not against the code under test.
"""

from __future__ import annotations

import numpy as np

from skelarm import ArmModel, Skeleton, forward_kinematics
from skelarm_tasks_reaching.reference import (
    joint_reference_from_tip_path,
    reference_grid,
    straight_line_path,
)

DT = 0.002


def test_three_joint_reference_accelerations_are_the_derivatives_of_its_rates() -> None:
    model = ArmModel.from_links([0.5, 0.4, 0.3], [1.0, 0.8, 0.5], [0.03, 0.02, 0.01])
    skeleton = Skeleton(model, np.deg2rad([15.0, 45.0, 30.0]))
    times = reference_grid(2.0, DT)
    p, dp, ddp = straight_line_path(skeleton.tip, [0.35, 0.8], times, 2.0, "minimum_jerk")
    ref = joint_reference_from_tip_path(skeleton, times, p, dp, ddp)
    q, dq, ddq = ref.q, ref.rate, ref.accel
    assert q.shape == (len(times), 3)
    # Central differences are O(dt²) accurate; a q̈ missing the null-space term is not.
    np.testing.assert_allclose(dq[1:-1], (q[2:] - q[:-2]) / (2 * DT), atol=2e-5)
    np.testing.assert_allclose(ddq[1:-1], (dq[2:] - dq[:-2]) / (2 * DT), atol=5e-5)
    kin = forward_kinematics(model, q, dq, ddq)
    assert kin.tip_velocity is not None and kin.tip_acceleration is not None
    np.testing.assert_allclose(kin.tip_velocity, dp, atol=1e-9)
    np.testing.assert_allclose(kin.tip_acceleration, ddp, atol=1e-9)
    # The null-space motion is really exercised: the three joints do not move in lock-step.
    assert np.ptp(ddq[:, 2] - ddq[:, 1]) > 1e-3
