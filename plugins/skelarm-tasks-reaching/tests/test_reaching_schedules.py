"""Time-scaling schedules: endpoints, textbook values, derivatives, errors."""

from __future__ import annotations

import numpy as np
import pytest

from skelarm import ConfigError
from skelarm_tasks_reaching.schedules import SCHEDULES, evaluate_schedule

T = 1.7
SMOOTH_START_STOP = ("cubic", "quintic", "minimum_jerk")


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_schedule_starts_at_zero_and_ends_at_one(name: str) -> None:
    s, _, _ = evaluate_schedule(name, np.array([0.0, T]), T)
    assert s[0] == 0.0
    assert s[1] == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("name", SMOOTH_START_STOP)
def test_smooth_schedules_have_zero_velocity_at_both_ends(name: str) -> None:
    _, ds, _ = evaluate_schedule(name, np.array([0.0, T]), T)
    assert np.all(ds == 0.0)


@pytest.mark.parametrize("name", ["quintic", "minimum_jerk"])
def test_minimum_jerk_has_zero_acceleration_at_both_ends(name: str) -> None:
    _, _, dds = evaluate_schedule(name, np.array([0.0, T]), T)
    assert np.all(np.abs(dds) <= 1e-12)


def test_cubic_end_acceleration_is_plus_minus_six_over_t_squared() -> None:
    _, _, dds = evaluate_schedule("cubic", np.array([0.0, T]), T)
    np.testing.assert_allclose(dds, [6.0 / T**2, -6.0 / T**2])


@pytest.mark.parametrize(
    ("name", "u", "expected"),
    [
        ("linear", 0.25, 0.25),
        ("cubic", 0.25, 3 / 16 - 2 / 64),  # 3u² − 2u³
        ("quintic", 0.25, 10 / 64 - 15 / 256 + 6 / 1024),  # 10u³ − 15u⁴ + 6u⁵
        ("minimum_jerk", 0.5, 0.5),
        ("cubic", 0.5, 0.5),
    ],
)
def test_schedule_values_match_the_textbook_polynomials(
    name: str, u: float, expected: float
) -> None:
    s, _, _ = evaluate_schedule(name, u * T, T)
    assert float(s) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_schedule_derivatives_agree_with_finite_differences(name: str) -> None:
    h = 1e-6
    t = np.linspace(0.05, T - 0.05, 23)
    s_plus, ds_plus, _ = evaluate_schedule(name, t + h, T)
    s_minus, ds_minus, _ = evaluate_schedule(name, t - h, T)
    _, ds, dds = evaluate_schedule(name, t, T)
    np.testing.assert_allclose(ds, (s_plus - s_minus) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(dds, (ds_plus - ds_minus) / (2 * h), atol=1e-6)


@pytest.mark.parametrize("name", sorted(SCHEDULES))
def test_schedule_holds_still_outside_the_motion(name: str) -> None:
    s, ds, dds = evaluate_schedule(name, np.array([-0.5, T + 0.5]), T)
    np.testing.assert_array_equal(s, [0.0, 1.0])
    np.testing.assert_array_equal(ds, [0.0, 0.0])
    np.testing.assert_array_equal(dds, [0.0, 0.0])


def test_schedule_broadcasts_over_the_shape_of_t() -> None:
    s, ds, dds = evaluate_schedule("minimum_jerk", np.zeros((3, 4)), T)
    assert s.shape == ds.shape == dds.shape == (3, 4)


def test_unknown_schedule_names_the_key_and_lists_valid_names() -> None:
    with pytest.raises(ConfigError) as info:
        evaluate_schedule("bang_bang", 0.1, T)
    message = str(info.value)
    assert "[task].schedule" in message
    for name in SCHEDULES:
        assert name in message


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_non_positive_duration_is_rejected(bad: float) -> None:
    with pytest.raises(ValueError, match=r"\[task\]\.duration must be > 0"):
        evaluate_schedule("linear", 0.1, bad)
