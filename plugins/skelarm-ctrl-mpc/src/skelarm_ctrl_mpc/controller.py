"""`JointSpaceMPC`: joint-space model predictive control (``[controller] type = "mpc"``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm import ArmModel, ChannelInfo, Controller, JointReference, Skeleton, rnea
from skelarm.compiled import CompiledLaw
from skelarm.config import (
    ConfigError,
    Gain,
    Positive,
    PositiveGain,
    Problem,
    Vec2,
    expand_gain,
    structure,
)
from skelarm.task import Task
from skelarm_ctrl_mpc.clock import monotonic
from skelarm_ctrl_mpc.law import (
    COST,
    HEADER,
    ITERATIONS,
    SOLVED,
    STATUS,
    law_function,
    law_sizes,
    mpc_finish,
    mpc_prepare,
    mpc_update,
    params_views,
    state_views,
    work_views,
)
from skelarm_ctrl_mpc.solver import (
    COST_MODES,
    SOLVERS,
    STATUS_NAMES,
    MPCProblem,
    SolveResult,
    workspace_size,
)

TAU_REFERENCES = ("zero", "feedforward")
"""The values of ``[controller].tau_reference``."""

__all__ = [
    "DEFAULTS",
    "TAU_REFERENCES",
    "VOLATILE_CHANNELS",
    "JointSpaceMPC",
    "MPCParams",
    "build_mpc",
]

FloatArray = NDArray[np.float64]

MAX_HORIZON = 10_000
"""Longest prediction horizon (steps) the builder accepts."""
MAX_ITER = 10_000
"""Most Gauss–Newton iterations per control step the builder accepts."""
MAX_WEIGHT = 1e100
"""Largest cost weight the builder accepts. The cost and its Gauss–Newton Hessian are sums,
over up to `MAX_HORIZON` steps, of a weight times squared errors or squared sensitivities;
above about 1e154 (√ of the largest float) such a product overflows to inf and the solver
returns nothing useful (a weight of 1e308 gave zero torques, never converged). 1e100 keeps
1e200 of headroom for those squares; scaling every weight alike leaves the optimum unchanged,
so no sensible problem needs more."""

VOLATILE_CHANNELS = ("solve_time",)
"""Channels that hold wall-clock measurements (differ between otherwise identical runs)."""


@attrs.frozen
class MPCParams:
    """``[controller]`` keys of ``mpc`` (see `JointSpaceMPC` for meaning and units)."""

    horizon: int = 6
    q_weight: Gain = Gain(10.0)
    dq_weight: Gain = Gain(1.0)
    tau_weight: Gain = Gain(0.001)
    terminal_weight: Gain = Gain(50.0)
    tau_max: PositiveGain | None = None
    limit_weight: Gain = Gain(0.0)
    max_iter: int = 20
    cost: str = "joint_reference"
    dtau_weight: Gain = Gain(0.0)
    tau_reference: str = "zero"
    solver: str = "riccati"
    gravity: Vec2 | None = None
    friction: Gain | None = None
    dt: Positive = Positive(0.002)


DEFAULTS: dict[str, Any] = {
    "horizon": 6,
    "q_weight": 10.0,
    "dq_weight": 1.0,
    "tau_weight": 0.001,
    "terminal_weight": 50.0,
    "tau_max": None,
    "limit_weight": 0.0,
    "max_iter": 20,
    "cost": "joint_reference",
    "dtau_weight": 0.0,
    "tau_reference": "zero",
    "solver": "riccati",
}
"""Every key's default (``tau_max = None``: no torque bound)."""


