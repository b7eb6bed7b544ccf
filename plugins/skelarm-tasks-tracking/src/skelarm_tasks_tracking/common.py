"""Keys shared by the tracking task types: ``start`` and ``ik_method``.

``start`` decides where the arm begins a run:

* ``"initial"`` (default) — the scenario's ``[initial]`` pose. If the tip is far from
  the path's first point, the reference (which begins on the path) asks the arm to jump.
* ``"on_path"`` — the arm is posed, at rest, on the path's first point before the run
  (by IK warm-started from ``[initial]``; for joint tracking, the first recorded q).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import Skeleton
from skelarm.config import ConfigError, Problem
from skelarm.ik import IK_METHODS, inverse_kinematics

__all__ = ["START_OPTIONS", "check_ik_method", "check_start", "pose_at_tip"]

FloatArray = NDArray[np.float64]
KeyPath = tuple[str | int, ...]

START_OPTIONS = ("initial", "on_path")
"""Values of ``[task].start``."""

# The start pose must put the tip on the path's first point as precisely as the
# reference samples themselves are (joint_reference_from_tip_path's tolerance).
_START_TOLERANCE = 1e-6


def check_start(value: Any) -> list[Problem]:
    """Problems with a ``[task].start`` value."""
    if value not in START_OPTIONS:
        return [Problem(("task", "start"), f"is {value!r}; valid: {', '.join(START_OPTIONS)}")]
    return []


def check_ik_method(value: Any) -> list[Problem]:
    """Problems with a ``[task].ik_method`` value."""
    if value not in IK_METHODS:
        return [Problem(("task", "ik_method"), f"is {value!r}; valid: {', '.join(IK_METHODS)}")]
    return []


def pose_at_tip(skeleton: Skeleton, point: ArrayLike, *, ik_method: str, what: str) -> FloatArray:
    """Joint angles (rad) that put the tip on ``point`` (m), warm-started from ``skeleton``'s pose.

    ``what`` names the point in the error raised when it is out of reach.
    """
    goal = np.asarray(point, dtype=float).reshape(2)
    try:
        result = inverse_kinematics(skeleton, goal, method=ik_method, tolerance=1e-11)
    except ValueError as exc:
        raise ConfigError([Problem(("task", "ik_method"), str(exc))]) from None
    if not result.residual_norm <= _START_TOLERANCE:
        raise ConfigError(
            [
                Problem(
                    ("task", "start"),
                    f"is 'on_path', but {what} ({goal[0]:.4g}, {goal[1]:.4g}) m is out of the "
                    f"arm's reach (IK misses it by {result.residual_norm:.3g} m)",
                )
            ]
        )
    return np.asarray(result.q, dtype=float)
