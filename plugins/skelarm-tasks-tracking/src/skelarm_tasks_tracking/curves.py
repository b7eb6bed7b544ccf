"""The built-in closed curves of the ``periodic_curve`` task.

Each curve is a function ``evaluate(theta, **params) -> (p, dp/dθ, d²p/dθ²)`` of the
curve parameter θ (rad), centred at the origin (the task adds its ``center``); the
three arrays have shape ``theta.shape + (2,)`` and are in metres (per radian, per
radian²). One period is θ ∈ [0, 2π), and every curve closes on itself there with
continuous first and second derivatives.

| name | point p(θ) | parameters (defaults) |
|---|---|---|
| ``circle`` | R (cos(θ+φ), sin(θ+φ)) | ``radius`` 1, ``phase`` 0 |
| ``ellipse`` | (a cos(θ+φ), b sin(θ+φ)) | ``a`` 1, ``b`` 0.5, ``phase`` 0 |
| ``lemniscate`` | a/(1 + sin²θ) (cos θ, sin θ cos θ) (Bernoulli) | ``a`` 1 |
| ``vertical_lemniscate`` | (a sin θ cos θ, b cos θ) | ``a`` 0.5, ``b`` 1 |
| ``rose`` | ρ (cos θ, sin θ), ρ = a cos(kθ) | ``a`` 1, ``k`` 3 (integer) |

Lengths are metres. ``phase`` is radians here; in a scenario file it is degrees (the
task converts every parameter named ``phase``). A rose with odd k has k petals (traced
twice per period), with even k it has 2k.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import CurveSpec

__all__ = [
    "BUILTIN_CURVES",
    "circle",
    "ellipse",
    "lemniscate",
    "rose",
    "vertical_lemniscate",
]

FloatArray = NDArray[np.float64]
CurvePoint = tuple[FloatArray, FloatArray, FloatArray]


def _pair(x: FloatArray, y: FloatArray) -> FloatArray:
    return np.stack([x, y], axis=-1)


def circle(theta: ArrayLike, *, radius: float = 1.0, phase: float = 0.0) -> CurvePoint:
    """Circle of ``radius`` (m) starting at angle ``phase`` (rad): R (cos(θ+φ), sin(θ+φ))."""
    return ellipse(theta, a=radius, b=radius, phase=phase)


def ellipse(theta: ArrayLike, *, a: float = 1.0, b: float = 0.5, phase: float = 0.0) -> CurvePoint:
    """Axis-aligned ellipse with semi-axes ``a`` (x) and ``b`` (y), m: (a cos(θ+φ), b sin(θ+φ))."""
    u = np.asarray(theta, dtype=float) + phase
    c, s = np.cos(u), np.sin(u)
    return _pair(a * c, b * s), _pair(-a * s, b * c), _pair(-a * c, -b * s)


def _quotient(
    n: tuple[FloatArray, FloatArray, FloatArray], d: tuple[FloatArray, FloatArray, FloatArray]
) -> CurvePoint:
    """f = N/D and its first two derivatives from those of N and D (quotient rule)."""
    n0, n1, n2 = n
    d0, d1, d2 = d
    f0 = n0 / d0
    f1 = (n1 * d0 - n0 * d1) / d0**2
    # f'' from differentiating f' D = N' - f D' once more: f'' D = N'' - 2 f' D' - f D''.
    f2 = (n2 - 2.0 * f1 * d1 - f0 * d2) / d0
    return f0, f1, f2


def lemniscate(theta: ArrayLike, *, a: float = 1.0) -> CurvePoint:
    """Lemniscate of Bernoulli of half-width ``a`` (m): a/(1 + sin²θ) (cos θ, sin θ cos θ)."""
    t = np.asarray(theta, dtype=float)
    s, c = np.sin(t), np.cos(t)
    s2, c2 = np.sin(2 * t), np.cos(2 * t)
    denominator = (1.0 + s**2, s2, 2.0 * c2)  # D, D', D''
    x = _quotient((a * c, -a * s, -a * c), denominator)
    y = _quotient((0.5 * a * s2, a * c2, -2.0 * a * s2), denominator)
    return _pair(x[0], y[0]), _pair(x[1], y[1]), _pair(x[2], y[2])


def vertical_lemniscate(theta: ArrayLike, *, a: float = 0.5, b: float = 1.0) -> CurvePoint:
    """Figure eight standing upright, width ``a``, height ``b`` (m): (a sin θ cos θ, b cos θ)."""
    t = np.asarray(theta, dtype=float)
    s, c = np.sin(t), np.cos(t)
    s2, c2 = np.sin(2 * t), np.cos(2 * t)
    return _pair(0.5 * a * s2, b * c), _pair(a * c2, -b * s), _pair(-2.0 * a * s2, -b * c)


def rose(theta: ArrayLike, *, a: float = 1.0, k: float = 3) -> CurvePoint:
    """Rose ρ = a cos(kθ), p = ρ (cos θ, sin θ); petal length ``a`` (m), integer ``k``."""
    if not float(k).is_integer() or k < 1:
        # A non-integer k does not close over one period.
        raise ValueError(f"rose needs an integer k >= 1, got {k!r}")
    t = np.asarray(theta, dtype=float)
    s, c = np.sin(t), np.cos(t)
    rho = a * np.cos(k * t)
    rho1 = -a * k * np.sin(k * t)
    rho2 = -a * k * k * np.cos(k * t)
    radial, tangential = _pair(c, s), _pair(-s, c)
    p = rho[..., None] * radial
    dp = rho1[..., None] * radial + rho[..., None] * tangential
    ddp = (rho2 - rho)[..., None] * radial + 2.0 * rho1[..., None] * tangential
    return p, dp, ddp


BUILTIN_CURVES: tuple[CurveSpec, ...] = (
    CurveSpec("circle", circle, {"radius": 1.0, "phase": 0.0}, "R (cos(θ+φ), sin(θ+φ))"),
    CurveSpec("ellipse", ellipse, {"a": 1.0, "b": 0.5, "phase": 0.0}, "(a cos(θ+φ), b sin(θ+φ))"),
    CurveSpec("lemniscate", lemniscate, {"a": 1.0}, "Bernoulli: a/(1+sin²θ) (cos θ, sin θ cos θ)"),
    CurveSpec(
        "vertical_lemniscate", vertical_lemniscate, {"a": 0.5, "b": 1.0}, "(a sin θ cos θ, b cos θ)"
    ),
    CurveSpec("rose", rose, {"a": 1.0, "k": 3.0}, "ρ = a cos(kθ), ρ (cos θ, sin θ)"),
)
"""The curves this distribution registers through the ``skelarm_curves`` hook."""
