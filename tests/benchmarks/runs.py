"""Benchmark of whole runs against a Pinocchio Python loop of the same law (a script).

    uv run python tests/benchmarks/runs.py [--repeats 15]

For every controller type on examples/reach.toml, the four-joint reach, the ellipse and
a tracking example, in one process and one table:

* ``run``: `run_scenario` on a loaded scenario (the compiled loop), thread CPU time;
* ``total``: `load_scenario` + `run_scenario` + `run_metrics`;
* ``pin``: the same law as a Python loop over Pinocchio — the same reference table
  (sampled at the loop's times before the loop, which only favours Pinocchio),
  ``pin.rnea`` for the model terms, the tip by ``pin.computeFrameJacobian``, the plant
  by ``pin.aba`` and semi-implicit Euler with hard stops, every step recorded.

Ratios are the medians of per-repeat ratios; the three are timed interleaved in each
repeat (`time.thread_time`), so a change of machine load hits all of them alike.
``|Δq|`` is the largest joint difference between our run and the Pinocchio loop over the
whole run (the same law and plant: it should be round-off). Targets (issue 12): run
≤ 0.2× and total ≤ 0.5× the Pinocchio loop for every tracker and endpoint law. MPC is
reported separately: its per-step cost beyond its solve (target ≤ 2 µs).
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

import skelarm_ctrl_mpc.law as mpc_law
from skelarm import ConfigError, Simulation, load_scenario, run_metrics, run_scenario
from skelarm.scenario import Scenario
from skelarm_ctrl_mpc import solve_mpc_riccati

FloatArray = NDArray[np.float64]
REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
RUN_TARGET = 0.2
TOTAL_TARGET = 0.5
MPC_OVERHEAD_TARGET_US = 2.0

SCENARIOS = {
    "reach": "reach.toml",
    "reach 4-joint": "reach_four_joint.toml",
    "ellipse": "ellipse.toml",
    "tracking": "track_recorded_joints.toml",
}
CONTROLLERS = (
    "joint_pd",
    "inverse_dynamics_pd",
    "computed_torque",
    "virtual_spring_damper",
    "time_varying_stiffness",
    "online_shaping",
    "position_dependent_shaping",
    "adaptive_shaping",
    "mpc",
)


def _load_chain_helper() -> ModuleType:
    path = REPO / "packages" / "skelarm" / "tests" / "pinocchio_chain.py"
    spec = importlib.util.spec_from_file_location("skelarm_tests_pinocchio_chain", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


chain_helper = _load_chain_helper()


def override(scenario: str, controller: str) -> dict[str, Any] | Path:
    """The controller table of a row: the shipped override file when there is one for
    this arm (the four-joint arm needs its own gains), else the type's defaults."""
    four = "four_joint" in SCENARIOS[scenario]
    candidates = [f"{controller}_four_joint.toml"] if four else []
    candidates.append(f"{controller}.toml")
    for name in candidates:
        path = EXAMPLES / "controllers" / name
        if path.exists() and (four or "four_joint" not in name):
            return path
    return {"type": controller}


