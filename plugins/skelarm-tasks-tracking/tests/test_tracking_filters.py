"""Zero-phase filters of recorded references and the validation of [task].filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm import ConfigError
from skelarm_tasks_tracking.filters import (
    FilterSettings,
    apply_filter,
    butterworth,
    moving_average,
    parse_filter,
    savgol,
)

RATE = 200.0  # Hz
T = np.arange(1001) / RATE  # 5 s


def _sine(frequency: float) -> np.ndarray:
    return np.sin(2 * math.pi * frequency * T)


def _interior(x: np.ndarray) -> np.ndarray:
    return x[200:-200]


def test_butterworth_keeps_dc_exactly() -> None:
    out = butterworth(np.full(len(T), 0.37), cutoff_hz=5.0, order=4, sample_rate=RATE)
    np.testing.assert_allclose(out, 0.37, atol=1e-12)


def test_butterworth_attenuates_above_the_cutoff_and_passes_below() -> None:
    fast = butterworth(_sine(40.0), cutoff_hz=5.0, order=4, sample_rate=RATE)
    slow = butterworth(_sine(0.5), cutoff_hz=5.0, order=4, sample_rate=RATE)
    # Forward-backward order 4: |H|² = 1/(1 + (f/fc)^8) → 6e-8 at 8× the cutoff.
    assert np.max(np.abs(_interior(fast))) < 1e-4
    np.testing.assert_allclose(_interior(slow), _interior(_sine(0.5)), atol=1e-4)


def test_butterworth_removes_noise_from_a_slow_signal() -> None:
    rng = np.random.default_rng(0)
    clean = _sine(0.5)
    noisy = clean + 0.05 * rng.standard_normal(len(T))
    out = butterworth(noisy, cutoff_hz=3.0, order=4, sample_rate=RATE)
    assert np.std(out - clean) < 0.25 * np.std(noisy - clean)


ALL_FILTERS = [
    FilterSettings("none"),
    FilterSettings("lowpass", cutoff_hz=4.0),
    FilterSettings("butterworth", cutoff_hz=4.0, order=4),
    FilterSettings("moving_average", window=11),
    FilterSettings("savgol", window=21, polyorder=3),
]


@pytest.mark.parametrize("settings", ALL_FILTERS, ids=lambda s: s.kind)
def test_every_filter_shifts_a_sine_by_no_phase(settings: FilterSettings) -> None:
    # Project the interior of the output onto sin and cos of the input frequency: a
    # zero-phase filter leaves no cos component.
    frequency = 1.0
    out = _interior(apply_filter(settings, _sine(frequency), RATE))
    t = _interior(T)
    sin_part = out @ np.sin(2 * math.pi * frequency * t)
    cos_part = out @ np.cos(2 * math.pi * frequency * t)
    assert sin_part > 0
    assert abs(cos_part) < 1e-3 * abs(sin_part)


@pytest.mark.parametrize("settings", ALL_FILTERS, ids=lambda s: s.kind)
def test_every_filter_is_symmetric_in_time(settings: FilterSettings) -> None:
    # A pulse centred in time stays centred: its centroid does not move.
    pulse = np.exp(-(((T - T[500]) / 0.2) ** 2))
    out = apply_filter(settings, pulse, RATE)
    assert abs(np.sum(T * out) / np.sum(out) - T[500]) < 1e-6


@pytest.mark.parametrize("settings", ALL_FILTERS, ids=lambda s: s.kind)
def test_every_filter_works_on_each_column_of_two_dimensional_samples(
    settings: FilterSettings,
) -> None:
    data = np.stack([_sine(0.3), 2.0 + np.cos(2 * math.pi * 0.7 * T)], axis=-1)
    out = apply_filter(settings, data, RATE)
    assert out.shape == data.shape
    np.testing.assert_allclose(out[:, 1], apply_filter(settings, data[:, 1], RATE), rtol=1e-14)


def test_moving_average_keeps_straight_lines_up_to_the_ends() -> None:
    line = 0.3 - 1.7 * T
    np.testing.assert_allclose(moving_average(line, 15), line, atol=1e-12)


def test_moving_average_averages_a_window_of_samples() -> None:
    x = np.array([0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(moving_average(x, 3)[1:4], [1.0, 1.0, 1.0])


@pytest.mark.parametrize("polyorder", [0, 1, 2, 3, 4])
def test_savgol_keeps_polynomials_of_its_order(polyorder: int) -> None:
    coefficients = np.array([0.4, -1.1, 0.8, 0.25, -0.05])[: polyorder + 1]
    poly = np.polynomial.polynomial.polyval(T, coefficients)
    np.testing.assert_allclose(savgol(poly, 11, polyorder), poly, atol=1e-9)


def test_filter_defaults_to_none_and_accepts_a_bare_kind() -> None:
    assert parse_filter(None) == FilterSettings("none")
    assert parse_filter("savgol") == FilterSettings("savgol")
    assert parse_filter({"kind": "butterworth", "cutoff_hz": 2, "order": 2}) == FilterSettings(
        "butterworth", cutoff_hz=2.0, order=2
    )


@pytest.mark.parametrize(
    ("table", "where", "what"),
    [
        ({"kind": "median"}, "kind", "valid: none, lowpass"),
        ({"kind": "moving_average", "window": 4}, "window", "odd"),
        ({"kind": "savgol", "window": 5, "polyorder": 5}, "polyorder", "less than window"),
        ({"kind": "savgol", "window": 201}, "window", "longer than the reference"),
        ({"kind": "butterworth", "cutoff_hz": 60.0}, "cutoff_hz", "Nyquist frequency 50 Hz"),
        ({"kind": "butterworth", "order": 0}, "order", ">= 1"),
        ({"kind": "lowpass", "cutoff_hz": -1}, "cutoff_hz", "> 0"),
        ({"kind": "lowpass", "window": 5}, "window", "does not apply"),
        ({"kind": "lowpass", "width": 5}, "filter", "unknown key 'width'"),
    ],
)
def test_bad_filter_settings_are_reported_at_their_key(table: dict, where: str, what: str) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_filter(table, sample_rate=100.0, samples=101)
    message = str(caught.value)
    assert where in message and what in message
    assert "[task.filter]" in message or "[task].filter" in message
