"""The built-in curves: closed, smooth, derivatives consistent, the rose's petals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm_tasks_tracking.curves import BUILTIN_CURVES, circle, ellipse, lemniscate, rose

CURVES = {spec.name: spec for spec in BUILTIN_CURVES}


def _evaluate(name: str, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    spec = CURVES[name]
    return spec.evaluate(theta, **spec.defaults)


def test_the_five_curves_of_the_spec_are_built_in() -> None:
    assert set(CURVES) == {"circle", "ellipse", "lemniscate", "vertical_lemniscate", "rose"}


@pytest.mark.parametrize("name", sorted(CURVES))
def test_every_curve_closes_with_matching_derivatives_after_one_period(name: str) -> None:
    start = _evaluate(name, np.array([0.0]))
    end = _evaluate(name, np.array([2.0 * math.pi]))
    for a, b in zip(start, end, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("name", sorted(CURVES))
def test_every_curve_derivatives_match_finite_differences(name: str) -> None:
    theta = np.linspace(0.0, 2.0 * math.pi, 2001)
    h = 1e-6
    _, dp, ddp = _evaluate(name, theta)
    p_plus, dp_plus, _ = _evaluate(name, theta + h)
    p_minus, dp_minus, _ = _evaluate(name, theta - h)
    np.testing.assert_allclose(dp, (p_plus - p_minus) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(ddp, (dp_plus - dp_minus) / (2 * h), atol=1e-6)


@pytest.mark.parametrize("name", sorted(CURVES))
def test_every_curve_is_continuously_differentiable_over_a_period(name: str) -> None:
    # Sampled finely, neither the point nor its derivatives jump between samples by more
    # than a derivative bound times the step: no kinks, no breaks.
    theta = np.linspace(0.0, 2.0 * math.pi, 20001)
    step = theta[1] - theta[0]
    p, dp, ddp = _evaluate(name, theta)
    bound_dp = np.max(np.linalg.norm(dp, axis=-1))
    bound_ddp = np.max(np.linalg.norm(ddp, axis=-1))
    assert np.max(np.linalg.norm(np.diff(p, axis=0), axis=-1)) <= 1.01 * bound_dp * step
    assert np.max(np.linalg.norm(np.diff(dp, axis=0), axis=-1)) <= 1.01 * bound_ddp * step


def test_circle_has_its_radius_and_starts_at_its_phase() -> None:
    theta = np.linspace(0.0, 2.0 * math.pi, 50)
    p, _, _ = circle(theta, radius=0.2, phase=math.pi / 2)
    np.testing.assert_allclose(np.linalg.norm(p, axis=-1), 0.2)
    np.testing.assert_allclose(p[0], [0.0, 0.2], atol=1e-15)


def test_ellipse_has_semi_axes_a_along_x_and_b_along_y() -> None:
    p, _, _ = ellipse(np.array([0.0, math.pi / 2]), a=0.3, b=0.1)
    np.testing.assert_allclose(p, [[0.3, 0.0], [0.0, 0.1]], atol=1e-15)


def test_lemniscate_satisfies_the_bernoulli_equation() -> None:
    # (x² + y²)² = a² (x² − y²)
    a = 0.7
    p, _, _ = lemniscate(np.linspace(0.0, 2.0 * math.pi, 100), a=a)
    x, y = p[:, 0], p[:, 1]
    np.testing.assert_allclose((x**2 + y**2) ** 2, a**2 * (x**2 - y**2), atol=1e-12)


def _petal_tips(points: np.ndarray) -> int:
    """Number of distinct points where the distance from the origin is a local maximum."""
    r = np.linalg.norm(points, axis=-1)
    peaks = [i for i in range(len(r)) if r[i] > r[i - 1] and r[i] >= r[(i + 1) % len(r)]]
    distinct: list[np.ndarray] = []
    for i in peaks:
        if all(np.linalg.norm(points[i] - q) > 1e-6 for q in distinct):
            distinct.append(points[i])
    return len(distinct)


@pytest.mark.parametrize(("k", "petals"), [(3, 3), (5, 5), (2, 4), (4, 8)])
def test_rose_has_k_petals_for_odd_k_and_2k_for_even_k(k: int, petals: int) -> None:
    # 4000 samples per period put a sample exactly on every petal tip θ = jπ/k.
    theta = np.arange(4000) * (2.0 * math.pi / 4000)
    p, _, _ = rose(theta, a=0.1, k=k)
    assert _petal_tips(p) == petals


def test_rose_rejects_a_k_that_would_not_close_the_curve() -> None:
    with pytest.raises(ValueError, match="integer k"):
        rose(np.zeros(1), k=2.5)