# --------------------------------------------------------------------------------------
# The Pinocchio loop of each law
# --------------------------------------------------------------------------------------
def pinocchio_loop(scenario: Scenario) -> Callable[[], FloatArray]:
    """A closure running the scenario's law over Pinocchio; returns q of every frame."""
    controller = scenario.build_controller()
    sim = scenario.simulator
    model = scenario.skeleton.model
    chain = chain_helper.planar_chain(model, sim.gravity)
    data = chain.createData()
    tip_id = chain.getFrameId(chain_helper.TIP_FRAME)
    n = model.num_joints
    dt = sim.dt
    steps = round(scenario.task.duration / dt) if sim.duration is None else round(sim.duration / dt)
    q0 = scenario.skeleton.q.copy()
    dq0 = scenario.skeleton.dq.copy()
    lo, hi = model.limits[:, 0].copy(), model.limits[:, 1].copy()
    enforce = sim.enforce_limits
    friction = np.broadcast_to(np.asarray(sim.friction, dtype=float), (n,)).copy()
    kind = scenario.controller_type
    reference = getattr(controller, "reference", None)
    if reference is not None:
        samples = [reference.sample(k * dt) for k in range(steps + 1)]
        QR = np.array([s[0] for s in samples])
        DQR = np.array([s[1] for s in samples])
        DDQR = np.array([s[2] for s in samples])
    kp = getattr(controller, "kp", None)
    kd = getattr(controller, "kd", None)
    target = getattr(controller, "target", None)
    c_joint = np.broadcast_to(getattr(controller, "c_joint", 0.0), (n,)).copy()

    def plant(q: FloatArray, dq: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        ddq = pin.aba(chain, data, q, dq, tau - friction * dq)
        dq = dq + ddq * dt
        q = q + dq * dt
        if enforce:
            below, above = q < lo, q > hi
            if below.any() or above.any():
                q = np.where(below, lo, np.where(above, hi, q))
                dq = np.where(below | above, 0.0, dq)
        return q, dq

    def tip_and_jacobian(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        jac = pin.computeFrameJacobian(chain, data, q, tip_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(chain, data, tip_id)
        return data.oMf[tip_id].translation[:2].copy(), jac[:2]

    def tracker() -> FloatArray:
        q, dq = q0.copy(), dq0.copy()
        out = np.empty((steps + 1, n))
        for k in range(steps + 1):
            e = QR[k] - q
            de = DQR[k] - dq
            if kind == "joint_pd":
                tau = kp * e + kd * de
            elif kind == "inverse_dynamics_pd":
                tau = pin.rnea(chain, data, QR[k], DQR[k], DDQR[k]) + friction * DQR[k]
                tau = tau + kp * e + kd * de
            else:
                tau = pin.rnea(chain, data, q, dq, DDQR[k] + kd * de + kp * e) + friction * dq
            out[k] = q
            if k < steps:
                q, dq = plant(q, dq, tau)
        return out

    def endpoint() -> FloatArray:
        params = controller
        q, dq = q0.copy(), dq0.copy()
        out = np.empty((steps + 1, n))
        goal = np.array(target, dtype=float)
        tip, _ = tip_and_jacobian(q)
        z = tip.copy()
        p_s = tip.copy()
        anchor = tip.copy()  # p0 (position dependent) or p_a (adaptive)
        for k in range(steps + 1):
            t = k * dt
            tip, jac = tip_and_jacobian(q)
            stiffness, damping, p_eq = getattr(params, "k_task", 0.0), params.damping(), goal
            if kind == "time_varying_stiffness":
                at = params.alpha * t
                stiffness = params.k0 * (1.0 - (1.0 + at + 0.5 * at * at) * math.exp(-at))
            elif kind != "virtual_spring_damper":
                if kind == "online_shaping":
                    r = params.r
                elif kind == "position_dependent_shaping":
                    span = math.hypot(*(goal - anchor))
                    d = 0.0 if span <= 1e-9 else math.hypot(*(goal - tip)) / span
                    b = d - 1.0
                    r = min(max(0.5 * (math.sqrt(b * b + 4.0 * params.a) - b), 0.0), 1.0)
                else:
                    remaining = math.hypot(*(goal - tip))
                    span = math.hypot(*(goal - anchor))
                    if span > 1e-9 and remaining > span:
                        anchor = tip.copy()
                        span = remaining
                    r = (
                        1.0
                        if span <= 1e-9
                        else min(
                            max(1.0 - (1.0 - params.epsilon) * remaining / span, params.epsilon),
                            1.0,
                        )
                    )
                    anchor = anchor + dt * (tip - anchor) / params.t_adapt
                u = r * goal + (1.0 - r) * tip
                z = z + dt * (u - z) / params.t1
                p_s = p_s + dt * (z - p_s) / params.t2
                p_eq = p_s
            force = stiffness * (p_eq - tip) - damping * (jac @ dq)
            tau = jac.T @ force - c_joint * dq
            out[k] = q
            if k < steps:
                q, dq = plant(q, dq, tau)
        return out

    def mpc() -> FloatArray:
        # The MPC law in Python around the same compiled solver (`MPCProblem.solve`):
        # the horizon's rows of the controller's reference table, the first torque
        # applied, the solution shifted into the next warm start.
        problem = controller.problem
        table = controller.compiled_law().reference
        N, last = controller.horizon, table.shape[0] - 1
        if controller.cost_mode != "joint_reference" or controller.tau_reference != "zero":
            raise NotImplementedError(
                "the Pinocchio MPC loop follows examples/controllers/mpc.toml"
            )
        hold = pin.rnea(chain, data, q0, np.zeros(n), np.zeros(n))
        warm = np.tile(np.clip(hold, -problem.tau_max, problem.tau_max), (N, 1))
        tau_prev = warm[0].copy()
        q, dq = q0.copy(), dq0.copy()
        out = np.empty((steps + 1, n))
        for k in range(steps + 1):
            rows = np.minimum(np.arange(k, k + N + 1), last)
            window = table[rows]
            solved = problem.solve(
                q, dq, warm, q_ref=window[:, :n], dq_ref=window[:, n : 2 * n], tau_prev=tau_prev
            )
            tau = solved.tau[0]
            out[k] = q
            if k < steps:
                q, dq = plant(q, dq, tau)
            tau_prev = tau.copy()
            warm = np.vstack([solved.tau[1:], solved.tau[-1:]])
        return out

    if kind == "mpc":
        return mpc
    return tracker if reference is not None and kp is not None else endpoint


# --------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------
def _cpu(fn: Callable[[], Any]) -> tuple[float, Any]:
    start = time.thread_time()
    value = fn()
    return time.thread_time() - start, value


def bench_row(scenario_name: str, controller: str, repeats: int) -> dict[str, Any] | str:
    path = EXAMPLES / SCENARIOS[scenario_name]
    table = override(scenario_name, controller)
    try:
        load_scenario(path, controller=table)
    except ConfigError as exc:
        return f"n/a ({str(exc).splitlines()[-1].strip()[:60]})"
    # Warm-up: compile or load every kernel, and check the loops run the same law.
    scenario = load_scenario(path, controller=table)
    log = run_scenario(scenario)
    run_metrics(log)
    pin_run = pinocchio_loop(load_scenario(path, controller=table))
    q_pin = pin_run()
    difference = float(np.max(np.abs(log["q"] - q_pin)))
    runs, totals, pins = [], [], []
    for _ in range(repeats):
        gc.collect()
        t_pin, _ = _cpu(pin_run)
        fresh = load_scenario(path, controller=table)
        t_run, _ = _cpu(lambda fresh=fresh: run_scenario(fresh))
        t_total, _ = _cpu(lambda: run_metrics(run_scenario(load_scenario(path, controller=table))))
        runs.append(t_run)
        totals.append(t_total)
        pins.append(t_pin)
    return {
        "loop": log.extra["run"]["loop"],
        "steps": len(log) - 1,
        "pin": statistics.median(pins),
        "run": statistics.median(runs),
        "total": statistics.median(totals),
        "run_ratio": statistics.median(r / p for r, p in zip(runs, pins, strict=True)),
        "total_ratio": statistics.median(t / p for t, p in zip(totals, pins, strict=True)),
        "dq": difference,
    }


@numba.njit  # not cached: numba's cache cannot serve a function of a script
def _replay(arguments, q0, dq0, Qr, DQr, Tr, tau_prev, U, solve):
    """Step k's solver inputs (row k of each array) into the law's own solver arrays
    (``arguments``: `mpc_law`'s 20 views of its params, state and work), then, if
    ``solve``, `solve_mpc_riccati` on them — the very call the law makes, on the same
    memory. Returns the iterations taken."""
    P, base, weights, lo, hi, gravity, friction, settings = arguments[:8]
    q0v, dq0v, Qrv, DQrv, Trv, target, prev, Uv, Qv, DQv, work, iwork = arguments[8:]
    iterations = 0
    for k in range(U.shape[0]):
        q0v[:] = q0[k]
        dq0v[:] = dq0[k]
        Qrv[:, :] = Qr[k]
        DQrv[:, :] = DQr[k]
        Trv[:, :] = Tr[k]
        prev[:] = tau_prev[k]
        Uv[:, :] = U[k]
        if solve:
            iterations += solve_mpc_riccati(
                P, base, weights, lo, hi, gravity, friction, settings, q0v, dq0v, Qrv, DQrv,
                Trv, target, prev, Uv, Qv, DQv, work, iwork,
            )[1]  # fmt: skip
    return iterations


def _recorded_problems(path: Path, table: Path, seconds: float) -> tuple[Any, ...]:
    """Every step's solver inputs of an MPC run (the Python loop: the same law, the same
    solves as the compiled run), and the law's solver arguments (its views)."""
    scenario = load_scenario(path, controller=table)
    controller = scenario.build_controller()
    law = controller.compiled_law()
    sim = Simulation(scenario.skeleton, controller, dt=scenario.simulator.dt)
    arguments = mpc_law._solver_arguments(law.params, law.state, law.work)
    rows: list[list[FloatArray]] = []
    for _ in range(round(seconds / scenario.simulator.dt)):
        sim.step()  # update (the warm start), then the law; its inputs are still in place
        q0, dq0, Qr, DQr, Tr, _, tau_prev = arguments[8:15]
        rows.append([a.copy() for a in (q0, dq0, Qr, DQr, Tr, tau_prev)])
        # The warm start the law solved from is in the state (U now holds the solution).
        rows[-1].append(mpc_law.state_views(law.params, law.state)[2].copy())
    stacked = [np.ascontiguousarray(np.stack(column)) for column in zip(*rows, strict=True)]
    return arguments, *stacked


def mpc_overhead(repeats: int) -> None:
    """MPC's per-step cost beyond its solve, on the seed reach (compiled loop).

    "Beyond the solve" is everything a step of the compiled run costs but the
    `solve_mpc_riccati` call inside `mpc_law`: the loop, the plant step, the recording,
    the law's own work around the solver (`mpc_update`, `mpc_prepare`, the clock,
    `mpc_finish`). Measured as marginal costs, in thread CPU time, per extra step:

    * the run: the compiled run at twice the task's duration minus the run at its
      duration (what a run costs once — building the log, metadata — cancels);
    * the solve: the extra steps' solver calls replayed (`_replay`) on the law's own
      arrays — the very problems the run solved, recorded from the Python loop of the
      same law, copied into the views the law hands the solver — minus the same replay
      without the solver calls (the copying).

    The replay runs the law's own call on the law's own arrays, so nothing but the
    solve differs from the run. (The former replay — the run-time-dispatching
    `solve_mpc` over one-row-per-step tables — took 17-26 µs a step for the problems
    the law solved in 33 µs, which read as 15-30 µs "beyond" the solve; this one
    measures the law's solves at what the run spends on them.) Every term is timed in
    each repeat, interleaved; the fastest and the median of the per-repeat differences
    are printed (another job on the sibling hardware thread inflates even CPU time by
    up to 2x, at random).
    """
    path = EXAMPLES / "reach.toml"
    table = EXAMPLES / "controllers" / "mpc.toml"
    duration = load_scenario(path, controller=table).task.duration
    arguments, *recorded = _recorded_problems(path, table, 2 * duration)
    steps = len(recorded[0])
    first = steps // 2  # the extra steps of the longer run
    extra = [np.ascontiguousarray(a[first:]) for a in recorded]

    def replay(solve: bool) -> int:
        return int(_replay(arguments, *extra, solve))

    def run(seconds: float) -> tuple[float, str]:
        scenario = load_scenario(path, controller=table)
        elapsed, log = _cpu(lambda: run_scenario(scenario, duration=seconds))
        return elapsed, log.extra["run"]["loop"]

    replay(True)  # compile the replay loop
    replay(False)
    run(duration)
    print()
    overheads, per_steps, solves = [], [], []
    count = steps - first
    for _ in range(repeats):
        gc.collect()
        short, loop = run(duration)
        long, _ = run(2 * duration)
        solve, _ = _cpu(lambda: replay(True))
        copy, _ = _cpu(lambda: replay(False))
        per_steps.append((long - short) / count * 1e6)
        solves.append((solve - copy) / count * 1e6)
        overheads.append(per_steps[-1] - solves[-1])
    for label, pick in (("fastest", min), ("median", statistics.median)):
        overhead = pick(overheads)
        ok = overhead <= MPC_OVERHEAD_TARGET_US
        print(
            f"mpc on reach ({loop} loop, thread CPU time, {label} of {repeats}): "
            f"{pick(per_steps):.1f} µs per step, the solve {pick(solves):.1f} µs, beyond it "
            f"{overhead:.2f} µs (target <= {MPC_OVERHEAD_TARGET_US} µs: {'ok' if ok else 'MISSED'})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--only", help="run only the rows whose controller contains this")
    args = parser.parse_args()
    print(f"pinocchio {pin.__version__}, numpy {np.__version__}; medians of {args.repeats}")
    header = (
        f"{'scenario':<14} {'controller':<27} {'loop':<8} {'steps':>5} {'pin ms':>7} "
        f"{'run ms':>7} {'total ms':>8} {'run ×':>6} {'total ×':>7} {'|Δq|':>8}"
    )
    print(header)
    missed = []
    for scenario_name in SCENARIOS:
        for controller in CONTROLLERS:
            if args.only and args.only not in controller:
                continue
            row = bench_row(scenario_name, controller, args.repeats)
            if isinstance(row, str):
                print(f"{scenario_name:<14} {controller:<27} {row}")
                continue
            # MPC's targets are its per-step cost beyond the solve (below), not ratios:
            # its run is the solver's, the same compiled function in both loops.
            ok = controller == "mpc" or (
                row["run_ratio"] <= RUN_TARGET and row["total_ratio"] <= TOTAL_TARGET
            )
            if not ok:
                missed.append(f"{scenario_name}/{controller}")
            print(
                f"{scenario_name:<14} {controller:<27} {row['loop']:<8} {row['steps']:>5} "
                f"{row['pin'] * 1e3:>7.2f} {row['run'] * 1e3:>7.2f} {row['total'] * 1e3:>8.2f} "
                f"{row['run_ratio']:>6.3f} {row['total_ratio']:>7.3f} {row['dq']:>8.1e}"
                f"{'' if ok else '  MISSED'}"
            )
    print(
        f"targets: run <= {RUN_TARGET}x, total <= {TOTAL_TARGET}x the Pinocchio loop: "
        + ("all met" if not missed else "missed by " + ", ".join(missed))
    )
    if not args.only or "mpc" in args.only:
        mpc_overhead(args.repeats)


if __name__ == "__main__":
    main()
