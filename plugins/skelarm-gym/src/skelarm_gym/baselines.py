"""Baselines: a skelarm controller driving an env through the Gymnasium API.

`baseline(env, "computed_torque")` runs episodes in which a skelarm controller — any
registered type: the classic trackers, the human-like reaching laws, MPC, a plugin's —
chooses the torques and the env steps them, so its return is measured with the same
reward, the same torque bound and the same starts as a learned policy's. For each
episode the controller is built for that episode's start and target, exactly as
`skelarm.run_scenario` builds it for a scenario starting there.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import attrs
import gymnasium as gym

from skelarm import StateLog, build_controller
from skelarm.plugins import use_registry
from skelarm_gym.env import SkelarmEnv

__all__ = ["EpisodeStats", "baseline"]


@attrs.frozen
class EpisodeStats:
    """One baseline episode: its return (sum of rewards), its length (steps), whether it
    succeeded (terminated within the tolerance), the final tip-to-target distance (m),
    and its log (`SkelarmEnv.log`)."""

    episode_return: float
    length: int
    success: bool
    distance: float
    log: StateLog = attrs.field(repr=False)


def _controller_table(
    env: SkelarmEnv, controller: str, params: Mapping[str, Any] | None
) -> dict[str, Any]:
    table = env.problem.scenario.controller_config or {}
    if params is not None:
        base: dict[str, Any] = dict(params)
    elif table.get("type") == controller:
        base = {k: v for k, v in table.items() if k != "type"}  # the scenario's own gains
    else:
        base = {}
    return {**base, "type": controller}


def baseline(
    env: gym.Env[Any, Any],
    controller: str = "computed_torque",
    *,
    params: Mapping[str, Any] | None = None,
    episodes: int = 1,
    seed: int | None = None,
) -> list[EpisodeStats]:
    """Run ``episodes`` episodes of ``env`` with the skelarm controller type
    ``controller`` choosing the actions.

    ``params`` is the controller's table (without ``type``); by default the scenario's
    ``[controller]`` table when it is of that type, else the type's defaults. ``seed``
    seeds the first reset. ``env`` is a `SkelarmEnv` or a wrapper of one (what
    ``gymnasium.make`` returns). An unknown controller type is a `ValueError` listing
    the registered ones.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    base = env.unwrapped
    if not isinstance(base, SkelarmEnv):
        raise TypeError(f"baseline needs a skelarm env, got {type(base).__name__}")
    scenario = base.problem.scenario
    sim = scenario.simulator
    table = _controller_table(base, controller, params)
    results = []
    for episode in range(episodes):
        env.reset(seed=seed if episode == 0 else None)
        skeleton = base.skeleton()
        with use_registry(scenario.registry):
            law = build_controller(
                table,
                skeleton=skeleton.clone(),
                task=base.episode_task(),
                dt=base.problem.dt,
                gravity=sim.gravity,
                friction=sim.friction,
                registry=scenario.registry,
            )
        law.reset(skeleton)
        dt = base.problem.dt
        total = 0.0
        info: dict[str, Any] = {}
        while True:
            t = base.time
            law.update(t, skeleton, dt)
            tau = law.control(t, skeleton)
            _, reward, terminated, truncated, info = env.step(tau)
            total += float(reward)
            skeleton.set_state(base.q, base.dq)
            if terminated or truncated:
                break
        results.append(
            EpisodeStats(
                episode_return=total,
                length=base.step_index,
                success=bool(info.get("is_success", False)),
                distance=float(info.get("distance", float("nan"))),
                log=base.log,
            )
        )
    return results
