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

Every variant warm-starts from the shifted previous solution. Usage::

    uv run python tests/benchmarks/mpc.py            # the full table
    uv run python tests/benchmarks/mpc.py --quick    # skip the slow baseline
"""

from __future__ import annotations

import argparse
import copy
import functools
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
from skelarm_ctrl_mpc import JointSpaceMPC, SolveResult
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


def main() -> None:
    """Print the benchmark table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="skip the finite-difference baseline")
    args = parser.parse_args()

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


if __name__ == "__main__":
    main()
