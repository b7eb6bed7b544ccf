"""The fixed-step simulation loop: controller → record → integrate, with hard stops.

Each step k (t = k·dt), in this order: ``controller.update(t, sk, dt)``;
``tau = controller.control(t, sk)``; the frame (t, q, q̇, τ, tip, controller
channels) is recorded; the plant advances one step (semi-implicit Euler by default,
or RK4; limits as clamps or constraints: `skelarm.integrators`). After the
last step a final frame records the state at t_end with the torque the controller
would apply next, so a run of ``round(duration / dt)`` steps has that many + 1 frames.

A non-finite torque or state stops the run with a `SimulationError` that names the
time, the step and the quantity, and carries the frames recorded so far.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import lazyjit
from skelarm.control import Controller
from skelarm.dynamics import _friction
from skelarm.integrators import NO_LIMITS, advance, integrator_code, limits_code
from skelarm.kinematics import tip_position
from skelarm.model import ArmModel, Skeleton
from skelarm.recording import ChannelInfo, StateLog

__all__ = [
    "LOOPS",
    "ControllerError",
    "RunInterrupted",
    "Simulation",
    "SimulationError",
    "base_channels",
    "plant_terms",
    "simulate_controlled",
    "step_count",
]

FloatArray = NDArray[np.float64]
ProgressCallback = Callable[[int, int], None]

LOOPS: tuple[str, ...] = ("auto", "compiled", "interpreted", "python")
"""The run paths `simulate_controlled` (and `run_scenario`, ``skelarm run --loop``) offer."""


PLUGIN_FAULTS = (Exception, SystemExit)
"""What a controller's code may raise that stops the run as a `ControllerError` (with the
frames so far): any error, and ``sys.exit`` (which would end the process and lose the
frames). KeyboardInterrupt is not one: Ctrl-C stops the run as `RunInterrupted`."""


class SimulationError(RuntimeError):
    """The run diverged (a non-finite torque or state). ``log`` holds the frames so far."""

    def __init__(self, message: str, *, time: float, step: int, quantity: str, log: StateLog):
        super().__init__(message)
        self.time = time
        self.step = step
        self.quantity = quantity
        self.log = log


class ControllerError(SimulationError):
    """The controller (plugin code) raised or returned something unusable mid-run.

    ``plugin`` names the controller's class and module; ``log`` holds the frames
    recorded before the fault, as for any `SimulationError`.
    """

    def __init__(self, message: str, *, plugin: str, **kwargs: Any):
        super().__init__(message, **kwargs)
        self.plugin = plugin


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``log`` holds the frames recorded so far (still a KeyboardInterrupt)."""

    def __init__(self, log: StateLog):
        super().__init__()
        self.log = log


def controller_fault(
    controller: Any, t: float, step: int, doing: str, exc: BaseException, log: StateLog
) -> ControllerError:
    """The `ControllerError` for ``exc`` raised by ``controller`` at step ``step`` (both
    loop paths word it the same way)."""
    kind = type(controller)
    plugin = f"{kind.__qualname__} ({kind.__module__})"
    return ControllerError(
        f"the controller {plugin} failed at t = {t:.6g} s (step {step}) "
        f"{doing}: {type(exc).__name__}: {exc}",
        plugin=plugin,
        time=t,
        step=step,
        quantity="controller",
        log=log,
    )


def step_count(duration: float, dt: float) -> int:
    """Number of integration steps of a run: round(duration / dt)."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if duration < 0:
        raise ValueError(f"duration must be >= 0, got {duration}")
    steps = duration / dt
    if not math.isfinite(steps):  # round() of inf/NaN is an OverflowError/ValueError saying neither
        raise ValueError(f"duration {duration!r} s at dt {dt!r} s is not a finite number of steps")
    return round(steps)


def base_channels(n: int) -> dict[str, ChannelInfo]:
    """The channels every run of an ``n``-joint arm logs (time, q, dq, tau, tip), by
    name, before the controller's own."""
    joints = tuple(f"q{i + 1}" for i in range(n))
    return {
        "time": ChannelInfo(unit="s", label="time"),
        "q": ChannelInfo(unit="rad", label="joint angle", columns=joints),
        "dq": ChannelInfo(unit="rad/s", label="joint velocity", columns=joints),
        "tau": ChannelInfo(unit="N·m", label="joint torque", columns=joints),
        "tip": ChannelInfo(unit="m", label="tip position", columns=("x", "y")),
    }


