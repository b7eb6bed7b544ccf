"""Benchmark of the skelarm-gym environments (a script; pytest does not collect it).

    uv run python tests/benchmarks/gym.py [--repeats 5] [--seconds 0.3] [--threads 1]

Env steps per second of

* the single env ``gym.make("skelarm/Reach-v0")`` (the seed arm, with the wrappers
  ``gym.make`` adds, resetting when an episode ends), against ``gym.make("Reacher-v5")``
  (Gymnasium's MuJoCo reacher) driven the same way;
* the vector env ``gym.make_vec("skelarm/Reach-v0", num_envs=N)`` at N = 256 and 4096
  sub-envs (arm-steps per second), against ``gym.make_vec("Reacher-v5", num_envs=N)``
  (Gymnasium's synchronous vector env: MuJoCo has no batched entry point).

Actions are fixed random torques within the action space (no policy cost). Every case
runs for about ``--seconds`` of CPU per repeat, the cases interleaved, ``--repeats``
times; the table gives the median, timed with ``time.thread_time`` (CPU time of this
thread: the machine is shared) — with ``--threads`` > 1 the vector env steps on worker
threads, so its rate is then wall-clock (``time.perf_counter``) and marked so.
Targets: single env ≥ 100k steps/s; vector env ≥ 10 M steps/s at 4096 sub-envs.
Reacher-v5 is skipped when MuJoCo cannot be imported.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import skelarm_gym  # noqa: F401  (registers the skelarm ids)

SINGLE_TARGET = 100e3
VECTOR_TARGET = 10e6

try:
    import mujoco  # noqa: F401

    HAVE_MUJOCO = True
except ImportError:  # pragma: no cover - mujoco is a dev dependency
    HAVE_MUJOCO = False


class Case:
    """One thing to time: ``chunk`` env steps (× ``width`` sub-envs) per call of ``run``."""

    def __init__(self, name: str, run: Callable[[int], None], width: int, wall: bool = False):
        self.name = name
        self.run = run
        self.width = width
        self.wall = wall
        self.chunk = 1
        self.rates: list[float] = []

    def calibrate(self, seconds: float) -> None:
        self.run(10)  # compile / load caches, first resets
        steps = 10
        while True:
            spent = self._time(steps)
            if spent >= seconds / 4 or steps > 10_000_000:
                break
            steps *= 4
        self.chunk = max(1, int(steps * seconds / max(spent, 1e-9)))

    def _time(self, steps: int) -> float:
        clock = time.perf_counter if self.wall else time.thread_time
        start = clock()
        self.run(steps)
        return clock() - start

    def measure(self) -> None:
        self.rates.append(self.chunk * self.width / self._time(self.chunk))

    @property
    def median(self) -> float:
        return statistics.median(self.rates)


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


def vector_case(name: str, envs: Any, wall: bool = False) -> Case:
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

    return Case(name, run, envs.num_envs, wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--seconds", type=float, default=0.3, help="CPU seconds per case per repeat"
    )
    parser.add_argument("--threads", type=int, default=1, help="vector env threads")
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 4096])
    args = parser.parse_args()

    pairs: list[tuple[Case, Case | None]] = []
    ours = single_case("skelarm/Reach-v0  single", gym.make("skelarm/Reach-v0"))
    theirs = (
        single_case("Reacher-v5        single", gym.make("Reacher-v5")) if HAVE_MUJOCO else None
    )
    pairs.append((ours, theirs))
    for n in args.sizes:
        ours = vector_case(
            f"skelarm/Reach-v0  vector {n}",
            gym.make_vec("skelarm/Reach-v0", num_envs=n, threads=args.threads),
            wall=args.threads > 1,
        )
        theirs = (
            vector_case(
                f"Reacher-v5        vector {n}",
                gym.make_vec("Reacher-v5", num_envs=n, vectorization_mode="sync"),
            )
            if HAVE_MUJOCO
            else None
        )
        pairs.append((ours, theirs))
    cases = [case for pair in pairs for case in pair if case is not None]
    for case in cases:
        case.calibrate(args.seconds)
    for _ in range(args.repeats):  # interleaved: every repeat times every case once
        for case in cases:
            case.measure()

    print(f"\n{'case':34s} {'steps/s':>14s} {'vs Reacher-v5':>14s}   target")
    for ours, theirs in pairs:
        target = SINGLE_TARGET if ours.width == 1 else VECTOR_TARGET
        ratio = f"{ours.median / theirs.median:13.1f}x" if theirs else f"{'n/a':>14s}"
        met = "met" if ours.median >= target else "NOT met"
        clock = " (wall)" if ours.wall else ""
        print(f"{ours.name:34s} {ours.median:14,.0f} {ratio}   ≥ {target:,.0f}: {met}{clock}")
        if theirs:
            print(f"{theirs.name:34s} {theirs.median:14,.0f}")
    print(f"\nmedians of {args.repeats} interleaved repeats, time.thread_time unless marked (wall)")


if __name__ == "__main__":
    main()
