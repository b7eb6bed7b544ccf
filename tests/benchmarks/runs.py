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
from skelarm import ConfigError, Simulation, lazyjit, load_scenario, run_metrics, run_scenario
from skelarm.scenario import Scenario
from skelarm_ctrl_mpc.clock import monotonic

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


def _recorded_solutions(path: Path, table: Path, steps: int) -> FloatArray:
    """Every step's solve of an MPC run of ``steps`` steps, one row per step: the
    solution U (N·n, row-major), then its cost, iterations and status. Recorded from
    the Python loop (the same law, the same solves as the compiled run)."""
    scenario = load_scenario(path, controller=table)
    controller = scenario.build_controller()
    law = controller.compiled_law()
    sim = Simulation(scenario.skeleton, controller, dt=scenario.simulator.dt)
    solution = mpc_law.work_views(law.params, law.work)[5]  # U, a view of law.work
    rows = []
    for _ in range(steps + 1):  # the run's steps and its final frame
        sim.step()
        slots = law.work[[mpc_law.COST, mpc_law.ITERATIONS, mpc_law.STATUS]]
        rows.append(np.concatenate([solution.ravel(), slots]))
    return np.ascontiguousarray(np.array(rows))


def law_without_solve(solutions: FloatArray, dt: float) -> Any:
    """`mpc_law` with its solver call replaced by a look-up of the recorded solve:
    everything else — `mpc_prepare`, the 20 solver views, the two clock readings,
    `_record` and `mpc_finish` — is the law's own code, compiled the same way (its
    per-step helpers are inlined into whichever law calls them). The stand-in writes
    U, cost, iterations and status of step round(t/dt) (N·n + 3 values), which is all
    the solver leaves behind that the run reads; so the run takes the same torques,
    branches and trajectory as the real one."""
    width = solutions.shape[1] - 3

    @numba.njit(nogil=True)  # not cached: numba's cache cannot serve a function of a script
    def recorded_solve(t, U):
        k = int(t / dt + 0.5)
        flat = U.reshape(width)
        for j in range(width):
            flat[j] = solutions[k, j]
        return solutions[k, width], int(solutions[k, width + 1]), int(solutions[k, width + 2])

    @numba.njit(nogil=True)
    def law(t, P, q, dq, params, state, ref, work, tau, chan):
        mpc_law.mpc_prepare(t, q, dq, params, state, ref, work)
        arguments = mpc_law._solver_arguments(params, state, work)
        start = monotonic()
        result = recorded_solve(t, arguments[15])
        mpc_law._record(result, monotonic() - start, params, state, work, tau, chan)

    return law


def mpc_overhead(repeats: int) -> None:
    """MPC's per-step cost beyond its solve, on the seed reach (compiled loop).

    "Beyond the solve" is everything a step of the compiled run costs but the
    `solve_mpc_riccati` call inside `mpc_law`: the loop, the plant step, the recording,
    the law's own work around the solver (`mpc_update`, `mpc_prepare`, the solver's
    views, the clock, `mpc_finish`). It is measured directly, not as a difference of
    two ~35 µs figures: the compiled run of the same controller with its law swapped
    for `law_without_solve` (the law's own code, the solve replaced by a look-up of the
    solutions the real run finds, recorded beforehand), which follows the real run's
    trajectory exactly (checked: |Δq| printed). Its per-step cost is the marginal
    cost, in thread CPU time, of the extra steps of a run at three times the task's
    duration over a run at the task's duration (what a run costs once — building the
    log, metadata — cancels). It includes the stand-in's copy of the solution
    (N·n + 3 values), so it slightly overstates the figure.

    The real run's per-step cost is timed the same way, interleaved in every repeat,
    for context (the solve = its difference from the figure above). The median and the
    spread (fastest, slowest) of the repeats are printed: another job on the sibling
    hardware thread inflates even CPU time by up to 2x, at random.
    """
    path = EXAMPLES / "reach.toml"
    table = EXAMPLES / "controllers" / "mpc.toml"
    scenario = load_scenario(path, controller=table)
    duration, dt = scenario.task.duration, scenario.simulator.dt
    short_steps = round(duration / dt)
    long_steps = round(3 * duration / dt)
    solutions = _recorded_solutions(path, table, long_steps)
    stand_in = scenario.build_controller()
    stand_in.compiled_law().law = law_without_solve(solutions, dt)
    real = scenario.build_controller()

    def run(controller: Any, seconds: float) -> tuple[float, Any]:
        return _cpu(lambda: run_scenario(scenario, controller=controller, duration=seconds))

    for controller in (real, stand_in):  # compile or load everything
        run(controller, duration)
    logs = [run(controller, 3 * duration)[1] for controller in (real, stand_in)]
    loops = {log.extra["run"]["loop"] for log in logs}
    difference = float(np.max(np.abs(logs[0]["q"] - logs[1]["q"])))
    print()
    beyond, per_step = [], []
    count = long_steps - short_steps
    for _ in range(repeats):
        gc.collect()
        for controller, into in ((stand_in, beyond), (real, per_step)):
            short, _ = run(controller, duration)
            long, _ = run(controller, 3 * duration)
            into.append((long - short) / count * 1e6)
    median = statistics.median(beyond)
    ok = median <= MPC_OVERHEAD_TARGET_US
    solve = statistics.median(p - b for p, b in zip(per_step, beyond, strict=True))
    print(
        f"mpc on reach ({'/'.join(sorted(loops))} loop, thread CPU time, {repeats} repeats, "
        f"{count} steps each): per step {statistics.median(per_step):.1f} µs, the solve "
        f"{solve:.1f} µs; beyond the solve {median:.2f} µs median "
        f"(fastest {min(beyond):.2f}, slowest {max(beyond):.2f}; stand-in run's |Δq| "
        f"{difference:.1e}) (target <= {MPC_OVERHEAD_TARGET_US} µs: {'ok' if ok else 'MISSED'})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--only", help="run only the rows whose controller contains this")
    args = parser.parse_args()
    # The compiled paths are benchmarked: no run or reference build interpreted
    # (`skelarm.lazyjit.prefer_python` would interpret the first few of each).
    lazyjit.always_compile()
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
