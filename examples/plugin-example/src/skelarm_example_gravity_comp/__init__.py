"""An example third-party skelarm plugin: ``gravity_comp_pd`` and ``hold_pose``.

Importing this package does not register anything; skelarm finds the plugin through
the entry point ``example_gravity_comp = "skelarm_example_gravity_comp.plugin"``
declared in ``pyproject.toml``.
"""

from skelarm_example_gravity_comp.controller import (
    GravityCompensatedPD,
    GravityCompParams,
    build_gravity_comp_pd,
)
from skelarm_example_gravity_comp.task import hold_pose_reference, validate_hold_pose

__all__ = [
    "GravityCompParams",
    "GravityCompensatedPD",
    "build_gravity_comp_pd",
    "hold_pose_reference",
    "validate_hold_pose",
]
