"""The ``periodic_curve`` task: the tip traces a closed curve, period after period.

Keys of ``[task]`` (besides the shared ``type`` and ``duration``):

| key | default | meaning |
|---|---|---|
| ``curve`` | required | a registered curve: ``circle``, ``ellipse``, ``lemniscate``, ``vertical_lemniscate``, ``rose`` or one a plugin adds |
| curve parameters | the curve's defaults | e.g. ``radius``, ``a``, ``b``, ``k`` (m or plain numbers); ``phase`` in degrees |
| ``period`` | duration / loops | time (s) of one trip round the curve |
| ``loops`` | 1 | trips round the curve; with ``period`` given, ``duration`` defaults to loops × period |
| ``center`` | ``[0, 0]`` | where the curve's origin sits (m) |
| ``start`` | ``"initial"`` | ``"on_path"`` starts the arm on the curve's first point (θ = 0), moving with it |
| ``ik_method`` | ``"lm_sugihara"`` | IK method that converts each sample to joint angles |

The tip reference is p(t) = center + c(θ), θ = 2πt/period, with ṗ = c′(θ) ω and
p̈ = c″(θ) ω², ω = 2π/period, from the curve's exact derivatives; it is converted to
q_r, q̇_r, q̈_r by `skelarm_tasks_reaching.reference.joint_reference_from_tip_path`
on the simulator's time grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import CurveSpec, Overlay, PathMarker, SampledJointReference, Skeleton, Task
from skelarm.config import ConfigError, Finite, Positive, Problem, Vec2, structure
from skelarm.kinematics import jacobian
from skelarm.plugins import get_registry
from skelarm_tasks_reaching.reference import joint_reference_from_tip_path, reference_grid
from skelarm_tasks_tracking.common import check_ik_method, check_start, pose_at_tip
from skelarm_tasks_tracking.curves import BUILTIN_CURVES

__all__ = [
    "PeriodicCurve",
    "available_curves",
    "build_periodic_reference",
    "periodic_curve",
    "periodic_initial_pose",
    "periodic_overlay",
    "validate_periodic",
]

FloatArray = NDArray[np.float64]

ANGLE_PARAMETERS = ("phase",)
"""Curve parameters given in degrees in a scenario file (radians for ``evaluate``)."""
OVERLAY_POINTS = 360


@attrs.frozen
class _PeriodicKeys:
    curve: str
    period: Positive | None = None
    loops: Positive = Positive(1.0)
    center: Vec2 = Vec2((0.0, 0.0))
    start: str = "initial"
    ik_method: str = "lm_sugihara"


TASK_KEYS = tuple(a.name for a in attrs.fields(_PeriodicKeys))


@attrs.frozen(eq=False)
class PeriodicCurve:
    """The validated keys of a ``periodic_curve`` task.

    ``parameters`` are the curve's keyword arguments in SI units (angles in rad);
    ``period`` is None when it follows from the duration (duration / loops).
    """

    spec: CurveSpec
    parameters: Mapping[str, float]
    center: FloatArray
    period: float | None
    loops: float
    start: str
    ik_method: str

    def period_for(self, duration: float) -> float:
        """The period (s) of a run lasting ``duration`` (s)."""
        return self.period if self.period is not None else duration / self.loops

    def path(self, times: ArrayLike, period: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Tip position (m), velocity (m/s) and acceleration (m/s²), each (K, 2), at ``times``."""
        omega = 2.0 * math.pi / period
        theta = omega * np.asarray(times, dtype=float).reshape(-1)
        c, dc, ddc = self.spec.evaluate(theta, **self.parameters)
        return self.center + c, omega * dc, omega**2 * ddc


def available_curves() -> dict[str, CurveSpec]:
    """The curves of the default registry, plus this distribution's built-ins if it lacks
    them (but not a built-in name that two plugins provide: the user must choose)."""
    registry = get_registry()
    curves = {
        spec.name: spec for spec in BUILTIN_CURVES if ("curve", spec.name) not in registry.conflicts
    }
    curves.update(registry.curves)
    return curves


