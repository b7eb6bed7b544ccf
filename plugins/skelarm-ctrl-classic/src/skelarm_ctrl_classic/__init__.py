"""skelarm-ctrl-classic: the joint-space trackers ``joint_pd``, ``inverse_dynamics_pd``
and ``computed_torque`` (laws, keys and channels in `skelarm_ctrl_classic.controllers`).

Registered with skelarm through the entry point ``ctrl_classic``
(module `skelarm_ctrl_classic.plugin`).
"""

from skelarm_ctrl_classic.controllers import (
    ComputedTorque,
    ComputedTorqueParams,
    InverseDynamicsFeedforwardPD,
    InverseDynamicsPDParams,
    JointPD,
    JointPDParams,
    JointTracker,
    build_computed_torque,
    build_inverse_dynamics_pd,
    build_joint_pd,
)

__all__ = [
    "ComputedTorque",
    "ComputedTorqueParams",
    "InverseDynamicsFeedforwardPD",
    "InverseDynamicsPDParams",
    "JointPD",
    "JointPDParams",
    "JointTracker",
    "build_computed_torque",
    "build_inverse_dynamics_pd",
    "build_joint_pd",
]
