"""skelarm-ctrl-reaching: human-like endpoint reaching controllers for skelarm.

Five laws from human motor-control research, all driving the tip through a virtual
spring-damper F = k (p_eq − p) − D ṗ, τ = Jᵀ F − c_joint q̇ (no gravity compensation):

- ``virtual_spring_damper`` — `VirtualSpringDamper` (Arimoto & Sekimoto 2006)
- ``time_varying_stiffness`` — `TimeVaryingStiffness` (Sekimoto & Arimoto 2006)
- ``online_shaping`` — `OnlineReferenceShaping` (Seto & Sugihara 2009)
- ``position_dependent_shaping`` — `PositionDependentShaping` (Seto & Sugihara 2010)
- ``adaptive_shaping`` — `AdaptiveReferenceShaping` (Seto & Sugihara 2010)

plus the ``human_likeness`` metric set (`skelarm_ctrl_reaching.metrics`). The plugin
module registered with skelarm is `skelarm_ctrl_reaching.plugin`.
"""

from skelarm_ctrl_reaching.controllers import (
    AdaptiveReferenceShaping,
    OnlineReferenceShaping,
    PositionDependentShaping,
    TimeVaryingStiffness,
    VirtualSpringDamper,
    adaptive_ratio,
    position_dependent_ratio,
    stiffness_ramp,
)
from skelarm_ctrl_reaching.endpoint import (
    CascadedLags,
    EndpointController,
    ShapingController,
    endpoint_torque,
)

__all__ = [
    "AdaptiveReferenceShaping",
    "CascadedLags",
    "EndpointController",
    "OnlineReferenceShaping",
    "PositionDependentShaping",
    "ShapingController",
    "TimeVaryingStiffness",
    "VirtualSpringDamper",
    "adaptive_ratio",
    "endpoint_torque",
    "position_dependent_ratio",
    "stiffness_ramp",
]
