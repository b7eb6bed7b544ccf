"""Fixtures for the gym tests: Qt offscreen (rendering), and a registry holding exactly
the plugins the registered envs use (the task types, the classic and reaching
controllers, and skelarm-gym's own ``torque_sequence``)."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")  # before anything imports Qt

import pytest

import skelarm_gym.plugin
from skelarm import Registry
from skelarm.testing import RegistryFactory

PLUGINS = ("tasks_reaching", "tasks_tracking", "ctrl_classic", "ctrl_reaching", skelarm_gym.plugin)


@pytest.fixture(autouse=True)
def registry(skelarm_registry: RegistryFactory) -> Registry:
    """The default registry for every gym test: the plugins the envs need, no others."""
    return skelarm_registry(*PLUGINS)
