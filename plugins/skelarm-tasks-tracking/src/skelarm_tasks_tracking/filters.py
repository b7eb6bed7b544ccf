"""Zero-phase smoothing of a recorded reference (``[task].filter``).

Every filter runs along axis 0 of a (K, …) array of uniformly spaced samples and
shifts nothing in time: recursive filters run forward and backward
(`scipy.signal.filtfilt`), window filters use a centred symmetric kernel.

``filter = { kind, cutoff_hz, order, window, polyorder }`` (or just the kind as a string):

| kind | keys (defaults) | what it does |
|---|---|---|
| ``none`` | — | leaves the samples as recorded (the default) |
| ``lowpass`` | ``cutoff_hz`` (5) | first-order low-pass y += α(x − y), α = 1 − exp(−2π f_c / f_s), forward and backward |
| ``butterworth`` | ``cutoff_hz`` (5), ``order`` (4) | Butterworth low-pass of that order (second-order sections), forward and backward |
| ``moving_average`` | ``window`` (9, odd) | centred mean of ``window`` samples; ends padded by point reflection, so straight lines pass unchanged |
| ``savgol`` | ``window`` (9, odd), ``polyorder`` (3, < window) | Savitzky–Golay: local least-squares polynomial of degree ``polyorder``; polynomials up to that degree pass unchanged |

``cutoff_hz`` must lie below the Nyquist frequency f_s/2 of the reference; ``window``
may not exceed the number of samples. Forward-backward filtering squares the
magnitude response: the −3 dB point of one pass is at ``cutoff_hz``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.config import ConfigError, Positive, Problem, structure

__all__ = [
    "FILTER_DEFAULTS",
    "FILTER_KEYS",
    "FILTER_KINDS",
    "FilterSettings",
    "apply_filter",
    "butterworth",
    "lowpass",
    "moving_average",
    "parse_filter",
    "savgol",
]

FloatArray = NDArray[np.float64]
KeyPath = tuple[str | int, ...]

FILTER_KEYS: Mapping[str, tuple[str, ...]] = {
    "none": (),
    "lowpass": ("cutoff_hz",),
    "butterworth": ("cutoff_hz", "order"),
    "moving_average": ("window",),
    "savgol": ("window", "polyorder"),
}
"""Each filter kind and the keys it reads."""
FILTER_KINDS = tuple(FILTER_KEYS)
FILTER_DEFAULTS: Mapping[str, float | int] = {
    "cutoff_hz": 5.0,
    "order": 4,
    "window": 9,
    "polyorder": 3,
}


# --------------------------------------------------------------------------------------
# The filters
# --------------------------------------------------------------------------------------
def _padlen(samples: int, wanted: int) -> int:
    # filtfilt pads both ends (odd reflection) to let its start-up transient die out;
    # the pad may not be longer than the signal itself.
    return max(0, min(samples - 1, wanted))


def lowpass(values: ArrayLike, cutoff_hz: float, sample_rate: float) -> FloatArray:
    """First-order low-pass at ``cutoff_hz`` (Hz), run forward and backward (zero phase)."""
    x = np.asarray(values, dtype=float)
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / sample_rate)
    b, a = [alpha], [1.0, alpha - 1.0]
    # Pad about three time constants so the edges settle like the interior.
    # Capped at the signal's length before ceil (the pad cannot be longer; a cutoff of
    # 1e-320 Hz made the ratio inf and ceil raise OverflowError).
    wanted = max(6, math.ceil(min(3.0 * sample_rate / (2.0 * math.pi * cutoff_hz), len(x))))
    from scipy import signal  # imported here: scipy.signal costs ~2 s at start-up

    return np.asarray(signal.filtfilt(b, a, x, axis=0, padlen=_padlen(len(x), wanted)))


def butterworth(values: ArrayLike, cutoff_hz: float, order: int, sample_rate: float) -> FloatArray:
    """Butterworth low-pass of ``order`` at ``cutoff_hz`` (Hz), forward and backward (zero phase)."""
    x = np.asarray(values, dtype=float)
    from scipy import signal  # imported here: scipy.signal costs ~2 s at start-up

    sos = signal.butter(order, cutoff_hz, btype="low", fs=sample_rate, output="sos")
    wanted = max(3 * (2 * len(sos) + 1), math.ceil(min(2.0 * sample_rate / cutoff_hz, len(x))))
    return np.asarray(signal.sosfiltfilt(sos, x, axis=0, padlen=_padlen(len(x), wanted)))


def moving_average(values: ArrayLike, window: int) -> FloatArray:
    """Centred mean over an odd ``window`` of samples; straight lines pass unchanged."""
    x = np.asarray(values, dtype=float)
    half = window // 2
    if half == 0:
        return x.copy()
    if half >= len(x):
        raise ValueError(f"window {window} needs more than {2 * half} samples, got {len(x)}")
    # Point reflection about each end sample: a linear signal continues as itself, so
    # the centred mean reproduces it right up to the ends.
    head = 2.0 * x[:1] - x[half:0:-1]
    tail = 2.0 * x[-1:] - x[-2 : -half - 2 : -1]
    padded = np.concatenate([head, x, tail], axis=0)
    cumulative = np.cumsum(np.concatenate([np.zeros_like(x[:1]), padded], axis=0), axis=0)
    return np.asarray((cumulative[window:] - cumulative[:-window]) / window)


def savgol(values: ArrayLike, window: int, polyorder: int) -> FloatArray:
    """Savitzky–Golay smoothing (odd ``window`` > ``polyorder``); keeps polynomials of
    degree ≤ ``polyorder`` exactly, also at the ends (polynomial fit there)."""
    x = np.asarray(values, dtype=float)
    from scipy import signal  # imported here: scipy.signal costs ~2 s at start-up

    return np.asarray(signal.savgol_filter(x, window, polyorder, axis=0, mode="interp"))


# --------------------------------------------------------------------------------------
# The [task].filter table
# --------------------------------------------------------------------------------------
@attrs.frozen
class _FilterTable:
    kind: str = "none"
    cutoff_hz: Positive | None = None
    order: int | None = None
    window: int | None = None
    polyorder: int | None = None


@attrs.frozen
class FilterSettings:
    """A validated ``[task].filter``: the kind and the value of each key it reads."""

    kind: str = "none"
    cutoff_hz: float = float(FILTER_DEFAULTS["cutoff_hz"])
    order: int = int(FILTER_DEFAULTS["order"])
    window: int = int(FILTER_DEFAULTS["window"])
    polyorder: int = int(FILTER_DEFAULTS["polyorder"])


def parse_filter(
    value: Any,
    *,
    sample_rate: float | None = None,
    samples: int | None = None,
    path: KeyPath = ("task", "filter"),
) -> FilterSettings:
    """Validate a ``filter`` value (a kind string or a table); errors name ``path`` + key.

    With ``sample_rate`` (Hz) and ``samples`` (count) of the reference known, the
    cutoff is checked against the Nyquist frequency and the window against the length.
    """
    if value is None:
        return FilterSettings()
    table = {"kind": value} if isinstance(value, str) else value
    parsed = structure(table, _FilterTable, path=path)
    if parsed.kind not in FILTER_KEYS:
        raise ConfigError(
            [Problem((*path, "kind"), f"is {parsed.kind!r}; valid: {', '.join(FILTER_KINDS)}")]
        )
    used = FILTER_KEYS[parsed.kind]
    problems = [
        Problem(
            (*path, key),
            f"does not apply to filter kind {parsed.kind!r} "
            f"(its keys: {', '.join(used) if used else 'none'})",
        )
        for key in ("cutoff_hz", "order", "window", "polyorder")
        if getattr(parsed, key) is not None and key not in used
    ]
    given = {key: getattr(parsed, key) for key in used if getattr(parsed, key) is not None}
    settings = attrs.evolve(FilterSettings(kind=parsed.kind), **given)
    problems += _check_values(settings, used, sample_rate, samples, path)
    if problems:
        raise ConfigError(problems)
    return settings


def _check_values(
    settings: FilterSettings,
    used: tuple[str, ...],
    sample_rate: float | None,
    samples: int | None,
    path: KeyPath,
) -> list[Problem]:
    problems = []
    if "cutoff_hz" in used and sample_rate is not None and settings.cutoff_hz >= sample_rate / 2:
        problems.append(
            Problem(
                (*path, "cutoff_hz"),
                f"must be below the Nyquist frequency {sample_rate / 2:g} Hz of the reference "
                f"(sampled at {sample_rate:g} Hz), got {settings.cutoff_hz:g}",
            )
        )
    if "order" in used and settings.order < 1:
        problems.append(Problem((*path, "order"), f"must be >= 1, got {settings.order}"))
    if "window" in used:
        window = settings.window
        if window < 1 or window % 2 == 0:
            problems.append(Problem((*path, "window"), f"must be an odd number >= 1, got {window}"))
        elif samples is not None and window > samples:
            problems.append(
                Problem(
                    (*path, "window"), f"is {window}, longer than the reference ({samples} samples)"
                )
            )
    if "polyorder" in used:
        if settings.polyorder < 0:
            problems.append(
                Problem((*path, "polyorder"), f"must be >= 0, got {settings.polyorder}")
            )
        elif settings.polyorder >= settings.window:
            problems.append(
                Problem(
                    (*path, "polyorder"),
                    f"must be less than window ({settings.window}), got {settings.polyorder}",
                )
            )
    return problems


def apply_filter(settings: FilterSettings, values: ArrayLike, sample_rate: float) -> FloatArray:
    """``values`` (K, …), uniformly sampled at ``sample_rate`` (Hz), through the filter."""
    x = np.asarray(values, dtype=float)
    try:
        if settings.kind == "lowpass":
            return lowpass(x, settings.cutoff_hz, sample_rate)
        if settings.kind == "butterworth":
            return butterworth(x, settings.cutoff_hz, settings.order, sample_rate)
    except np.linalg.LinAlgError:
        # The start-up state solve is singular when the cutoff is a vanishing fraction
        # of the sample rate (about 1e-9 of it): the user's value, not a bug.
        raise ConfigError(
            [
                Problem(
                    ("task", "filter", "cutoff_hz"),
                    f"is too low to filter a reference sampled at {sample_rate:g} Hz, "
                    f"got {settings.cutoff_hz:g}",
                )
            ]
        ) from None
    if settings.kind == "moving_average":
        return moving_average(x, settings.window)
    if settings.kind == "savgol":
        return savgol(x, settings.window, settings.polyorder)
    return x.copy()
