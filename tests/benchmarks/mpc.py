"""Benchmark of the ``mpc`` controller on the seed reach (a script, not a test).

Runs ``examples/reach.toml`` with ``[controller] type = "mpc"`` and prints, per
configuration, the per-step solve time (median, p95), iterations, the run's wall time
and the final tip error:

* ``gauss-newton`` — the project's solver (`skelarm_ctrl_mpc`), horizons 6 and 30 at
  dt 0.01, and horizon 10 at dt 0.002 (must finish the 2-s reach faster than real time);
* ``naive L-BFGS-B (FD)`` — the baseline: the same cost and model written the textbook
  way (a Python rollout over ``skelarm.forward_dynamics``) minimised by
  ``scipy.optimize.minimize(method="L-BFGS-B")`` with finite-difference gradients,
  ``maxiter`` 20, horizon 6;
* ``L-BFGS-B (exact grad)`` — the alternative design considered: the compiled cost and
  exact gradient of `MPCProblem` handed to scipy's L-BFGS-B (``maxiter`` 20).

Every variant warm-starts from the shifted previous solution.

Then the solver table (issue 16): the two Gauss–Newton solvers, ``riccati`` (stage-wise,
the default) and ``condensed`` (dense Hessian), on 2, 4 and 8 joints (the seed reach,
the four-joint reach, an eight-link arm) × horizons 10/20/30/50/100 at dt 0.01, with
``examples/controllers/mpc.toml``'s weights. Each row runs the reach closed loop with the
Riccati solver; at every step it times the Riccati solve and, on a sample of the steps
(every one while the condensed solver is cheap), the condensed solve of the very same
problem right before or after it (alternating), in CPU time of this thread
(``time.thread_time``: the machine is shared). Medians per step; the cost gap between the
two solutions is printed as a check. Usage::

    uv run python tests/benchmarks/mpc.py            # everything (~3 min)
    uv run python tests/benchmarks/mpc.py --quick    # no FD baseline, smaller samples (~1 min)
    uv run python tests/benchmarks/mpc.py --table    # only the solver table
"""

from __future__ import annotations

import argparse
import copy
import functools
import importlib.util
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

import skelarm_ctrl_mpc.plugin
import skelarm_tasks_reaching.plugin
from skelarm import (
    ControllerSpec,
    Registry,
    Skeleton,
    forward_dynamics,
    run_scenario,
    scenario_from_config,
)
from skelarm.config import load_toml
from skelarm_ctrl_mpc import JointSpaceMPC, MPCProblem, SolveResult
from skelarm_ctrl_mpc.controller import build_mpc

ROOT = Path(__file__).resolve().parents[2]
REACH = ROOT / "examples" / "reach.toml"
REGISTRY = Registry.from_plugins(skelarm_tasks_reaching.plugin, skelarm_ctrl_mpc.plugin)

FloatArray = NDArray[np.float64]


class NaiveLBFGSMPC(JointSpaceMPC):
    """The baseline: the textbook cost in Python, L-BFGS-B with finite-difference gradients."""

    def reset(self, skeleton: Skeleton) -> None:
        """Forget the solution and the optimality record."""
        super().reset(skeleton)
        self.cost_pairs: list[tuple[float, float]] = []

    def naive_cost(self, flat: FloatArray, q0: FloatArray, dq0: FloatArray) -> float:
        """J(U) by a plain Python rollout (same model, integrator and terms as MPCProblem)."""
        pb = self.problem
        w_q, w_dq, w_tau, w_f, w_lim, w_dtau = pb.weights
        n = self.model.num_joints
        U = flat.reshape(self.horizon, n)
        Qr, DQr, Tr = self.horizon_reference
        lo, hi = self.model.limits[:, 0], self.model.limits[:, 1]
        prev = self.previous_torque
        q, dq = q0.copy(), dq0.copy()
        cost = 0.0
        for k in range(self.horizon + 1):
            viol = np.minimum(q - lo, 0.0) + np.maximum(q - hi, 0.0)
            cost += float(np.sum(w_lim * viol**2))
            if k == self.horizon:
                cost += float(np.sum(w_f * (q - Qr[k]) ** 2))
                break
            tau = U[k]
            cost += float(np.sum(w_q * (q - Qr[k]) ** 2) + np.sum(w_dq * (dq - DQr[k]) ** 2))
            cost += float(np.sum(w_tau * (tau - Tr[k]) ** 2))
            before = U[k - 1] if k > 0 else prev
            cost += float(np.sum(w_dtau * (tau - before) ** 2))
            ddq = forward_dynamics(self.model, q, dq, tau, gravity=pb.gravity, friction=pb.friction)
            dq = dq + ddq * self.dt
            q = q + dq * self.dt
        return cost

    def solve_horizon(self, q: FloatArray, dq: FloatArray) -> SolveResult:
        """Minimise the Python cost with L-BFGS-B and finite-difference gradients."""
        bounds = [
            (-t if np.isfinite(t) else None, t if np.isfinite(t) else None)
            for t in self.problem.tau_max
        ]
        res = scipy.optimize.minimize(
            self.naive_cost,
            np.clip(self.warm_start, -self.problem.tau_max, self.problem.tau_max).ravel(),
            args=(q.copy(), dq.copy()),
            method="L-BFGS-B",
            bounds=bounds * self.horizon,
            options={"maxiter": 20},
        )
        U = res.x.reshape(self.horizon, -1)
        Q, DQ = self.problem.rollout(q, dq, U)
        status = "converged" if res.success else "max_iter"
        # Optimality check (not part of the comparison's timing, ~0.05 ms of ~100 ms):
        # the Gauss-Newton solution of the very same problem.
        Qr, DQr, Tr = self.horizon_reference
        best = self.problem.solve(
            q, dq, self.warm_start, q_ref=Qr, dq_ref=DQr, tau_ref=Tr, tau_prev=self.previous_torque
        )
        self.cost_pairs.append((float(res.fun), best.cost))
        return SolveResult(U, Q, DQ, float(res.fun), int(res.nit), status)


