"""The hooks skelarm calls; the entry point in pyproject.toml names this module.

Each hook returns a list of records. skelarm calls them once when it loads its
registry; if one raises, skelarm reports this plugin (with the error) and goes on.
"""

from __future__ import annotations

import skelarm
from skelarm import ControllerSpec, TaskTypeSpec
from skelarm_example_gravity_comp.controller import build_gravity_comp_pd
from skelarm_example_gravity_comp.task import hold_pose_reference, validate_hold_pose


@skelarm.hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    """``[controller] type = "gravity_comp_pd"``."""
    return [
        ControllerSpec(
            "gravity_comp_pd",
            build_gravity_comp_pd,
            summary="joint PD with gravity compensation: τ = g(q) + Kp e + Kd ė",
            defaults={"kp": 100.0, "kd": 15.0},
        )
    ]


@skelarm.hookimpl
def skelarm_task_types() -> list[TaskTypeSpec]:
    """``[task] type = "hold_pose"``."""
    return [
        TaskTypeSpec(
            "hold_pose",
            summary="hold [task].pose (degrees; default: the initial pose)",
            validate=validate_hold_pose,
            reference_builder=hold_pose_reference,
        )
    ]
