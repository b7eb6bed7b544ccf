"""Filter edges the first tests missed: the first-order low-pass's response at its
cutoff (checked against its transfer function) and a cutoff exactly at Nyquist."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skelarm import ConfigError
from skelarm_tasks_tracking.filters import lowpass, parse_filter

RATE = 200.0
T = np.arange(4001) / RATE  # 20 s


@pytest.mark.parametrize("frequency", [1.0, 5.0, 12.0])
def test_first_order_lowpass_gain_matches_its_transfer_function(frequency: float) -> None:
    cutoff = 5.0
    out = lowpass(np.sin(2 * math.pi * frequency * T), cutoff_hz=cutoff, sample_rate=RATE)
    # One pass: H(z) = α / (1 − (1 − α) z⁻¹); forward and backward squares |H|.
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff / RATE)
    omega = 2.0 * math.pi * frequency / RATE
    gain = alpha**2 / (1.0 - 2.0 * (1.0 - alpha) * math.cos(omega) + (1.0 - alpha) ** 2)
    interior = out[1000:-1000]
    assert np.max(np.abs(interior)) == pytest.approx(gain, rel=2e-3)
    # Zero phase: the output peaks where the input does.
    reference = gain * np.sin(2 * math.pi * frequency * T)[1000:-1000]
    np.testing.assert_allclose(interior, reference, atol=3e-3 * gain)


def test_first_order_lowpass_passes_dc_and_halves_power_near_the_cutoff() -> None:
    np.testing.assert_allclose(lowpass(np.full(len(T), 0.7), 5.0, RATE), 0.7, atol=1e-12)
    at_cutoff = lowpass(np.sin(2 * math.pi * 5.0 * T), 5.0, RATE)[1000:-1000]
    # −3 dB per pass, so about one half after both passes.
    assert 0.45 < np.max(np.abs(at_cutoff)) < 0.55


@pytest.mark.parametrize("kind", ["lowpass", "butterworth"])
def test_a_cutoff_exactly_at_nyquist_is_refused_and_just_below_is_accepted(kind: str) -> None:
    with pytest.raises(ConfigError, match="must be below the Nyquist frequency 50 Hz"):
        parse_filter({"kind": kind, "cutoff_hz": 50.0}, sample_rate=100.0, samples=101)
    settings = parse_filter({"kind": kind, "cutoff_hz": 49.9}, sample_rate=100.0, samples=101)
    assert settings.cutoff_hz == 49.9