class JointSpaceMPC(Controller):
    r"""Joint-space model predictive control with exact Gauss–Newton steps.

    At every control step, from the measured state x_0 = (q, q̇), solve

        min_{τ_0..τ_{N−1}}  Σ_{k=0}^{N−1} [ w_q‖e_k‖² + w_dq‖ė_k‖² + w_τ‖τ_k − τ_r,k‖² + w_Δτ‖τ_k − τ_{k−1}‖² ]
                            + Σ_{k=0}^{N} w_lim‖viol(q_k)‖² + w_f‖e_N‖²
        s.t.  q̈_k = FD(q_k, q̇_k, τ_k),  q̇_{k+1} = q̇_k + q̈_k dt,  q_{k+1} = q_k + q̇_{k+1} dt,
              −τ_max ≤ τ_k ≤ τ_max,

    and apply τ_0 (receding horizon). The prediction is the arm's own model with the
    scenario's gravity and friction, integrated by semi-implicit Euler at the
    simulator step dt (the default plant step, without the hard stops) — also when
    ``[simulator].integrator`` is ``"rk4"`` or ``.limits`` is ``"constraint"`` (SPEC §7;
    the plugin README says why).

    The law is compiled (`skelarm_ctrl_mpc.law`): `control`/`update` and the compiled
    run loop call the same functions (`compiled_law`).

    Cost modes (``cost``):

    * ``"joint_reference"`` (default): e_k = q_k − q_r(t + k dt), ė_k = q̇_k − q̇_r(t + k dt),
      following the task's joint reference.
    * ``"tip_target"``: e_k = p(q_k) − p* (tip position minus the task's target, m) and
      ė_k = q̇_k; no joint reference (and no IK) needed. ``q_weight`` and
      ``terminal_weight`` must be scalars here.

    viol(q) = max(0, q_min − q) + max(0, q − q_max) per joint. τ_{−1} is the torque
    applied at the previous step (on the first step: the torque that holds the initial
    pose against gravity). τ_r,k is what ``tau_weight`` pulls the torques toward:

    * ``tau_reference = "zero"`` (default): τ_r = 0, the textbook ‖τ_k‖². Under gravity
      this trades a steady-state sag for torque: with a short horizon the sag is large.
    * ``"feedforward"``: τ_r,k = ID(q_r,k, q̇_r,k, q̈_r,k) (the reference's own inverse
      dynamics, with the model's gravity and friction) for ``joint_reference``; the
      torque that holds the current pose against gravity for ``tip_target``. Only the
      effort beyond what the motion needs is penalised, so there is no sag.

    Solver: projected Gauss–Newton on the torque box (exact rollout Jacobians from
    forward-mode RNEA derivatives, the reduced GN system solved stage by stage by a
    Riccati recursion — or, with ``solver = "condensed"``, by one dense Cholesky —
    and Armijo backtracking along the projected arc), compiled with numba. Warm start: the
    previous solution shifted by one step, its last torque repeated; the first step
    starts from the torques that hold the initial pose against gravity.

    Keys of ``[controller]`` (weights: one number or one per joint, each in [0, 1e100]):

    ================  ==========  ==========================================================
    key               default     meaning
    ================  ==========  ==========================================================
    horizon           6           N, prediction steps (integer >= 1); lookahead N·dt s
    q_weight          10          w_q on the position error (1/rad², or 1/m² for tip_target)
    dq_weight         1           w_dq on the velocity error (s²/rad²)
    tau_weight        0.001       w_τ on τ − τ_r (1/(N·m)²)
    terminal_weight   50          w_f on the final position error (as q_weight)
    tau_max           none        hard torque bound ±tau_max (N·m, > 0); none: unbounded
    limit_weight      0           w_lim on joint-limit violation in the prediction (1/rad²)
    max_iter          20          Gauss–Newton iterations per control step (integer >= 1)
    cost              "joint_reference"  or "tip_target" (see above)
    dtau_weight       0           w_Δτ on torque changes between steps (1/(N·m)²)
    tau_reference     "zero"      τ_r: "zero" or "feedforward" (see above)
    solver            "riccati"   "riccati" (O(N n³) per iteration) or "condensed" (O(N³ n³));
                                  both take the same steps to the same optimum
    ================  ==========  ==========================================================

    The prediction's step, gravity and friction are the scenario's: the kernel passes
    ``[simulator].dt``, ``.gravity`` and ``.friction`` to the builder (as ``params["dt"]``,
    ``["gravity"]``, ``["friction"]``); they are not ``[controller]`` keys.

    Channels logged every frame:

    * ``q_ref`` (rad) and ``error`` (q_r − q, rad), columns q1..qn — ``joint_reference``;
      ``tip_ref`` (m) and ``tip_error`` (p* − p, m), columns x, y — ``tip_target``.
    * ``solve_time`` (s): wall-clock time of this step's `solve_mpc` call, read inside
      the compiled law (`skelarm_ctrl_mpc.clock`; NaN without ``clock_gettime``) —
      volatile: differs between re-runs; every other channel is bit-identical.
    * ``iterations``: Gauss–Newton iterations taken; ``cost``: J at the solution;
      ``converged``: 1 if the solver met its convergence test, 0 if it stopped on
      ``max_iter`` or could not make progress.
    """

    def __init__(
        self,
        model: ArmModel,
        *,
        dt: float,
        reference: JointReference | None = None,
        target: ArrayLike | None = None,
        horizon: int = 6,
        q_weight: ArrayLike = 10.0,
        dq_weight: ArrayLike = 1.0,
        tau_weight: ArrayLike = 0.001,
        terminal_weight: ArrayLike = 50.0,
        tau_max: ArrayLike | None = None,
        limit_weight: ArrayLike = 0.0,
        max_iter: int = 20,
        cost: str = "joint_reference",
        dtau_weight: ArrayLike = 0.0,
        tau_reference: str = "zero",
        solver: str = "riccati",
        gravity: ArrayLike = (0.0, 0.0),
        friction: ArrayLike = 0.0,
        task: Task | None = None,
    ):
        if cost == "joint_reference" and reference is None:
            raise ValueError("cost 'joint_reference' needs a joint reference")
        if cost == "tip_target" and target is None:
            raise ValueError("cost 'tip_target' needs a target")
        if tau_reference not in TAU_REFERENCES:
            raise ValueError(
                f"tau_reference must be one of {TAU_REFERENCES}, got {tau_reference!r}"
            )
        n = model.num_joints
        self.model = model
        self.dt = float(dt)
        self.problem = MPCProblem(
            model,
            horizon=horizon,
            dt=dt,
            q_weight=q_weight,
            dq_weight=dq_weight,
            tau_weight=tau_weight,
            terminal_weight=terminal_weight,
            limit_weight=limit_weight,
            dtau_weight=dtau_weight,
            tau_max=tau_max,
            cost=cost,
            gravity=gravity,
            friction=friction,
            max_iter=max_iter,
            solver=solver,
        )
        self.cost_mode = cost
        self.tau_reference = tau_reference
        self.horizon = int(horizon)
        self._task = task
        self._retargeted = False
        joints = tuple(f"q{i + 1}" for i in range(n))
        info = {
            "solve_time": ChannelInfo("s", "MPC solve time"),
            "iterations": ChannelInfo("", "MPC iterations"),
            "cost": ChannelInfo("", "MPC cost"),
            "converged": ChannelInfo("", "MPC converged (1/0)"),
        }
        if cost == "joint_reference":
            info = {
                "q_ref": ChannelInfo("rad", "joint reference", joints),
                "error": ChannelInfo("rad", "tracking error", joints),
                **info,
            }
        else:
            info = {
                "tip_ref": ChannelInfo("m", "tip target", ("x", "y")),
                "tip_error": ChannelInfo("m", "tip error", ("x", "y")),
                **info,
            }
        self._channel_info = info
        self._law = self._make_law()
        if target is not None:
            self._target[:] = np.array(target, dtype=float).reshape(2)
        self._set_reference(reference, 0.0)
        self.reset(Skeleton(model))

    def _make_law(self) -> CompiledLaw:
        """The law's arrays (layout: `skelarm_ctrl_mpc.law`), filled from `problem`;
        binds this controller's views of them."""
        pb = self.problem
        n = self.model.num_joints
        N = self.horizon
        floats, ints = workspace_size(N, n, pb.solver)
        sizes = law_sizes(n, N, floats, ints)
        params = np.zeros(sizes[0])
        mode = COST_MODES.index(self.cost_mode)
        feedforward = self.tau_reference == "feedforward"
        params[:HEADER] = [n, N, mode, feedforward, pb.model.base_length, floats, ints, 0.0]
        law = CompiledLaw(
            law_function(pb.solver),
            mpc_update,
            params=params,
            state=np.zeros(sizes[1]),
            channels=self._channel_info,
            work=np.zeros(sizes[2]),
            num_joints=n,
            # A step interpreted (for skelarm.compiled.choose_tier): measured 3.5 ms for
            # 2 joints and a horizon of 6 (0.75x the 4.7 ms before the solver used the
            # step's structure, ratio in one process), growing with the horizon's n²N
            # matrix entries.
            interpreted_cost=1.5e-4 * n * n * N,
        )
        P, weights, lo, hi, gravity, friction, settings, self._target = params_views(law.params)
        self._t0, self._tau_prev, self._warm = state_views(law.params, law.state)
        views = work_views(law.params, law.work)
        self._Qr, self._DQr, self._Tr, self._U, self._Q, self._DQ = views[2:8]
        P[:] = pb.model.packed
        weights[:] = pb.weights
        lo[:] = -pb.tau_max
        hi[:] = pb.tau_max
        gravity[:] = pb.gravity
        friction[:] = pb.friction
        settings[:] = pb.settings
        settings[4] = 1.0  # τ_{−1} is always given: the holding torque on the first step
        return law

    # ----------------------------------------------------------------------------------
    # Reference handling
    # ----------------------------------------------------------------------------------
    def _set_reference(self, reference: JointReference | None, t0: float) -> None:
        """Tabulate the reference on the control grid t0 + k·dt (the loop's own floats):
        the law's ``ref`` table [q_r, q̇_r, τ_r] per row (`skelarm_ctrl_mpc.law`)."""
        self._reference = reference
        self._t0[0] = t0
        n = self.model.num_joints
        if reference is None:
            self._law.reference = np.zeros((1, 3 * n))
            return
        count = math.ceil(reference.duration / self.dt) + 2
        samples = [reference.sample(k * self.dt) for k in range(count)]
        table = np.zeros((count, 3 * n))
        # The last row lies past the reference's end: the final pose at rest, held for
        # every later time.
        table[:, :n] = [s[0] for s in samples]
        table[:, n : 2 * n] = [s[1] for s in samples]
        if self.tau_reference == "feedforward":
            ddq = np.array([s[2] for s in samples], dtype=float)
            ddq[-1] = 0.0
            table[:, 2 * n :] = rnea(
                self.model, table[:, :n], table[:, n : 2 * n], ddq,
                gravity=self.problem.gravity, friction=self.problem.friction,
            )  # fmt: skip
        self._law.reference = table

    # ----------------------------------------------------------------------------------
    # Controller protocol
    # ----------------------------------------------------------------------------------
    def reset(self, skeleton: Skeleton) -> None:
        """Forget the previous solution; the first guess holds the pose against gravity.

        After `set_target` (joint_reference), the reference toward the new target is
        rebuilt from this state, starting at t = 0.
        """
        if self._retargeted and self._task is not None:
            self._set_reference(self._task.joint_reference(skeleton, self.dt), 0.0)
        hold = rnea(
            self.model, skeleton.q, np.zeros(self.model.num_joints), np.zeros(self.model.num_joints),
            gravity=self.problem.gravity, friction=self.problem.friction,
        )  # fmt: skip
        hold = np.clip(hold, -self.problem.tau_max, self.problem.tau_max)
        self._law.work[:] = 0.0  # no solution pending, none since the reset
        self._warm[:] = hold
        # Before the first step the arm was (notionally) held still by ``hold``.
        self._tau_prev[:] = hold
        self._q_last = skeleton.q.copy()
        self._dq_last = skeleton.dq.copy()
        self._t_last = 0.0

    def compiled_law(self) -> CompiledLaw | None:
        """The law (`skelarm_ctrl_mpc.law`) with this controller's arrays; None when a
        subclass swaps the solver (`solve_horizon`): that runs the Python loop."""
        return None if self._swapped_solver() else self._law

    def _swapped_solver(self) -> bool:
        return type(self).solve_horizon is not JointSpaceMPC.solve_horizon

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """Shift the last solution one step earlier: the next solve's warm start."""
        self._law.advance(t, dt, skeleton.model.packed, skeleton.q, skeleton.dq)

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """Solve the horizon problem from the current state and return its first torque."""
        q = skeleton.q
        dq = skeleton.dq
        self._q_last, self._dq_last, self._t_last = q.copy(), dq.copy(), t
        if not self._swapped_solver():
            return self._law.control(t, skeleton.model.packed, q, dq)
        # The law with the subclass's solver in the middle (`mpc_law` = prepare, solve,
        # finish): the same reference look-up, outputs and channels.
        law = self._law
        mpc_prepare(t, q, dq, law.params, law.state, law.reference, law.work)
        start = monotonic()
        result = self.solve_horizon(q, dq)
        elapsed = monotonic() - start
        self._U[:] = result.tau
        self._Q[:] = result.q
        self._DQ[:] = result.dq
        law.work[COST] = result.cost
        law.work[ITERATIONS] = result.iterations
        law.work[STATUS] = STATUS_NAMES.index(result.status)
        mpc_finish(elapsed, law.params, law.state, law.work, law.tau, law.chan)
        return law.tau.copy()

    def solve_horizon(self, q: FloatArray, dq: FloatArray) -> SolveResult:
        """The optimal torque sequence from (q, q̇) for the current reference or target,
        starting from the warm start (subclasses may swap the solver, e.g. for benchmarks;
        such a subclass runs the Python loop)."""
        if self.cost_mode == "joint_reference":
            return self.problem.solve(
                q,
                dq,
                self._warm,
                q_ref=self._Qr,
                dq_ref=self._DQr,
                tau_ref=self._Tr,
                tau_prev=self._tau_prev,
            )
        return self.problem.solve(
            q, dq, self._warm, target=self._target, tau_ref=self._Tr, tau_prev=self._tau_prev
        )

    @property
    def horizon_reference(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q_r, q̇_r at t + k·dt (k = 0..N) and τ_r (k = 0..N−1) of the step being solved."""
        return self._Qr, self._DQr, self._Tr

    @property
    def previous_torque(self) -> FloatArray:
        """τ_{−1}: the torque applied at the previous step (the holding torque at first)."""
        return self._tau_prev.copy()

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """q_ref/error (or tip_ref/tip_error), solve_time, iterations, cost, converged."""
        return self._law.channel_values() if self._law.work[SOLVED] else {}

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        """Metadata of the channels of this cost mode."""
        return self._channel_info

    # ----------------------------------------------------------------------------------
    # Extras
    # ----------------------------------------------------------------------------------
    @property
    def solution(self) -> FloatArray | None:
        """The last solve's torque sequence (N, n), or None before the first solve."""
        return self._U.copy() if self._law.work[SOLVED] else None

    @property
    def last_result(self) -> SolveResult | None:
        """The last solve: torques, predicted states, cost, iterations, status."""
        work = self._law.work
        if not work[SOLVED]:
            return None
        return SolveResult(
            tau=self._U.copy(),
            q=self._Q.copy(),
            dq=self._DQ.copy(),
            cost=float(work[COST]),
            iterations=int(work[ITERATIONS]),
            status=STATUS_NAMES[int(work[STATUS])],
        )

    @property
    def warm_start(self) -> FloatArray:
        """The initial guess the next solve starts from (N, n)."""
        return self._warm.copy()

    def set_target(self, target: ArrayLike) -> None:
        """Move the goal. ``tip_target``: immediately. ``joint_reference``: the task's
        reference is rebuilt toward the new target from the last measured state."""
        pos = np.array(target, dtype=float).reshape(2)
        if self.cost_mode == "tip_target":
            self._target[:] = pos
            return
        if self._task is None:
            raise ValueError("this MPC has no task to rebuild its joint reference from")
        self._task = self._task.with_target(pos)
        start = Skeleton(self.model, self._q_last, self._dq_last)
        self._set_reference(self._task.joint_reference(start, self.dt), self._t_last)
        self._retargeted = True


def _problem(key: str, message: str) -> Problem:
    return Problem(("controller", key), message)


def build_mpc(
    params: dict[str, Any],
    skeleton: Skeleton,
    task: Task,
    *,
    controller_class: type[JointSpaceMPC] = JointSpaceMPC,
) -> JointSpaceMPC:
    """The ``mpc`` builder: validate ``[controller]`` and build a `JointSpaceMPC`
    (or a subclass, e.g. one that swaps `JointSpaceMPC.solve_horizon` for a benchmark)."""
    p = structure(params, MPCParams, path=("controller",))
    n = skeleton.num_joints
    problems: list[Problem] = []
    # Upper bounds too: the solver allocates per horizon step (2**63 - 1 would not fit).
    for key, value, most in (
        ("horizon", p.horizon, MAX_HORIZON),
        ("max_iter", p.max_iter, MAX_ITER),
    ):
        if value < 1:
            problems.append(_problem(key, f"must be >= 1, got {value}"))
        elif value > most:
            problems.append(_problem(key, f"must be <= {most}, got {value}"))
    if p.tau_reference not in TAU_REFERENCES:
        problems.append(
            _problem(
                "tau_reference",
                f"must be one of {', '.join(map(repr, TAU_REFERENCES))}, got {p.tau_reference!r}",
            )
        )
    if p.solver not in SOLVERS:
        problems.append(
            _problem("solver", f"must be one of {', '.join(map(repr, SOLVERS))}, got {p.solver!r}")
        )
    if p.cost not in COST_MODES:
        problems.append(
            _problem("cost", f"must be one of {', '.join(map(repr, COST_MODES))}, got {p.cost!r}")
        )
    if p.cost == "tip_target":
        for key in ("q_weight", "terminal_weight"):
            if not isinstance(getattr(p, key), float):
                problems.append(
                    _problem(
                        key,
                        "must be one number with cost = 'tip_target' (it weights the tip distance)",
                    )
                )
    gains: dict[str, FloatArray] = {}
    for key in (
        "q_weight",
        "dq_weight",
        "tau_weight",
        "terminal_weight",
        "limit_weight",
        "dtau_weight",
    ):
        try:
            gains[key] = expand_gain(getattr(p, key), n, ("controller", key))
        except ConfigError as exc:
            problems += exc.problems
        else:
            if np.any(gains[key] > MAX_WEIGHT):
                problems.append(
                    _problem(key, f"must be <= {MAX_WEIGHT:g}, got {getattr(p, key)!r}")
                )
    tau_max = None
    if p.tau_max is not None:
        try:
            tau_max = expand_gain(p.tau_max, n, ("controller", "tau_max"))
        except ConfigError as exc:
            problems += exc.problems
    friction: ArrayLike = 0.0
    if p.friction is not None:
        try:
            friction = expand_gain(p.friction, n, ("controller", "friction"))
        except ConfigError as exc:
            problems += exc.problems
    if problems:
        raise ConfigError(problems)
    reference = target = None
    if p.cost == "joint_reference":
        reference = task.joint_reference(skeleton, p.dt)
    else:
        target = task.require_target()
    return controller_class(
        skeleton.model,
        dt=p.dt,
        reference=reference,
        target=target,
        horizon=p.horizon,
        max_iter=p.max_iter,
        cost=p.cost,
        tau_reference=p.tau_reference,
        solver=p.solver,
        tau_max=tau_max,
        gravity=(0.0, 0.0) if p.gravity is None else p.gravity,
        friction=friction,
        task=task,
        **gains,
    )
