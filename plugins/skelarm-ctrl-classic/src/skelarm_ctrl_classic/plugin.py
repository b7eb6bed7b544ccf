"""The skelarm plugin module of skelarm-ctrl-classic (entry point ``ctrl_classic``)."""

from __future__ import annotations

from skelarm import ControllerSpec, hookimpl
from skelarm_ctrl_classic.controllers import (
    build_computed_torque,
    build_inverse_dynamics_pd,
    build_joint_pd,
)


@hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    """``joint_pd``, ``inverse_dynamics_pd`` and ``computed_torque``."""
    return [
        ControllerSpec(
            "joint_pd",
            build_joint_pd,
            summary="τ = Kp e + Kd ė on the task's joint reference",
            defaults={"kp": 300.0, "kd": 40.0},
        ),
        ControllerSpec(
            "inverse_dynamics_pd",
            build_inverse_dynamics_pd,
            summary="τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė",
            defaults={"kp": 100.0, "kd": 20.0},
        ),
        ControllerSpec(
            "computed_torque",
            build_computed_torque,
            summary="τ = M(q)(q̈_r + Kd ė + Kp e) + h(q, q̇)",
            defaults={"kp": 200.0, "kd": 30.0},
        ),
    ]