def plant_codes(integrator: str, limits: str) -> tuple[int, int]:
    """The kernel codes of an integrator and a limit model (`skelarm.integrators`);
    ValueError naming both when either is unknown."""
    try:
        return integrator_code(integrator), limits_code(limits)
    except ValueError:
        raise ValueError(
            f"unknown integrator {integrator!r} or limits {limits!r} "
            "(integrator: semi_implicit_euler, rk4; limits: clamp, constraint)"
        ) from None


def plant_terms(
    model: ArmModel, gravity: ArrayLike, friction: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """The gravity vector (2,) and the per-joint friction (n,) a run's plant steps with
    (``friction``: one value or one per joint; ValueError for another length)."""
    return np.array(gravity, dtype=np.float64).reshape(2), _friction(model, friction)


EXTERNAL_FORCE = ChannelInfo(unit="N", label="external tip force", columns=("fx", "fy"))


def _external_torque(n: int) -> ChannelInfo:
    columns = tuple(f"q{i + 1}" for i in range(n))
    return ChannelInfo(
        unit="N·m", label="external joint torque (a push on a link)", columns=columns
    )


class Simulation:
    """A controlled run advanced one step at a time (the GUI drives this directly;
    `simulate_controlled` runs it to the end).

    Works on a copy of ``skeleton``; ``self.skeleton`` is the live plant state.
    With ``record_external_force`` every frame also logs the tip force ``f_ext``; with
    ``record_external_torque`` the external joint torque ``tau_ext`` (a push on a link,
    see `skelarm.interactive`), which the plant adds to the controller's torque.
    ``integrator`` (``"semi_implicit_euler"`` or ``"rk4"``) and ``limits``
    (``"clamp"`` or ``"constraint"``, when ``enforce_limits``) pick the plant step.
    """

    def __init__(
        self,
        skeleton: Skeleton,
        controller: Controller,
        *,
        dt: float = 0.002,
        gravity: ArrayLike = (0.0, 0.0),
        enforce_limits: bool = True,
        friction: ArrayLike = 0.0,
        extra: Mapping[str, Any] | None = None,
        record_external_force: bool = False,
        record_external_torque: bool = False,
        producer: str = "skelarm",
        integrator: str = "semi_implicit_euler",
        limits: str = "clamp",
    ):
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self._integrator_code, self._limits_code = plant_codes(integrator, limits)
        # Stepped from Python, the loop calls kernels every step: compiled ones from the
        # first (the interpreted tier is for whole runs), so that a live session (the
        # GUI) compiles when it starts, not mid-run when a kernel's CALL_BUDGET runs out.
        lazyjit.materialize()
        self.integrator = integrator
        self.limits = limits
        self.initial = skeleton.clone()
        self.controller = controller
        self.dt = float(dt)
        self.gravity, self.friction = plant_terms(skeleton.model, gravity, friction)
        self.enforce_limits = bool(enforce_limits)
        self.record_external_force = record_external_force
        self.record_external_torque = record_external_torque
        self._extra = dict(extra or {})
        self._producer = producer
        self.reset()

    def reset(self) -> None:
        """Back to the initial state, time 0, an empty log; calls ``controller.reset``."""
        self.skeleton = self.initial.clone()
        self.step_index = 0
        self.log = StateLog(
            geometry=self.skeleton.model.to_dict(), producer=self._producer, extra=self._extra
        )
        channels = base_channels(self.skeleton.num_joints)
        if self.record_external_force:
            channels["f_ext"] = EXTERNAL_FORCE
        if self.record_external_torque:
            channels["tau_ext"] = _external_torque(self.skeleton.num_joints)
        # Plugin code and what it declares: a fault names the controller, as mid-run.
        try:
            channels.update(self.controller.channel_info())
            for name, info in channels.items():
                self.log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
        except PLUGIN_FAULTS as exc:
            raise self._plugin_fault("declaring its channels", exc) from exc
        try:
            self.controller.reset(self.skeleton)
        except PLUGIN_FAULTS as exc:
            raise self._plugin_fault("resetting", exc) from exc

    @property
    def time(self) -> float:
        """Current simulation time k·dt (s)."""
        return self.step_index * self.dt

    def _fail(self, message: str, quantity: str) -> SimulationError:
        t = self.time
        return SimulationError(
            f"simulation diverged at t = {t:.6g} s (step {self.step_index}): {message}",
            time=t,
            step=self.step_index,
            quantity=quantity,
            log=self.log,
        )

    def _plugin_fault(self, doing: str, exc: BaseException) -> ControllerError:
        return controller_fault(self.controller, self.time, self.step_index, doing, exc, self.log)

    def _control_and_record(
        self, f_tip: FloatArray | None, tau_ext: FloatArray | None = None
    ) -> FloatArray:
        t, sk = self.time, self.skeleton
        # Plugin code runs here: any exception it raises becomes a ControllerError that
        # names it and keeps the frames (a partly recorded frame is not counted).
        try:
            self.controller.update(t, sk, self.dt)
            raw = self.controller.control(t, sk)
        except PLUGIN_FAULTS as exc:
            raise self._plugin_fault("computing the torque", exc) from exc
        try:
            tau = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise self._plugin_fault(f"returning the torque {raw!r}", exc) from exc
        if tau.shape != (sk.num_joints,):
            wrong = ValueError(f"shape {tau.shape}, expected ({sk.num_joints},): {raw!r}")
            raise self._plugin_fault("returning the torque", wrong)
        if not np.all(np.isfinite(tau)):
            raise self._fail(f"the controller returned a non-finite torque {tau.tolist()}", "tau")
        frame: dict[str, Any] = {
            "time": t,
            "q": sk._q,
            "dq": sk._dq,
            "tau": tau,
            "tip": tip_position(sk.model, sk._q),
        }
        if self.record_external_force:
            frame["f_ext"] = np.zeros(2) if f_tip is None else f_tip
        if self.record_external_torque:
            frame["tau_ext"] = np.zeros(sk.num_joints) if tau_ext is None else tau_ext
        try:
            frame.update(self.controller.log_channels())
            self.log.record(frame)
        except PLUGIN_FAULTS as exc:
            raise self._plugin_fault("logging its channels", exc) from exc
        return tau

    def step(self, f_tip: ArrayLike | None = None, tau_ext: ArrayLike | None = None) -> None:
        """Control, record the frame, and integrate one step (with tip force ``f_tip`` in N
        and external joint torque ``tau_ext`` in N·m added to the controller's)."""
        force = None if f_tip is None else np.asarray(f_tip, dtype=np.float64).reshape(2)
        push = None if tau_ext is None else np.asarray(tau_ext, dtype=np.float64).reshape(-1)
        tau = self._control_and_record(force, push)
        sk = self.skeleton
        # Read-only views, as the compiled loop's plant and every law see the state: one
        # compiled specialisation of the dynamics serves both loops.
        q, dq = advance(
            sk.model,
            sk.q,
            sk.dq,
            tau if push is None else tau + push,
            self.dt,
            gravity=self.gravity,
            f_tip=np.zeros(2) if force is None else force,
            friction=self.friction,
            integrator=self._integrator_code,
            limits=self._limits_code if self.enforce_limits else NO_LIMITS,
        )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise self._fail(
                f"the state became non-finite after integrating (q = {q.tolist()}, dq = {dq.tolist()})",
                "state",
            )
        sk.set_state(q, dq)
        self.step_index += 1

    def finish(self, f_tip: ArrayLike | None = None, tau_ext: ArrayLike | None = None) -> StateLog:
        """Record the final frame (state now, with the torque the controller would apply next)."""
        force = None if f_tip is None else np.asarray(f_tip, dtype=np.float64).reshape(2)
        push = None if tau_ext is None else np.asarray(tau_ext, dtype=np.float64).reshape(-1)
        self._control_and_record(force, push)
        return self.log


def simulate_controlled(
    skeleton: Skeleton,
    controller: Controller,
    *,
    duration: float,
    dt: float = 0.002,
    gravity: ArrayLike = (0.0, 0.0),
    enforce_limits: bool = True,
    friction: ArrayLike = 0.0,
    extra: Mapping[str, Any] | None = None,
    external_force: ArrayLike | None = None,
    progress: ProgressCallback | None = None,
    integrator: str = "semi_implicit_euler",
    limits: str = "clamp",
    python_loop: bool = False,
    loop: str = "auto",
) -> StateLog:
    """Run ``controller`` on a copy of ``skeleton`` for ``duration`` seconds.

    ``loop`` picks the path (`LOOPS`; the log's ``extra["run"]["loop"]`` says which ran):

    * ``"compiled"`` — the controller's compiled law (`Controller.compiled_law`) and
      the whole run in one compiled call (`skelarm.compiled.run_compiled`);
    * ``"interpreted"`` — that same loop, law and plant run as plain Python, without
      numba: faster than compiling them for a short run;
    * ``"python"`` — this module's step-by-step Python loop, the reference path
      (``python_loop=True`` says the same), and the only one for a controller without
      a compiled law;
    * ``"auto"`` — ``"python"`` without a compiled law, else ``"compiled"`` or
      ``"interpreted"``, whichever gets the run done sooner (`skelarm.compiled.choose_tier`).

    Every path gives the same results (bit for bit for the joint trackers, within
    1e-12 rad otherwise).

    Returns the `StateLog` of round(duration/dt) + 1 frames. ``external_force``, one
    tip force [fx, fy] (N) per step (a final extra row is allowed and used for the
    last frame), is applied during the run and logged as ``f_ext``.
    ``progress(done, total)`` is called now and then with the number of steps done.
    ``integrator`` and ``limits`` pick the plant step (see `Simulation`).
    Raises `SimulationError` (carrying the frames so far) when the run diverges,
    `ControllerError` (a SimulationError) when the controller raises or returns garbage,
    and `RunInterrupted` (a KeyboardInterrupt with the frames so far) on Ctrl-C.
    """
    steps = step_count(duration, dt)
    forces = None
    if external_force is not None:
        forces = np.asarray(external_force, dtype=np.float64)
        if forces.ndim != 2 or forces.shape[1] != 2 or forces.shape[0] not in (steps, steps + 1):
            raise ValueError(
                f"external_force needs shape ({steps}, 2) or ({steps + 1}, 2), got {forces.shape}"
            )
    integrator_id, limits_id = plant_codes(integrator, limits)
    extra = dict(extra or {})
    extra["run"] = dict(extra.get("run", {}))
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(map(repr, LOOPS))}, got {loop!r}")
    if python_loop:
        if loop not in ("auto", "python"):
            raise ValueError(f"python_loop=True contradicts loop={loop!r}")
        loop = "python"
    law = None
    if loop != "python" and type(controller).compiled_law is not Controller.compiled_law:
        work = skeleton.clone()
        try:
            controller.reset(work)
            law = controller.compiled_law()
        except PLUGIN_FAULTS as exc:
            empty = StateLog(geometry=work.model.to_dict(), extra=extra)
            raise controller_fault(controller, 0.0, 0, "resetting", exc, empty) from exc
    if law is None and loop in ("compiled", "interpreted"):
        kind = type(controller)
        raise ValueError(
            f"loop={loop!r} needs a controller with a compiled law; "
            f"{kind.__qualname__} ({kind.__module__}) offers none (use 'python' or 'auto')"
        )
    if law is not None:
        from skelarm.compiled import choose_tier, run_compiled

        limits_code = limits_id if enforce_limits else NO_LIMITS
        tier = choose_tier(law, steps, integrator_id, limits_code) if loop == "auto" else loop
        extra["run"]["loop"] = tier
        return run_compiled(
            work,
            controller,
            law,
            steps=steps,
            dt=dt,
            gravity=gravity,
            integrator=integrator_id,
            limits=limits_code,
            friction=friction,
            extra=extra,
            forces=forces,
            progress=progress,
            interpreted=tier == "interpreted",
        )
    extra["run"]["loop"] = "python"
    sim = Simulation(
        skeleton,
        controller,
        dt=dt,
        gravity=gravity,
        enforce_limits=enforce_limits,
        friction=friction,
        extra=extra,
        record_external_force=forces is not None,
        integrator=integrator,
        limits=limits,
    )
    report_every = max(1, steps // 100)
    try:
        for k in range(steps):
            sim.step(None if forces is None else forces[k])
            if progress is not None and (k + 1) % report_every == 0:
                progress(k + 1, steps)
    except KeyboardInterrupt:
        raise RunInterrupted(sim.log) from None
    final_force = None if forces is None or forces.shape[0] == steps else forces[steps]
    log = sim.finish(final_force)
    if progress is not None:
        progress(steps, steps)
    return log
