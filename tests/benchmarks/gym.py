"""Benchmark of the skelarm-gym environments (a script; pytest does not collect it).

    uv run python tests/benchmarks/gym.py [--repeats 5] [--seconds 0.3] [--sizes 256 4096]

Env steps per second of

* the single env ``gym.make("skelarm/Reach-v0")`` (the seed arm, with the wrappers
  ``gym.make`` adds, resetting when an episode ends), against ``gym.make("Reacher-v5")``
  (Gymnasium's MuJoCo reacher) driven the same way;
* the vector env ``gym.make_vec("skelarm/Reach-v0", num_envs=N)`` at N = 256 and 4096
  sub-envs (arm-steps per second), on one thread (``threads=1``) and with its default
  threads (one per 2048 sub-envs up to the cores), against
  ``gym.make_vec("Reacher-v5", num_envs=N)`` (Gymnasium's synchronous vector env: MuJoCo
  has no batched entry point).

Actions are fixed random torques within the action space (no policy cost). Every case
runs for about ``--seconds`` per repeat, the cases interleaved, ``--repeats`` times;
the table gives medians of three rates:

* wall: steps / elapsed time (``time.perf_counter``) — what this run got on this
  machine, which other processes share (the load average is printed);
* CPU: steps / CPU time of the whole process, all threads (``time.process_time``) —
  the cost of a step, independent of how much of the machine we got;
* idle projection: CPU × the threads the case steps on (at most the cores) — a
  *projection* of the wall rate on an idle machine, assuming the threads scale (the
  CPU rate of the threaded case already includes its hand-off costs). It is not a
  measurement, so targets are judged on wall.

The sub-envs of a vector case start together, so with these torques (which rarely
reach the target) nearly all truncate at the seed reach's 1000th step and restart
together on the next: one step in a thousand restarts some 4096 sub-envs (about 1 ms,
compiled), which the timings include as training would.

Targets (issue 17): single env ≥ 100k steps/s; vector env ≥ 10 M steps/s at 4096
sub-envs on this machine's cores. Reacher-v5 is skipped when MuJoCo cannot be imported.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import skelarm_gym  # noqa: F401  (registers the skelarm ids)

SINGLE_TARGET = 100e3
VECTOR_TARGET = 10e6
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1

try:
    import mujoco  # noqa: F401

    HAVE_MUJOCO = True
except ImportError:  # pragma: no cover - mujoco is a dev dependency
    HAVE_MUJOCO = False


class Case:
    """One thing to time: ``chunk`` env steps (× ``width`` sub-envs) per call of ``run``,
    on ``threads`` threads."""

    def __init__(self, name: str, run: Callable[[int], None], width: int, threads: int = 1):
        self.name = name
        self.run = run
        self.width = width
        self.threads = threads
        self.chunk = 1
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def calibrate(self, seconds: float) -> None:
        self.run(10)  # compile / load caches, first resets
        steps = 10
        while True:
            spent = self._time(steps)[0]
            if spent >= seconds / 4 or steps > 10_000_000:
                break
            steps *= 4
        self.chunk = max(1, int(steps * seconds / max(spent, 1e-9)))

    def _time(self, steps: int) -> tuple[float, float]:
        wall, cpu = time.perf_counter(), time.process_time()
        self.run(steps)
        return time.perf_counter() - wall, time.process_time() - cpu

    def measure(self) -> None:
        wall, cpu = self._time(self.chunk)
        self.wall.append(self.chunk * self.width / wall)
        self.cpu.append(self.chunk * self.width / max(cpu, 1e-9))

    @property
    def rates(self) -> tuple[float, float, float]:
        """Medians: wall rate, CPU rate, idle projection."""
        cpu = statistics.median(self.cpu)
        return statistics.median(self.wall), cpu, cpu * min(self.threads, CORES)


def single_case(name: str, env: gym.Env[Any, Any]) -> Case:
    rng = np.random.default_rng(0)
    space = env.action_space
    actions = [
        (rng.uniform(-0.3, 0.3, space.shape) * space.high).astype(space.dtype) for _ in range(64)
    ]
    env.reset(seed=0)

    def run(steps: int) -> None:
        step = env.step
        for k in range(steps):
            _, _, terminated, truncated, _ = step(actions[k & 63])
            if terminated or truncated:
                env.reset()

    return Case(name, run, 1)


def vector_case(name: str, envs: Any, threads: int = 1) -> Case:
    rng = np.random.default_rng(0)
    high = envs.single_action_space.high
    actions = (rng.uniform(-0.3, 0.3, (4, *envs.action_space.shape)) * high).astype(
        envs.action_space.dtype
    )
    envs.reset(seed=0)

    def run(steps: int) -> None:
        step = envs.step
        for k in range(steps):
            step(actions[k & 3])

    return Case(name, run, envs.num_envs, threads)


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.3, help="seconds per case per repeat")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 4096])
    parser.add_argument("--no-reacher", action="store_true", help="skip Reacher-v5 (MuJoCo)")
    args = parser.parse_args()
    mujoco = HAVE_MUJOCO and not args.no_reacher

    # (ours, anchor, target): the anchor is Reacher-v5 in the same mode.
    rows: list[tuple[Case, Case | None, float]] = []
    reacher = single_case("Reacher-v5         single", gym.make("Reacher-v5")) if mujoco else None
    ours = single_case("skelarm/Reach-v0   single", gym.make("skelarm/Reach-v0"))
    rows.append((ours, reacher, SINGLE_TARGET))
    for n in args.sizes:
        reacher = (
            vector_case(
                f"Reacher-v5         vector {n}",
                gym.make_vec("Reacher-v5", num_envs=n, vectorization_mode="sync"),
            )
            if mujoco
            else None
        )
        one = gym.make_vec("skelarm/Reach-v0", num_envs=n, threads=1)
        rows.append((vector_case(f"skelarm/Reach-v0   vector {n}, 1 thread", one), reacher, 0.0))
        auto = gym.make_vec("skelarm/Reach-v0", num_envs=n)
        threads = auto.unwrapped._threads
        if threads > 1:
            name = f"skelarm/Reach-v0   vector {n}, {threads} threads"
            rows.append((vector_case(name, auto, threads), reacher, 0.0))
        rows[-1] = (rows[-1][0], reacher, VECTOR_TARGET if n == 4096 else 0.0)
    cases = list(dict.fromkeys(c for row in rows for c in row[:2] if c is not None))
    before = load()
    for case in cases:
        case.calibrate(args.seconds)
    for _ in range(args.repeats):  # interleaved: every repeat times every case once
        for case in cases:
            case.measure()

    print(f"\nload average (1, 5, 15 min): {before} before, {load()} after; {CORES} cores")
    header = f"{'case':40s} {'wall':>12s} {'CPU':>12s} {'idle proj.':>12s} {'vs Reacher':>11s}"
    print(f"{header}   target (judged on wall; the projection in brackets)")
    shown: set[int] = set()
    for ours, anchor, target in rows:
        if anchor is not None and id(anchor) not in shown:
            shown.add(id(anchor))
            wall, cpu, proj = anchor.rates
            print(f"{anchor.name:40s} {wall:12,.0f} {cpu:12,.0f} {proj:12,.0f}")
        wall, cpu, proj = ours.rates
        ratio = f"{cpu / anchor.rates[1]:10.1f}x" if anchor else f"{'n/a':>11s}"
        verdict = ""
        if target:
            met = "met" if wall >= target else "NOT met"
            projected = "met" if proj >= target else "not met"
            verdict = f"   ≥ {target:,.0f}: {met} (projection: {projected})"
        print(f"{ours.name:40s} {wall:12,.0f} {cpu:12,.0f} {proj:12,.0f} {ratio}{verdict}")
    print(
        f"\nsteps/s, medians of {args.repeats} interleaved repeats. wall: perf_counter; CPU: "
        "process_time (all threads);\nidle proj.: CPU × threads used (≤ cores), a PROJECTION "
        "for an idle machine, not a measurement. vs Reacher: CPU rates."
    )


if __name__ == "__main__":
    main()
