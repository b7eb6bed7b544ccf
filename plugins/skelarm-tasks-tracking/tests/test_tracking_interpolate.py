"""Interpolators: through the nodes, derivatives, holding the end, config validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm import ConfigError
from skelarm_tasks_tracking.interpolate import (
    InterpolatorSettings,
    interpolate,
    parse_interpolator,
)

KINDS = [
    InterpolatorSettings("cubic_spline"),
    InterpolatorSettings("linear"),
    InterpolatorSettings("lagrange"),
]


@pytest.mark.parametrize("settings", KINDS, ids=lambda s: s.kind)
def test_every_interpolator_passes_through_the_nodes(settings: InterpolatorSettings) -> None:
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(0.05, 0.2, 30))
    values = rng.standard_normal((30, 3))
    value, _, _ = interpolate(settings, times, values, times)
    np.testing.assert_allclose(value, values, atol=1e-12)


def test_cubic_spline_derivatives_match_a_sine() -> None:
    # A natural spline's zero end curvature matches sin'' = -sin at 0 and 2π.
    nodes = np.linspace(0.0, 2.0 * math.pi, 60)
    query = np.linspace(0.0, 2.0 * math.pi, 777)
    value, rate, accel = interpolate(InterpolatorSettings(), nodes, np.sin(nodes), query)
    np.testing.assert_allclose(value, np.sin(query), atol=1e-5)
    np.testing.assert_allclose(rate, np.cos(query), atol=1e-3)
    np.testing.assert_allclose(accel, -np.sin(query), atol=2e-2)


def test_lagrange_reproduces_a_polynomial_of_its_degree_with_derivatives() -> None:
    nodes = np.linspace(0.0, 3.0, 13)
    query = np.linspace(0.0, 3.0, 101)
    cubic = np.array([0.5, -1.0, 0.3, 0.2])  # c0 + c1 t + c2 t² + c3 t³
    poly = np.polynomial.Polynomial(cubic)
    value, rate, accel = interpolate(InterpolatorSettings("lagrange", 3), nodes, poly(nodes), query)
    np.testing.assert_allclose(value, poly(query), atol=1e-10)
    np.testing.assert_allclose(rate, poly.deriv(1)(query), atol=1e-9)
    np.testing.assert_allclose(accel, poly.deriv(2)(query), atol=1e-8)


def test_linear_interpolation_has_the_segment_slope_and_no_acceleration() -> None:
    value, rate, accel = interpolate(
        InterpolatorSettings("linear"), [0.0, 1.0, 3.0], [[0.0], [2.0], [1.0]], [0.5, 2.0]
    )
    np.testing.assert_allclose(value[:, 0], [1.0, 1.5])
    np.testing.assert_allclose(rate[:, 0], [2.0, -0.5])
    np.testing.assert_array_equal(accel, 0.0)


@pytest.mark.parametrize("settings", KINDS, ids=lambda s: s.kind)
def test_past_the_last_node_the_end_value_is_held_at_rest(settings: InterpolatorSettings) -> None:
    nodes = np.linspace(0.0, 1.0, 11)
    value, rate, accel = interpolate(settings, nodes, nodes**2, [1.5, 2.0])
    np.testing.assert_allclose(value, 1.0)
    np.testing.assert_array_equal(rate, 0.0)
    np.testing.assert_array_equal(accel, 0.0)


def test_interpolator_accepts_a_kind_or_a_table_with_a_lagrange_degree() -> None:
    assert parse_interpolator(None) == InterpolatorSettings("cubic_spline")
    assert parse_interpolator("linear") == InterpolatorSettings("linear")
    assert parse_interpolator({"kind": "lagrange", "degree": 5}) == InterpolatorSettings(
        "lagrange", 5
    )


@pytest.mark.parametrize(
    ("value", "what"),
    [
        ("quadratic", "valid: cubic_spline, linear, lagrange"),
        ({"kind": "linear", "degree": 2}, "applies only to the lagrange"),
        ({"kind": "lagrange", "degree": 0}, ">= 1"),
    ],
)
def test_bad_interpolators_are_reported_at_their_key(value: object, what: str) -> None:
    with pytest.raises(ConfigError, match="interpolator") as caught:
        parse_interpolator(value)
    assert what in str(caught.value)
