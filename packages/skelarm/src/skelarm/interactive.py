"""What a live viewer does to a run, as data a re-run replays bit for bit.

A viewer (skelarm-gui) changes a running `Simulation` in two ways; both go into the
log, and `rerun_log` (through `replay_log`) applies them again at the same steps:

* **pushes** — a force on the tip is the kernel's tip force, the ``f_ext`` channel;
  a force F on any other point of a link acts on the joints as the torque Jₚᵀ F of
  that point (`point_force_torque`), logged as the ``tau_ext`` channel and added to
  the controller's torque by the plant (`Simulation.step`'s ``tau_ext``);
* **retargets** — switching the active target of a multi-target task mid-run
  (`retarget`), listed in ``extra["run"]["interactive"]["retargets"]`` as
  ``{"step": k, "target": i}`` (applied before step k); a loop of a periodic task
  (`restart`) is listed there too, as ``{"step": k, "restart": true}``.

A retarget keeps the motion smooth: an endpoint controller (`Retargetable`) just
moves its goal; any other controller is rebuilt from the config with ``[task].active``
set, ``[initial]`` the current state, and the task told the tip's current velocity
and acceleration (``[task].start_velocity`` / ``start_acceleration``, m/s and m/s²),
so the new plan starts from the motion in progress instead of from rest. The rebuilt
controller's clock starts at the retarget (`ShiftedClock`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.config import ConfigError, Problem
from skelarm.control import Controller, Retargetable
from skelarm.kinematics import forward_kinematics, jacobian, jdot_qdot
from skelarm.model import ArmModel, Skeleton
from skelarm.plugins import Registry
from skelarm.recording import ChannelInfo, StateLog
from skelarm.simulate import Simulation
from skelarm.task import multi_target_specs, with_active_target

__all__ = [
    "ShiftedClock",
    "point_force_torque",
    "replay_log",
    "restart",
    "retarget",
    "retargets_of",
]

FloatArray = NDArray[np.float64]


def point_force_torque(
    model: ArmModel, q: ArrayLike, link: int, distance: float, force: ArrayLike
) -> FloatArray:
    """Joint torques (n,) of a force ``force`` (N, (2,)) on link ``link`` (0-based) at
    ``distance`` (m) along it from its joint: τ = Jₚᵀ F, with Jₚ's column j the point
    relative to joint j turned by +90° for j ≤ ``link`` and zero beyond."""
    q = np.asarray(q, dtype=np.float64)
    kin = forward_kinematics(model, q)
    direction = np.array([np.cos(kin.angles[link]), np.sin(kin.angles[link])])
    point = kin.joints[link] + float(distance) * direction
    rel = point - kin.joints[: link + 1]  # (link+1, 2)
    f = np.asarray(force, dtype=np.float64).reshape(2)
    tau = np.zeros(model.num_joints)
    tau[: link + 1] = -rel[:, 1] * f[0] + rel[:, 0] * f[1]
    return tau


class ShiftedClock(Controller):
    """A controller built mid-run: it sees the time since ``t0`` as its own t."""

    def __init__(self, inner: Controller, t0: float) -> None:
        self.inner = inner
        self.t0 = float(t0)

    def reset(self, skeleton: Skeleton) -> None:
        """Reset the wrapped controller."""
        self.inner.reset(skeleton)

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """The wrapped controller's update at its own time ``t - t0``."""
        self.inner.update(t - self.t0, skeleton, dt)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """The wrapped controller's torque at its own time ``t - t0``."""
        return self.inner.control(t - self.t0, skeleton)

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """The wrapped controller's channels."""
        return self.inner.log_channels()

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        """The wrapped controller's channel units and labels."""
        return self.inner.channel_info()