def periodic_curve(task: Task) -> PeriodicCurve:
    """Validate the ``periodic_curve`` keys of ``task``; `ConfigError` lists every problem."""
    params = dict(task.params)
    fixed = {key: params.pop(key) for key in TASK_KEYS if key in params}
    keys = structure(fixed, _PeriodicKeys, path=("task",))
    problems = check_start(keys.start) + check_ik_method(keys.ik_method)
    get_registry().check_unambiguous("curve", keys.curve, ("task", "curve"))
    curves = available_curves()
    spec = curves.get(keys.curve)
    if spec is None:
        problems.append(
            Problem(("task", "curve"), f"is {keys.curve!r}; valid: {', '.join(sorted(curves))}")
        )
        raise ConfigError(problems)
    values = dict(spec.defaults)
    for key, value in params.items():
        if key not in spec.defaults:
            curve_keys = ", ".join(spec.defaults) or "none"
            problems.append(
                Problem(
                    ("task", key),
                    f"is not a key of periodic_curve (keys: {', '.join(TASK_KEYS)}) "
                    f"nor of curve {spec.name!r} (keys: {curve_keys})",
                )
            )
            continue
        try:
            number = structure(value, Finite, path=("task", key))
        except ConfigError as exc:
            problems += exc.problems
            continue
        values[key] = math.radians(number) if key in ANGLE_PARAMETERS else number
    if not problems:
        try:
            spec.evaluate(np.zeros(1), **values)
        except (TypeError, ValueError) as exc:
            problems.append(
                Problem(("task", "curve"), f"{spec.name!r} rejects its parameters: {exc}")
            )
    if problems:
        raise ConfigError(problems)
    return PeriodicCurve(
        spec=spec,
        parameters=values,
        center=np.array(keys.center, dtype=float),
        period=keys.period,
        loops=keys.loops,
        start=keys.start,
        ik_method=keys.ik_method,
    )


def validate_periodic(task: Task) -> Task:
    """Check the keys; with ``period`` given, ``duration`` defaults to loops × period."""
    curve = periodic_curve(task)
    if curve.period is not None:
        duration = curve.loops * curve.period
        if not math.isfinite(duration):
            raise ConfigError(
                [
                    Problem(
                        ("task", "period"),
                        f"× loops is not a finite duration ({curve.period:g} s × {curve.loops:g})",
                    )
                ]
            )
        return attrs.evolve(task, duration=duration)
    return task


def _finite_path(
    path: tuple[FloatArray, FloatArray, FloatArray],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The curve's (p, ṗ, p̈), refused when a parameter is so large that they overflow."""
    if not all(np.all(np.isfinite(part)) for part in path):
        raise ConfigError(
            [
                Problem(
                    ("task", "curve"),
                    "its position, velocity or acceleration overflows (a curve parameter, "
                    "or its speed round the curve, is too large)",
                )
            ]
        )
    return path


def build_periodic_reference(task: Task, skeleton: Skeleton, dt: float) -> SampledJointReference:
    """The joint reference that traces the curve for ``task.duration`` on the grid k·dt."""
    curve = periodic_curve(task)
    times = reference_grid(task.duration, dt)
    p, dp, ddp = _finite_path(curve.path(times, curve.period_for(task.duration)))
    return joint_reference_from_tip_path(
        skeleton, times, p, dp, ddp, ik_method=curve.ik_method, key_path=("task", "curve")
    )


def periodic_initial_pose(task: Task, skeleton: Skeleton) -> tuple[FloatArray, FloatArray] | None:
    """With ``start = "on_path"``, the state that puts the tip on the curve at θ = 0,
    already moving along it: q by IK, q̇ = J⁺ ṗ(0) (so tracking starts without a jolt)."""
    curve = periodic_curve(task)
    if curve.start != "on_path":
        return None
    p, dp, _ = _finite_path(curve.path(np.zeros(1), curve.period_for(task.duration)))
    q0 = pose_at_tip(skeleton, p[0], ik_method=curve.ik_method, what="the curve's first point")
    dq0 = np.linalg.pinv(jacobian(skeleton.model, q0)) @ dp[0]
    if not np.all(np.isfinite(dq0)):
        raise ConfigError(
            [Problem(("task", "curve"), f"its start velocity is too large for the arm ({dq0})")]
        )
    return q0, dq0


def periodic_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    """The whole curve, drawn closed and dashed."""
    curve = periodic_curve(task)
    # Sampling θ directly (period 2π "seconds") gives evenly spaced parameter values.
    theta = np.linspace(0.0, 2.0 * math.pi, OVERLAY_POINTS, endpoint=False)
    p, _, _ = curve.path(theta, 2.0 * math.pi)
    return Overlay(
        paths=[PathMarker(p, color="gray", style="dashed", label=curve.spec.name, closed=True)]
    )
