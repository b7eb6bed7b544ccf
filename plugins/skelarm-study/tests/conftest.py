"""Shared study fixtures: a short two-link reach as the base scenario, the plugins it needs."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from skelarm import Registry
from skelarm.testing import RegistryFactory

PLUGINS = ("tasks_reaching", "ctrl_classic")

BASE: dict[str, Any] = {
    "skeleton": {
        "base_length": 0.0,
        "link": [
            {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0]},
            {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.0]},
        ],
    },
    "initial": {"q": [34.4, 57.3]},
    "task": {
        "type": "reaching",
        "target": {"pos": [0.55, 1.21], "tolerance": 0.02},
        "duration": 0.2,
    },
    "simulator": {"dt": 0.002},
    "controller": {"type": "computed_torque", "kp": 200.0, "kd": 30.0},
}


@pytest.fixture
def base() -> dict[str, Any]:
    """A fresh copy of the short reach (0.2 s, 100 steps) the tests vary."""
    return copy.deepcopy(BASE)


@pytest.fixture
def plugins(skelarm_registry: RegistryFactory) -> Registry:
    """The default registry with the reaching task type and the joint trackers."""
    return skelarm_registry(*PLUGINS)