class ExactGradientLBFGSMPC(JointSpaceMPC):
    """The alternative design: scipy L-BFGS-B fed the compiled cost and exact gradient."""

    def solve_horizon(self, q: FloatArray, dq: FloatArray) -> SolveResult:
        """Minimise MPCProblem's cost with L-BFGS-B and its exact (sensitivity) gradient."""
        Qr, DQr, Tr = self.horizon_reference
        shape = (self.horizon, self.model.num_joints)
        prev = self.previous_torque

        def fun(flat: FloatArray) -> tuple[float, FloatArray]:
            cost, grad, _ = self.problem.cost_and_gradient(
                q, dq, flat.reshape(shape), q_ref=Qr, dq_ref=DQr, tau_ref=Tr, tau_prev=prev
            )
            return cost, grad.ravel()

        bounds = [
            (-t if np.isfinite(t) else None, t if np.isfinite(t) else None)
            for t in self.problem.tau_max
        ]
        res = scipy.optimize.minimize(
            fun,
            np.clip(self.warm_start, -self.problem.tau_max, self.problem.tau_max).ravel(),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds * self.horizon,
            options={"maxiter": 20},
        )
        U = res.x.reshape(shape)
        Q, DQ = self.problem.rollout(q, dq, U)
        return SolveResult(
            U, Q, DQ, float(res.fun), int(res.nit), "converged" if res.success else "max_iter"
        )


def _registry_with(name: str, cls: type[JointSpaceMPC]) -> Registry:
    """A registry whose ``mpc`` builds ``cls`` (same params and reference as the real one)."""
    registry = Registry.from_plugins(skelarm_tasks_reaching.plugin)
    registry.register(
        ControllerSpec("mpc", functools.partial(build_mpc, controller_class=cls), summary=name)
    )
    return registry


def run(label: str, registry: Registry, *, horizon: int, dt: float, **keys: Any) -> dict[str, Any]:
    """One reach; returns the table row."""
    config = copy.deepcopy(load_toml(REACH))
    config["controller"] = {"type": "mpc", "horizon": horizon, **keys}
    config.setdefault("simulator", {})["dt"] = dt
    scenario = scenario_from_config(config, source=str(REACH), registry=registry)
    target = scenario.task.require_target() if scenario.task else np.zeros(2)
    controller = scenario.controller  # run_scenario takes this very instance
    start = time.perf_counter()
    log = run_scenario(scenario)
    wall = time.perf_counter() - start
    solve = np.asarray(log["solve_time"])
    if isinstance(controller, NaiveLBFGSMPC):
        pairs = np.array(controller.cost_pairs)
        gap = (pairs[:, 0] - pairs[:, 1]) / pairs[:, 1]
        print(
            f"optimality on the baseline's {len(gap)} problems: J_naive / J_gauss-newton - 1 = "
            f"median {np.median(gap):.1e}, min {gap.min():.1e}, max {gap.max():.1e}"
        )
    return {
        "solver": label,
        "N": horizon,
        "dt": dt,
        "median_ms": 1e3 * float(np.median(solve)),
        "p95_ms": 1e3 * float(np.percentile(solve, 95)),
        "iters": float(np.mean(log["iterations"])),
        "converged": float(np.mean(log["converged"])),
        "wall_s": wall,
        "error_mm": 1e3 * float(np.linalg.norm(log["tip"][-1] - target)),
        "duration": float(log.time[-1]),
    }


