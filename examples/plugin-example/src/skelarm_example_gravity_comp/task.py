"""``hold_pose``: keep the arm at one pose.

``[task]`` keys: ``pose`` (degrees, one per joint; default: the initial pose) plus
the shared ``duration``. The joint reference is constant: q_r = pose, q̇_r = q̈_r = 0.
"""

from __future__ import annotations

import attrs
import numpy as np

from skelarm import ConfigError, SampledJointReference, Skeleton, Task
from skelarm.config import FiniteList, Problem, structure

__all__ = ["hold_pose_reference", "validate_hold_pose"]


@attrs.frozen
class _HoldPoseParams:
    pose: FiniteList | None = None


def validate_hold_pose(task: Task) -> Task:
    """Check the task-specific keys (errors name ``[task].pose``)."""
    structure(dict(task.params), _HoldPoseParams, path=("task",))
    return task


def hold_pose_reference(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
    """A constant reference at ``[task].pose`` (or the arm's initial pose)."""
    pose = task.params.get("pose")
    q = skeleton.q.copy() if pose is None else np.deg2rad(np.asarray(pose, dtype=float))
    if q.shape != (skeleton.num_joints,):
        raise ConfigError(
            [
                Problem(
                    ("task", "pose"),
                    f"needs {skeleton.num_joints} values (one per joint), got {q.size}",
                )
            ]
        )
    zeros = np.zeros((1, q.size))
    # One sample: sample(t) returns it for every t (held, at rest).
    return SampledJointReference(np.zeros(1), q[None, :], zeros, zeros)