def retarget(
    simulation: Simulation,
    config: Mapping[str, Any],
    index: int,
    *,
    previous_dq: ArrayLike,
    registry: Registry | None = None,
    source: str | None = None,
) -> Any:
    """Switch a running ``simulation`` of the multi-target scenario ``config`` to target
    ``index`` (0-based) now; returns the `Scenario` now in force (its task, overlay).

    ``previous_dq`` is the joint velocity one step ago (the last recorded frame's), so
    the plant's current acceleration is (q̇ − previous_dq) / dt exactly (the last
    semi-implicit Euler step's). Raises `ConfigError` when the new plan cannot be built.
    """
    from skelarm.scenario import scenario_from_config

    new = with_active_target(config, index)
    controller = simulation.controller
    inner = controller.inner if isinstance(controller, ShiftedClock) else controller
    if isinstance(inner, Retargetable):
        scenario = scenario_from_config(new, source=source, registry=registry)
        assert scenario.task is not None and scenario.task.target is not None
        inner.set_target(np.array(scenario.task.target, dtype=np.float64))
        return scenario
    here = simulation.skeleton
    model = here.model
    ddq = (here.dq - np.asarray(previous_dq, dtype=np.float64)) / simulation.dt
    velocity = jacobian(model, here.q) @ here.dq
    acceleration = jacobian(model, here.q) @ ddq + jdot_qdot(model, here.q, here.dq)
    new["initial"] = {"q": np.rad2deg(here.q).tolist(), "dq": np.rad2deg(here.dq).tolist()}
    new["task"]["start_velocity"] = velocity.tolist()
    new["task"]["start_acceleration"] = acceleration.tolist()
    scenario = scenario_from_config(new, source=source, registry=registry)
    fresh = scenario.take_controller(simulation.dt)
    fresh.reset(here)
    simulation.controller = ShiftedClock(fresh, simulation.time)
    return scenario


def restart(simulation: Simulation, scenario: Any) -> None:
    """Start ``scenario``'s task over now from the current state (a loop of a periodic
    task): a fresh controller from its config, its clock starting now."""
    fresh = scenario.take_controller(simulation.dt)
    fresh.reset(simulation.skeleton)
    simulation.controller = ShiftedClock(fresh, simulation.time)


def retargets_of(log: StateLog, steps: int, targets: int) -> list[tuple[int, int | None]]:
    """The validated ``(step, target)`` retargets of ``log`` (empty when it has none;
    target None for a restart).

    Each entry of ``extra["run"]["interactive"]["retargets"]`` is ``{"step": k,
    "target": i}`` (or the older ``[time, i]``) with 0 < k <= ``steps`` and
    0 <= i < ``targets``, or ``{"step": k, "restart": true}``; anything else is a
    `ConfigError` naming the entry.
    """
    run = log.extra.get("run", {})
    interactive = run.get("interactive", {}) if isinstance(run, Mapping) else {}
    raw = interactive.get("retargets", []) if isinstance(interactive, Mapping) else []
    path: tuple[str | int, ...] = ("run", "interactive", "retargets")
    source = _source(log)
    if not isinstance(raw, list):
        raise ConfigError([Problem(path, f"must be a list, got {type(raw).__name__}")], source)
    dt = run.get("dt") if isinstance(run, Mapping) else None
    out: list[tuple[int, int | None]] = []
    for i, entry in enumerate(raw):
        step: Any
        target: Any
        if isinstance(entry, Mapping) and entry.get("restart") is True and "target" not in entry:
            step = entry.get("step")
            if isinstance(step, int) and not isinstance(step, bool) and 0 < step <= steps:
                out.append((step, None))
                continue
            target = None
        elif isinstance(entry, Mapping):
            step, target = entry.get("step"), entry.get("target")
        elif (
            isinstance(entry, list)
            and len(entry) == 2
            and isinstance(entry[0], int | float)
            and not isinstance(entry[0], bool)
            and abs(entry[0]) < 1e300  # also False for NaN; a huge int is not converted
            and isinstance(dt, float)
            and dt > 0
            and math.isfinite(entry[0] / dt)
        ):
            step, target = round(entry[0] / dt), entry[1]
            target = int(target) if isinstance(target, float) and target.is_integer() else target
        else:
            step = target = None
        ok = (
            isinstance(step, int)
            and not isinstance(step, bool)
            and 0 < step <= steps
            and isinstance(target, int)
            and not isinstance(target, bool)
            and 0 <= target < targets
        )
        if not ok:
            raise ConfigError(
                [
                    Problem(
                        (*path, i), f"must be {{step = 1..{steps}, target = index}}, got {entry!r}"
                    )
                ],
                source,
            )
        out.append((int(step), int(target)))
    if [s for s, _ in out] != sorted(s for s, _ in out):
        raise ConfigError([Problem(path, "must be in step order")], source)
    return out