def check_same_cost() -> float:
    """Largest relative gap between the baseline's Python cost and MPCProblem.cost."""
    config = copy.deepcopy(load_toml(REACH))
    config["controller"] = {
        "type": "mpc", "horizon": 6, "limit_weight": 3.0, "dtau_weight": 0.1, "tau_reference": "feedforward",
    }  # fmt: skip
    config["simulator"]["dt"] = 0.01
    registry = _registry_with("naive", NaiveLBFGSMPC)
    scenario = scenario_from_config(config, registry=registry)
    ctrl = scenario.build_controller()
    assert isinstance(ctrl, NaiveLBFGSMPC)
    sk = scenario.skeleton
    ctrl.reset(sk)
    ctrl.control(0.3, sk)
    ctrl.update(0.31, sk, 0.01)
    rng = np.random.default_rng(0)
    Qr, DQr, Tr = ctrl.horizon_reference
    gap = 0.0
    for _ in range(5):
        U = rng.normal(scale=2.0, size=(6, sk.num_joints))
        q = sk.q + rng.normal(scale=0.5, size=sk.num_joints)
        dq = rng.normal(size=sk.num_joints)
        a = ctrl.naive_cost(U.ravel(), q, dq)
        b = ctrl.problem.cost(
            q, dq, U, q_ref=Qr, dq_ref=DQr, tau_ref=Tr, tau_prev=ctrl.previous_torque
        )
        gap = max(gap, abs(a - b) / abs(b))
    return gap


# --------------------------------------------------------------------------------------
# The solver table: riccati vs condensed on the same problems
# --------------------------------------------------------------------------------------
CONTROLLER = load_toml(ROOT / "examples" / "controllers" / "mpc.toml")["controller"]
HORIZONS = (10, 20, 30, 50, 100)
TARGETS = {(2, 100): 1.0, (4, 50): 2.0, (8, 30): 5.0}
"""Median solve-time targets (ms) of issue 16, by (joints, horizon)."""


def _eight_link_arm() -> dict[str, Any]:
    """The eight-joint row's scenario: eight equal links reaching across the plane."""
    config = copy.deepcopy(load_toml(ROOT / "examples" / "reach_four_joint.toml"))
    link = {"length": 0.22, "mass": 0.5, "inertia": 0.004, "com": [0.11, 0.0]}
    config["skeleton"] = {"base_length": 0.1, "link": [dict(link) for _ in range(8)]}
    config["initial"] = {"q": [20.0, 20.0, 15.0, 15.0, 10.0, 10.0, 5.0, 5.0]}
    config["task"]["target"] = {"pos": [0.3, 1.2], "tolerance": 0.02}
    return config


ARMS = {
    2: lambda: load_toml(REACH),
    4: lambda: load_toml(ROOT / "examples" / "reach_four_joint.toml"),
    8: _eight_link_arm,
}


BEFORE_COMMIT = "96dd834ece667ff3c2be014e506cf6de216c4e2f"
"""The last commit of main before issue 16: its condensed solver is "today's"."""


def _solver_before() -> Any:
    """The solver module as it was at `BEFORE_COMMIT` (from git), or None without git."""
    path = "plugins/skelarm-ctrl-mpc/src/skelarm_ctrl_mpc/solver.py"
    try:
        source = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{BEFORE_COMMIT}:{path}"],
            check=True, capture_output=True, text=True,
        ).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    # A fixed path, so numba's cache serves the next run too.
    file = Path(tempfile.gettempdir()) / f"skelarm_mpc_solver_{BEFORE_COMMIT}.py"
    if not file.exists() or file.read_text() != source:
        file.write_text(source)
    spec = importlib.util.spec_from_file_location(file.stem, file)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[file.stem] = module
    spec.loader.exec_module(module)
    return module


BEFORE = _solver_before()


