"""The skelarm plugin module of skelarm-ctrl-mpc (entry point ``ctrl_mpc``)."""

from __future__ import annotations

from skelarm import ControllerSpec, hookimpl
from skelarm_ctrl_mpc.controller import DEFAULTS, VOLATILE_CHANNELS, build_mpc


@hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    """``mpc``: joint-space model predictive control."""
    # Deterministic: every channel but the wall-clock solve_time re-runs bit for bit.
    return [
        ControllerSpec(
            "mpc",
            build_mpc,
            summary="joint-space MPC: torque sequence over N steps, projected Gauss-Newton, ±tau_max",
            defaults=DEFAULTS,
            deterministic=True,
            volatile_channels=VOLATILE_CHANNELS,
        )
    ]
