"""The ``torque_sequence`` controller: plays back recorded joint torques, one row per step.

An environment's log (`skelarm_gym.SkelarmEnv.log`) embeds its episode as a scenario
whose ``[controller]`` is this type, so ``skelarm rerun`` / `skelarm.rerun_log`
re-simulates the episode from the torques the agent applied, bit for bit.

| key | default | meaning |
|---|---|---|
| ``tau`` | required | the torques, one list of n values (N·m) per step |

Step k applies row k; after the last row the torque is zero (the final frame of a run
records the torque "the controller would apply next": zero, as the env's log does).
The law is compiled (`skelarm.compiled.CompiledLaw`): the step index lives in the
law's state, the table in its reference.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skelarm import Controller, Skeleton
from skelarm.compiled import CompiledLaw, compiled_function
from skelarm.config import ConfigError, Problem

__all__ = ["TorqueSequence", "build_torque_sequence"]

FloatArray = NDArray[np.float64]


@compiled_function
def sequence_law(t, P, q, dq, params, state, ref, work, tau, chan):
    """τ = row k of the table (k = the step index in ``state[0]``), zero past its end."""
    k = int(state[0])
    n = tau.shape[0]
    if 0 <= k < ref.shape[0]:
        for i in range(n):
            tau[i] = ref[k, i]
    else:
        for i in range(n):
            tau[i] = 0.0


@compiled_function
def sequence_update(t, dt, P, q, dq, params, state, ref, work):
    """Advance the step index (it starts at −1, so step 0 reads row 0)."""
    state[0] += 1.0


class TorqueSequence(Controller):
    """Open-loop playback of a torque table (rows: steps, columns: joints)."""

    def __init__(self, tau: Any) -> None:
        self.table = np.ascontiguousarray(np.asarray(tau, dtype=np.float64))
        if self.table.ndim != 2:
            raise ValueError(f"tau needs shape (steps, joints), got {self.table.shape}")
        self.law: CompiledLaw | None = None

    def reset(self, skeleton: Skeleton) -> None:
        # The table can be empty (an episode of zero steps): the law then gives zeros.
        table = self.table if self.table.size else np.zeros((1, skeleton.num_joints))
        self.law = CompiledLaw(
            sequence_law,
            sequence_update,
            params=[0.0],
            state=[-1.0],
            reference=table,
            num_joints=skeleton.num_joints,
        )
        if not self.table.size:
            self.law.state[0] = 1.0  # past the (placeholder) row: zero torque throughout

    def compiled_law(self) -> CompiledLaw | None:
        return self.law

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        assert self.law is not None
        self.law.advance(t, dt, skeleton.model.packed, skeleton.q, skeleton.dq)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        assert self.law is not None
        return self.law.control(t, skeleton.model.packed, skeleton.q, skeleton.dq)


def build_torque_sequence(params: Mapping[str, Any], skeleton: Skeleton, task: Any) -> Controller:
    """The builder of ``[controller] type = "torque_sequence"``."""
    unknown = sorted(set(params) - {"tau", "dt", "gravity", "friction"})
    if unknown:
        raise ConfigError(
            [
                Problem(("controller", key), "is not a torque_sequence key (valid: tau)")
                for key in unknown
            ]
        )
    if "tau" not in params:
        raise ConfigError([Problem(("controller", "tau"), "is required")])
    n = skeleton.num_joints
    try:
        table = np.array(params["tau"], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            [Problem(("controller", "tau"), "must be a list of rows of numbers")]
        ) from None
    if table.size == 0:
        table = np.zeros((0, n))
    if table.ndim != 2 or table.shape[1] != n:
        raise ConfigError(
            [
                Problem(
                    ("controller", "tau"),
                    f"needs rows of {n} torques (one per joint), got shape {table.shape}",
                )
            ]
        )
    if not np.all(np.isfinite(table)):
        raise ConfigError([Problem(("controller", "tau"), "must hold finite numbers")])
    return TorqueSequence(table)
