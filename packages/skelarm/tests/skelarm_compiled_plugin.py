"""A third-party controller plugin that offers a compiled law (the kernel's tests of it).

Controller ``spring_compiled``: τ = −k (q − q_goal) − d q̇ toward the initial pose of
the arm shifted by ``offset`` (rad), written the way docs/plugins.md ("Compiled laws")
tells a plugin author to. Its ``update`` counts the steps into ``state[0]`` and the law
logs that count (scalar channel ``steps``) and the goal (channel ``goal``). ``nan_at``
(s) makes the law return a NaN torque from that time on; ``blow_up_at`` (s) a torque
of 1e308 N·m, which makes the state non-finite (without hard stops); ``raise_at`` (s)
makes the law raise, ``update_raise_at`` (s) the update.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ChannelInfo, Controller, ControllerSpec, Skeleton, Task, hookimpl
from skelarm.compiled import CompiledLaw, compiled_function

FloatArray = NDArray[np.float64]


# params = [k, d, nan_at, blow_up_at, raise_at, update_raise_at, goal (n)];
# state = [steps]; chan = [steps, goal (n)].
GOAL = 6


@compiled_function
def spring_law(t, P, q, dq, params, state, ref, work, tau, chan):
    n = q.shape[0]
    for i in range(n):
        tau[i] = -params[0] * (q[i] - params[GOAL + i]) - params[1] * dq[i]
        chan[1 + i] = params[GOAL + i]
    if t >= params[2]:
        tau[0] = math.nan
    if t >= params[3]:
        tau[0] = 1e308
    if t >= params[4]:
        raise ValueError("the spring snapped")
    chan[0] = state[0]


@compiled_function
def spring_update(t, dt, P, q, dq, params, state, ref, work):
    if t >= params[5]:
        raise ZeroDivisionError("no steps left to count")
    state[0] += 1.0


class SpringCompiled(Controller):
    """The Python face of `spring_law`: `control` and `update` call the compiled functions."""

    def __init__(self, n: int, k: float, d: float, offset: float, *faults: float) -> None:
        self._n = n
        self.constants = [k, d, *faults]  # nan_at, blow_up_at, raise_at, update_raise_at
        self.offset = offset
        self.law: CompiledLaw | None = None

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        columns = tuple(f"q{i + 1}" for i in range(self._n))
        return {
            "steps": ChannelInfo("", "steps so far"),
            "goal": ChannelInfo("rad", "goal", columns),
        }

    def reset(self, skeleton: Skeleton) -> None:
        self.law = CompiledLaw(
            spring_law,
            spring_update,
            params=[*self.constants, *(skeleton.q + self.offset)],
            state=[0.0],
            channels=self.channel_info(),
            num_joints=self._n,
        )

    def compiled_law(self) -> CompiledLaw | None:
        return self.law

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        assert self.law is not None
        self.law.advance(t, dt, skeleton.model.packed, skeleton.q, skeleton.dq)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        assert self.law is not None
        return self.law.control(t, skeleton.model.packed, skeleton.q, skeleton.dq)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        assert self.law is not None
        return self.law.channel_values()


def build_spring(params: dict[str, Any], skeleton: Skeleton, task: Task) -> SpringCompiled:
    """Builder of ``spring_compiled``."""
    return SpringCompiled(
        skeleton.num_joints,
        float(params.get("k", 20.0)),
        float(params.get("d", 2.0)),
        float(params.get("offset", 0.3)),
        float(params.get("nan_at", math.inf)),
        float(params.get("blow_up_at", math.inf)),
        float(params.get("raise_at", math.inf)),
        float(params.get("update_raise_at", math.inf)),
    )


@hookimpl
def skelarm_controllers() -> list[ControllerSpec]:
    return [ControllerSpec("spring_compiled", build_spring, summary="a compiled spring (tests)")]