def _inputs(log: StateLog, name: str, steps: int, width: int) -> FloatArray | None:
    if name not in log.channels:
        return None
    values = np.asarray(log[name], dtype=np.float64)
    if values.shape not in ((steps, width), (steps + 1, width)):
        raise ConfigError(
            [
                Problem(
                    ("channels", name), f"has shape {values.shape}, expected ({steps + 1}, {width})"
                )
            ],
            _source(log),
        )
    if not np.all(np.isfinite(values)):
        # An input the recording could not have applied: bad input, not a diverged run.
        row = int(np.argmin(np.all(np.isfinite(values), axis=1)))
        raise ConfigError(
            [Problem(("channels", name), f"must be finite, row {row} is {values[row].tolist()}")],
            _source(log),
        )
    return values


def _source(log: StateLog) -> str:
    """What a replay's errors name: the log file (or "log" for one made in memory)."""
    return f"{log.path} (embedded run parameters)" if log.path is not None else "log"


def replay_log(
    log: StateLog,
    *,
    registry: Registry | None = None,
    progress: Any = None,
) -> StateLog:
    """Re-simulate an interactive recording: its pushes (``f_ext``, ``tau_ext``) and
    retargets applied at the steps they happened (what `rerun_log` calls for such a log)."""
    from skelarm.scenario import _run_arguments, resolve_run, run_metadata, scenario_from_log

    scenario, _ = scenario_from_log(log, registry=registry)
    arguments = _run_arguments(log)
    settings = resolve_run(scenario, gravity=arguments.pop("grav_vec", None), **arguments)
    steps = settings.steps
    n = scenario.skeleton.num_joints
    forces = _inputs(log, "f_ext", steps, 2)
    torques = _inputs(log, "tau_ext", steps, n)
    task = scenario.task
    count = len(multi_target_specs(task)) if task is not None and "targets" in task.params else 0
    events = dict(retargets_of(log, steps, count))
    sim = Simulation(
        scenario.skeleton,
        scenario.take_controller(settings.dt, gravity=settings.gravity, friction=settings.friction),
        dt=settings.dt,
        gravity=settings.gravity,
        enforce_limits=settings.enforce_limits,
        friction=settings.friction,
        extra=run_metadata(scenario, settings),
        record_external_force=forces is not None,
        record_external_torque=torques is not None,
        integrator=settings.integrator,
        limits=settings.limits,
    )
    report_every = max(1, steps // 100)
    for k in range(steps + 1):
        event = events.get(k, -1)
        if event is None:
            restart(sim, scenario)
        elif event >= 0:
            retarget(
                sim,
                scenario.config,
                event,
                previous_dq=sim.log["dq"][-1],
                registry=scenario.registry,
                source=scenario.source,
            )
        f = None if forces is None or k >= len(forces) else forces[k]
        t = None if torques is None or k >= len(torques) else torques[k]
        if k == steps:
            sim.finish(f, t)
            break
        sim.step(f, t)
        if progress is not None and (k + 1) % report_every == 0:
            progress(k + 1, steps)
    if progress is not None:
        progress(steps, steps)
    return sim.log
