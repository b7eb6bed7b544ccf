"""Time-scaling schedules: how far along its path a motion is at time t.

A schedule maps the normalised time u = t/T, clipped to [0, 1], to the path parameter
s(u) ∈ [0, 1]:

============================  ======================  ==================================
name                          s(u)                    ends
============================  ======================  ==================================
``linear``                    u                       s' = 1 at both ends
``cubic``                     3u² − 2u³               zero velocity, s'' = ±6 at the ends
``quintic``, ``minimum_jerk``  10u³ − 15u⁴ + 6u⁵      zero velocity and acceleration
============================  ======================  ==================================

Time derivatives follow by the chain rule, ṡ = s'(u)/T and s̈ = s''(u)/T², and are zero
outside [0, T] (before the start the motion has not begun; after the end it holds).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.config import ConfigError, Problem

__all__ = ["SCHEDULES", "check_schedule", "evaluate_schedule"]

FloatArray = NDArray[np.float64]
ScheduleFunction = Callable[[FloatArray], tuple[FloatArray, FloatArray, FloatArray]]


def _linear(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    return u.copy(), np.ones_like(u), np.zeros_like(u)


def _cubic(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u), 6.0 - 12.0 * u


def _quintic(u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    u2 = u * u
    return (
        u2 * u * (10.0 + u * (-15.0 + 6.0 * u)),
        30.0 * u2 * (1.0 - u) ** 2,
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


SCHEDULES: Mapping[str, ScheduleFunction] = {
    "linear": _linear,
    "cubic": _cubic,
    "quintic": _quintic,
    "minimum_jerk": _quintic,
}
"""Schedule name → s(u) with its first two u-derivatives (``minimum_jerk`` = ``quintic``)."""


def check_schedule(name: object, path: tuple[str | int, ...] = ("task", "schedule")) -> str:
    """``name`` if it is a known schedule; otherwise a `ConfigError` at ``path`` listing the valid ones."""
    if not isinstance(name, str) or name not in SCHEDULES:
        valid = ", ".join(SCHEDULES)
        raise ConfigError([Problem(path, f"is {name!r}, which is not a schedule; valid: {valid}")])
    return name


def evaluate_schedule(
    name: str, t: ArrayLike, T: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(s, ṡ, s̈) of schedule ``name`` over duration ``T`` (s) at times ``t`` (any shape).

    Raises:
        ConfigError: unknown ``name`` (at ``[task].schedule``, listing the valid names)
            or ``T <= 0`` (at ``[task].duration``). ConfigError is a ValueError.
    """
    function = SCHEDULES[check_schedule(name)]
    if isinstance(T, bool) or not (np.ndim(T) == 0 and np.isfinite(T) and T > 0):
        raise ConfigError(
            [Problem(("task", "duration"), f"must be > 0 for schedule {name!r}, got {T!r}")]
        )
    T = float(T)
    times = np.asarray(t, dtype=np.float64)
    u = np.clip(times / T, 0.0, 1.0)
    s, ds_du, d2s_du2 = function(u)
    inside = (times >= 0.0) & (times <= T)
    ds = np.where(inside, ds_du / T, 0.0)
    dds = np.where(inside, d2s_du2 / (T * T), 0.0)
    return s, ds, dds