class TimedMPC(JointSpaceMPC):
    """Runs the Riccati solver; times it, and the condensed solver on the same problem."""

    budget = 1.5  # CPU seconds per row for the condensed solver
    with_before = False  # also time the solver as it was before issue 16 (every step)

    def reset(self, skeleton: Skeleton) -> None:
        """Start a row: fresh timings and a condensed twin of the problem."""
        super().reset(skeleton)
        pb = self.problem
        w = pb.weights
        self.dense = MPCProblem(
            self.model, horizon=pb.horizon, dt=pb.dt, q_weight=w[0], dq_weight=w[1],
            tau_weight=w[2], terminal_weight=w[3], limit_weight=w[4], dtau_weight=w[5],
            tau_max=None if np.all(np.isinf(pb.tau_max)) else pb.tau_max, cost=pb.cost_mode,
            gravity=pb.gravity, friction=pb.friction, max_iter=pb.max_iter, solver="condensed",
        )  # fmt: skip
        self.times: dict[str, list[float]] = {"riccati": [], "condensed": [], "before": []}
        self.before = None
        if BEFORE is not None and self.with_before:
            self.before = BEFORE.MPCProblem(
                self.model, horizon=pb.horizon, dt=pb.dt, q_weight=w[0], dq_weight=w[1],
                tau_weight=w[2], terminal_weight=w[3], limit_weight=w[4], dtau_weight=w[5],
                tau_max=None if np.all(np.isinf(pb.tau_max)) else pb.tau_max,
                cost=pb.cost_mode, gravity=pb.gravity, friction=pb.friction,
                max_iter=pb.max_iter,
            )  # fmt: skip
        self.gaps: list[float] = []
        self.iterations: list[int] = []
        self.stride = 1
        self.steps = 0

    def solve_horizon(self, q: FloatArray, dq: FloatArray) -> SolveResult:
        """The Riccati solution (applied); the condensed one on sampled steps (timed only)."""
        Qr, DQr, Tr = self.horizon_reference
        kw = dict(q_ref=Qr, dq_ref=DQr, tau_ref=Tr, tau_prev=self.previous_torque)
        warm = self.warm_start
        sample = self.steps % self.stride == 0
        dense_first = sample and len(self.times["condensed"]) % 2 == 1
        if dense_first:
            dense = self._timed("condensed", q, dq, warm, kw)
        result = self._timed("riccati", q, dq, warm, kw)
        if sample and not dense_first:
            dense = self._timed("condensed", q, dq, warm, kw)
        if self.before is not None:
            before = self._timed("before", q, dq, warm, kw)
            self.gaps.append(abs(before.cost - result.cost) / abs(before.cost))
        if sample:
            self.gaps.append(abs(dense.cost - result.cost) / abs(dense.cost))
            # Spread the condensed budget over the run's ~200 steps; at least 3 samples.
            each = sum(self.times["condensed"]) / len(self.times["condensed"])
            self.stride = min(66, max(1, math.ceil(each * 200 / self.budget)))
        self.iterations.append(result.iterations)
        self.steps += 1
        return result

    def _timed(
        self, solver: str, q: FloatArray, dq: FloatArray, warm: FloatArray, kw: dict[str, Any]
    ) -> SolveResult:
        problem = {"riccati": self.problem, "condensed": self.dense, "before": self.before}[solver]
        start = time.thread_time()
        result = problem.solve(q, dq, warm, **kw)
        self.times[solver].append(time.thread_time() - start)
        return result


def solver_row(joints: int, horizon: int) -> dict[str, Any]:
    """One (joints, horizon) cell of the table for both solvers."""
    config = copy.deepcopy(ARMS[joints]())
    config["controller"] = {**CONTROLLER, "horizon": horizon}
    config["simulator"]["dt"] = 0.01
    scenario = scenario_from_config(config, registry=_registry_with("timed", TimedMPC))
    controller = scenario.controller
    assert isinstance(controller, TimedMPC)
    run_scenario(scenario)
    times = controller.times
    return {
        "joints": joints,
        "N": horizon,
        "riccati": 1e3 * float(np.median(times["riccati"])),
        "condensed": 1e3 * float(np.median(times["condensed"])),
        "before": 1e3 * float(np.median(times["before"])) if times["before"] else math.nan,
        "samples": (len(times["riccati"]), len(times["condensed"])),
        "gap": max(controller.gaps),
        "iters": float(np.mean(controller.iterations)),
    }


