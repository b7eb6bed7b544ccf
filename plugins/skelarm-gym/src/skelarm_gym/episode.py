"""An env episode as a skelarm run log.

The log has the channels of every skelarm run (``time``, ``q``, ``dq``, ``tau``,
``tip``), one frame per step plus the state now (its ``tau`` zero, the torque a
finished run records "next"), the arm's geometry, and in ``extra`` what
`skelarm.run_scenario` embeds — the scenario config (started at the episode's start,
aimed at its target, with ``[controller] type = "torque_sequence"`` holding the
applied torques), the run parameters and provenance — plus ``gym``: the return so far,
whether the episode ended and how. So the player replays it, `skelarm.rerun_log`
re-simulates it (bit for bit: the same plant step), and `skelarm.export_scenario_toml`
writes it as a scenario file.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skelarm import StateLog, scenario_from_config
from skelarm.scenario import RunSettings, run_metadata
from skelarm.simulate import base_channels
from skelarm_gym.plugin import TORQUE_SEQUENCE
from skelarm_gym.problem import EnvProblem, Start

__all__ = ["PRODUCER", "episode_log"]

PRODUCER = "skelarm-gym"


def _registry_with_replay(problem: EnvProblem) -> Any:
    """The scenario's registry, with ``torque_sequence`` in it (it is there whenever
    skelarm-gym's entry point was loaded; a hand-picked registry may lack it)."""
    registry = problem.scenario.registry
    if TORQUE_SEQUENCE.name not in registry.controllers:
        registry.controllers[TORQUE_SEQUENCE.name] = TORQUE_SEQUENCE
    return registry


def episode_log(
    problem: EnvProblem,
    start: Start,
    rec: NDArray[np.float64],
    steps: int,
    ended: Mapping[str, Any],
) -> StateLog:
    """The log of an episode that has taken ``steps`` steps, from its record ``rec``
    (frames × [t, q, dq, τ, tip], see `skelarm_gym.kernels`)."""
    n = problem.num_joints
    frames = rec[: steps + 1]
    torques = frames[:steps, 1 + 2 * n : 1 + 3 * n]
    config = problem.episode_config(start, torques)
    registry = _registry_with_replay(problem)
    scenario = scenario_from_config(config, source=problem.scenario.source, registry=registry)
    # Built directly, not by resolve_run: an episode may be shorter than one step's worth
    # of "run" the kernel accepts from a file (a log right after reset has no step).
    sim = scenario.simulator
    settings = RunSettings(
        duration=steps * problem.dt,
        dt=problem.dt,
        gravity=sim.gravity,
        enforce_limits=sim.enforce_limits,
        friction=sim.friction,
        integrator=sim.integrator,
        limits=sim.limits,
    )
    extra = run_metadata(scenario, settings)
    extra["run"]["loop"] = "gym"
    extra["gym"] = {
        "return": float(ended.get("return", 0.0)),
        "ended": bool(ended),
        "terminated": bool(ended.get("terminated", False)),
        "steps": steps,
    }
    channels = {
        "time": frames[:, 0],
        "q": frames[:, 1 : 1 + n],
        "dq": frames[:, 1 + n : 1 + 2 * n],
        "tau": frames[:, 1 + 2 * n : 1 + 3 * n],
        "tip": frames[:, 1 + 3 * n : 3 + 3 * n],
    }
    log = StateLog.from_channels(
        channels, geometry=problem.scenario.skeleton.model.to_dict(), extra=extra, producer=PRODUCER
    )
    for name, info in base_channels(n).items():
        log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
    return log
