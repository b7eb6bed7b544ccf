"""The skelarm plugin module of skelarm-gym (entry point ``gym``).

It provides the ``torque_sequence`` controller that episode logs embed, so a log
re-runs with ``skelarm rerun``. Importing it imports neither gymnasium nor numba (the
kernel loads every plugin at start-up); the controller's module loads when one is built.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import skelarm
from skelarm import Controller, ControllerSpec, Skeleton

__all__ = ["TORQUE_SEQUENCE", "skelarm_controllers"]


def _build(params: Mapping[str, Any], skeleton: Skeleton, task: Any) -> Controller:
    from skelarm_gym.replay import build_torque_sequence

    return build_torque_sequence(params, skeleton, task)


TORQUE_SEQUENCE = ControllerSpec(
    "torque_sequence",
    _build,
    summary="plays back a recorded torque table, one row per step (skelarm-gym episode logs)",
    defaults={"tau": []},
)


@skelarm.hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    """``torque_sequence``: open-loop playback of an episode's torques."""
    return [TORQUE_SEQUENCE]
