"""`run_scenario`'s keyword arguments, given badly, are a `ValueError` naming the argument.

SEED_API.md documents ``run_scenario(scenario, *, duration=None, dt=None,
grav_vec=None, enforce_limits=None)``. A script passing an infinite, NaN or absurd
``duration`` or a ``grav_vec`` that is not two numbers must be told which argument is
wrong: not an ``OverflowError`` from deep inside the step count, a NumPy reshape
message, or a message blaming the scenario file's ``[simulator].duration``, which the
caller never wrote.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from skelarm.scenario import load_scenario, run_scenario
from skelarm.testing import RegistryFactory

REACH = Path(__file__).resolve().parents[1] / "examples" / "reach.toml"


@pytest.fixture
def reach(skelarm_registry: RegistryFactory) -> Any:
    skelarm_registry("tasks_reaching", "ctrl_classic")
    return load_scenario(REACH)


@pytest.mark.parametrize("duration", [math.inf, 1e308, math.nan, -1.0])
def test_a_duration_that_is_not_a_finite_non_negative_number_names_duration(
    reach: Any, duration: float
) -> None:
    with pytest.raises(ValueError, match=r"\bduration\b") as error:
        run_scenario(reach, duration=duration)
    assert type(error.value) is not OverflowError


@pytest.mark.parametrize("dt", [math.inf, math.nan, 0.0, -0.001])
def test_a_dt_that_is_not_a_finite_positive_number_names_dt(reach: Any, dt: float) -> None:
    with pytest.raises(ValueError, match=r"\bdt\b"):
        run_scenario(reach, dt=dt)


def test_a_run_too_long_for_the_keyword_arguments_names_them_not_the_file(reach: Any) -> None:
    with pytest.raises(ValueError) as error:
        run_scenario(reach, duration=1e9)
    message = str(error.value)
    assert "duration=1000000000.0" in message and "2,000,000 steps" in message
    assert "reach.toml" not in message and "[simulator]" not in message


@pytest.mark.parametrize(
    "grav_vec", [[0.0, -9.81, 0.0], [-9.81], "down", [0.0, math.nan], [[0.0, -9.81]]]
)
def test_a_grav_vec_that_is_not_two_finite_numbers_names_grav_vec(
    reach: Any, grav_vec: Any
) -> None:
    with pytest.raises(ValueError, match=r"grav_vec must be two finite numbers \[gx, gy\]"):
        run_scenario(reach, duration=0.01, grav_vec=grav_vec)


def test_the_documented_overrides_still_run(reach: Any) -> None:
    log = run_scenario(reach, duration=0.01, dt=0.001, grav_vec=(0, -9.81), enforce_limits=False)
    run = log.extra["run"]
    assert (len(log), run["duration"], run["dt"], run["grav_vec"]) == (11, 0.01, 0.001, [0, -9.81])