def solver_table(quick: bool) -> None:
    """Print the joints × horizon table of median solve times for both solvers."""
    TimedMPC.budget = 0.5 if quick else 1.5
    solver_row(2, 10)  # load the compiled kernels once
    rows = {(j, N): solver_row(j, N) for j in ARMS for N in HORIZONS}
    print()
    print("median solve per step (ms), dt 0.01, examples/controllers/mpc.toml weights:")
    print("riccati / condensed; samples riccati/condensed; max |J_r - J_c| / J_c; mean iterations")
    header = f"{'joints':>6} " + "".join(f"{'h' + str(N):>22}" for N in HORIZONS)
    print(header)
    print("-" * len(header))
    for j in ARMS:
        cells = "".join(
            f"{rows[j, N]['riccati']:>10.3f} / {rows[j, N]['condensed']:<9.3f}" for N in HORIZONS
        )
        print(f"{j:>6} {cells}")
    print()
    for (j, N), r in rows.items():
        print(
            f"  {j} joints h{N:<3}: samples {r['samples'][0]}/{r['samples'][1]}, "
            f"cost gap {r['gap']:.1e}, iterations {r['iters']:.2f}, "
            f"speed-up {r['condensed'] / r['riccati']:.1f}x"
        )
    print()
    for (j, N), target in TARGETS.items():
        got = rows[j, N]["riccati"]
        verdict = "met" if got <= target else "MISSED"
        print(f"target {j} joints h{N}: {got:.3f} ms <= {target} ms: {verdict}")
    growth = rows[2, 100]["riccati"] / rows[2, 50]["riccati"]
    print(f"linear growth, 2 joints h100/h50: {growth:.2f}x (target <= 2.5x)")
    TimedMPC.with_before = True
    seed = [solver_row(2, 6) for _ in range(3)]
    TimedMPC.with_before = False
    ric = float(np.median([r["riccati"] for r in seed]))
    den = float(np.median([r["condensed"] for r in seed]))
    before = float(np.median([r["before"] for r in seed]))
    print(
        f"seed reach h6 (3 runs x 201 steps): riccati {ric:.4f} ms, condensed {den:.4f} ms, "
        f"before issue 16 ({BEFORE_COMMIT[:7]}) {before:.4f} ms; riccati / before "
        f"{ric / before:.2f} (target <= 1), riccati / condensed {ric / den:.2f}"
    )


def main() -> None:
    """Print the benchmark table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--quick", action="store_true", help="skip the finite-difference baseline, smaller samples"
    )
    parser.add_argument("--table", action="store_true", help="only the riccati/condensed table")
    args = parser.parse_args()
    if args.table:
        solver_table(args.quick)
        return

    print(f"baseline cost == MPCProblem cost: max relative gap {check_same_cost():.1e}")
    run("warm-up", REGISTRY, horizon=6, dt=0.01)  # load the compiled kernels once
    rows = [
        run("gauss-newton", REGISTRY, horizon=6, dt=0.01),
        run("gauss-newton", REGISTRY, horizon=30, dt=0.01),
        run("gauss-newton", REGISTRY, horizon=10, dt=0.002),
        run("gauss-newton, tau_max .05", REGISTRY, horizon=6, dt=0.01, tau_max=0.05),  # binds
    ]
    exact = _registry_with("exact", ExactGradientLBFGSMPC)
    rows += [
        run("L-BFGS-B (exact grad)", exact, horizon=6, dt=0.01),
        run("L-BFGS-B (exact grad)", exact, horizon=30, dt=0.01),
    ]
    if not args.quick:
        rows.append(
            run("naive L-BFGS-B (FD)", _registry_with("naive", NaiveLBFGSMPC), horizon=6, dt=0.01)
        )

    header = f"{'solver':<26}{'N':>4}{'dt':>7}{'median ms':>11}{'p95 ms':>9}{'iters':>7}{'conv':>6}{'wall s':>9}{'err mm':>9}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['solver']:<26}{r['N']:>4}{r['dt']:>7.3f}{r['median_ms']:>11.3f}{r['p95_ms']:>9.3f}"
            f"{r['iters']:>7.2f}{r['converged']:>6.2f}{r['wall_s']:>9.3f}{r['error_mm']:>9.3f}"
        )
    ours = rows[0]
    realtime = rows[2]
    print()
    print(f"median solve N=6: {ours['median_ms']:.3f} ms (target <= 1 ms)")
    print(f"median solve N=30: {rows[1]['median_ms']:.3f} ms (target <= 10 ms)")
    print(
        f"N=10, dt=0.002: {realtime['wall_s']:.3f} s wall for a {realtime['duration']:.1f} s reach "
        f"({realtime['duration'] / realtime['wall_s']:.1f}x real time)"
    )
    if not args.quick:
        naive = rows[-1]
        print(
            f"speed-up over the naive baseline at N=6: {naive['median_ms'] / ours['median_ms']:.0f}x median "
            f"solve, {naive['wall_s'] / ours['wall_s']:.0f}x wall; final error {ours['error_mm']:.3f} mm "
            f"vs {naive['error_mm']:.3f} mm"
        )
    solver_table(args.quick)


if __name__ == "__main__":
    main()
