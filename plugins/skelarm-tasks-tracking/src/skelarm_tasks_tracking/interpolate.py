"""Resampling a recorded reference onto the simulator's time grid (``[task].interpolator``).

``interpolate(settings, times, values, query)`` returns the value and its first two
time derivatives at ``query`` times; every interpolator passes exactly through the
recorded nodes. Outside [times[0], times[-1]] the end value is held at rest (zero
rate and acceleration).

``interpolator = "<kind>"`` or ``{ kind = "<kind>", degree = … }``:

| kind | derivatives | notes |
|---|---|---|
| ``cubic_spline`` (default) | C² | natural cubic spline (zero second derivative at both ends) |
| ``linear`` | rate piecewise constant, acceleration 0 | straight segments between nodes |
| ``lagrange`` | smooth within each window | barycentric Lagrange polynomial of ``degree`` (default 3) through the ``degree`` + 1 nodes nearest each query; ``degree`` ≥ K − 1 gives the single global polynomial (beware of Runge oscillation on many equispaced nodes) |
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.config import ConfigError, Problem, structure

__all__ = [
    "INTERPOLATORS",
    "InterpolatorSettings",
    "interpolate",
    "parse_interpolator",
]

FloatArray = NDArray[np.float64]
Resampled = tuple[FloatArray, FloatArray, FloatArray]
KeyPath = tuple[str | int, ...]

INTERPOLATORS = ("cubic_spline", "linear", "lagrange")
DEFAULT_LAGRANGE_DEGREE = 3


@attrs.frozen
class InterpolatorSettings:
    """A validated ``[task].interpolator``: its kind and (lagrange only) polynomial degree."""

    kind: str = "cubic_spline"
    degree: int = DEFAULT_LAGRANGE_DEGREE


@attrs.frozen
class _InterpolatorTable:
    kind: str = "cubic_spline"
    degree: int | None = None


def parse_interpolator(
    value: Any, *, path: KeyPath = ("task", "interpolator")
) -> InterpolatorSettings:
    """Validate an ``interpolator`` value (kind string or table); errors name ``path``."""
    if value is None:
        return InterpolatorSettings()
    if isinstance(value, str):
        table: Mapping[str, Any] = {"kind": value}
        kind_path = path
    else:
        table, kind_path = value, (*path, "kind")
    parsed = structure(table, _InterpolatorTable, path=path)
    problems = []
    if parsed.kind not in INTERPOLATORS:
        problems.append(
            Problem(kind_path, f"is {parsed.kind!r}; valid: {', '.join(INTERPOLATORS)}")
        )
    if parsed.degree is not None:
        if parsed.kind != "lagrange":
            problems.append(Problem((*path, "degree"), "applies only to the lagrange interpolator"))
        elif parsed.degree < 1:
            problems.append(Problem((*path, "degree"), f"must be >= 1, got {parsed.degree}"))
    if problems:
        raise ConfigError(problems)
    degree = DEFAULT_LAGRANGE_DEGREE if parsed.degree is None else parsed.degree
    return InterpolatorSettings(parsed.kind, degree)


def _cubic_spline(times: FloatArray, values: FloatArray, query: FloatArray) -> Resampled:
    from scipy.interpolate import CubicSpline  # lazily: keeps plugin loading fast

    spline = CubicSpline(times, values, axis=0, bc_type="natural")
    return spline(query), spline(query, 1), spline(query, 2)


def _linear(times: FloatArray, values: FloatArray, query: FloatArray) -> Resampled:
    segment = np.clip(np.searchsorted(times, query, side="right") - 1, 0, len(times) - 2)
    slopes = np.diff(values, axis=0) / np.diff(times)[:, None]
    value = values[segment] + slopes[segment] * (query - times[segment])[:, None]
    return value, slopes[segment], np.zeros_like(value)


def _lagrange(times: FloatArray, values: FloatArray, query: FloatArray, degree: int) -> Resampled:
    count = min(degree + 1, len(times))
    # Each query uses the `count` consecutive nodes centred on its segment; queries
    # sharing a window share one barycentric interpolator.
    segment = np.searchsorted(times, query, side="right") - 1
    first = np.clip(segment - (count - 1) // 2, 0, len(times) - count)
    value, rate, accel = (np.empty((len(query), values.shape[1])) for _ in range(3))
    for start in np.unique(first):
        rows = first == start
        from scipy.interpolate import BarycentricInterpolator

        polynomial = BarycentricInterpolator(
            times[start : start + count], values[start : start + count]
        )
        value[rows] = polynomial(query[rows])
        rate[rows] = polynomial.derivative(query[rows], 1)
        accel[rows] = polynomial.derivative(query[rows], 2) if count > 2 else 0.0
    return value, rate, accel


def interpolate(
    settings: InterpolatorSettings, times: ArrayLike, values: ArrayLike, query: ArrayLike
) -> Resampled:
    """Value, rate and acceleration at ``query`` (Q,) through nodes ``times`` (K,), ``values`` (K, d).

    ``times`` must increase strictly; a single node gives a constant.
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(values, dtype=float)
    flat = y.ndim == 1
    y = y[:, None] if flat else y.reshape(len(t), -1)
    tq = np.atleast_1d(np.asarray(query, dtype=float))
    if len(t) != len(y) or len(t) < 1:
        raise ValueError(f"need as many node times as values (>= 1), got {len(t)} and {len(y)}")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("node times must increase strictly")
    inside = (tq >= t[0]) & (tq <= t[-1])
    clamped = np.clip(tq, t[0], t[-1])
    if len(t) == 1:
        value = np.repeat(y, len(tq), axis=0)
        rate, accel = np.zeros_like(value), np.zeros_like(value)
    elif settings.kind == "linear":
        value, rate, accel = _linear(t, y, clamped)
    elif settings.kind == "lagrange":
        value, rate, accel = _lagrange(t, y, clamped, settings.degree)
    else:
        value, rate, accel = _cubic_spline(t, y, clamped)
    # Beyond the recording the reference rests at its end point.
    rate = np.where(inside[:, None], rate, 0.0)
    accel = np.where(inside[:, None], accel, 0.0)
    shape = (len(tq),) if flat else (len(tq), *np.asarray(values).shape[1:])
    return value.reshape(shape), rate.reshape(shape), accel.reshape(shape)
