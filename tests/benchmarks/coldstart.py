"""Cold start: CPU seconds of the first run on an empty numba cache, and of ``--version``.

    uv run python tests/benchmarks/coldstart.py            # seed reach + --version
    uv run python tests/benchmarks/coldstart.py --mpc      # also the MPC reach

Each figure is the child processes' CPU time (user + system, from getrusage), so a busy
machine slows the wall clock but hardly these numbers. "cold" runs get a fresh, empty
NUMBA_CACHE_DIR; "warm" runs reuse the cache the cold run filled. Targets (issue 12):
seed reach cold ≤ 3 s CPU, MPC reach cold ≤ 8 s, ``skelarm --version`` ≤ 0.3 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SKELARM = Path(sys.executable).with_name("skelarm")  # the installed console script


def child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure(argv: list[str], cache: Path) -> tuple[float, float]:
    """(CPU s, wall s) of one run of ``argv`` with NUMBA_CACHE_DIR = ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    cpu, wall = child_cpu(), time.perf_counter()
    subprocess.run(argv, cwd=ROOT, env=env, check=True, capture_output=True)
    return child_cpu() - cpu, time.perf_counter() - wall


def cold_and_warm(name: str, argv: list[str], target: float, warm_repeats: int = 2) -> None:
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        cpu, wall = measure(argv, Path(cache))
        warm = [measure(argv, Path(cache))[0] for _ in range(warm_repeats)]
    verdict = "meets" if cpu <= target else "MISSES"
    print(
        f"{name:28s} cold {cpu:6.2f} s CPU ({wall:5.1f} s wall)  warm {statistics.median(warm):5.2f} s CPU"
        f"  target ≤ {target:g} s: {verdict} ({cpu / target:.2f}×)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mpc", action="store_true", help="also measure the MPC reach")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        runs = [measure([str(SKELARM), "--version"], Path(cache)) for _ in range(5)]
    cpu = statistics.median(r[0] for r in runs)
    wall = statistics.median(r[1] for r in runs)
    print(
        f"{'skelarm --version':28s} {cpu:6.3f} s CPU ({wall:5.3f} s wall, median of 5)"
        f"  target ≤ 0.3 s: {'meets' if wall <= 0.3 and cpu <= 0.3 else 'MISSES'}"
    )
    cold_and_warm("seed reach (skelarm run)", [str(SKELARM), "run", "examples/reach.toml"], 3.0)
    if args.mpc:
        mpc = [
            str(SKELARM),
            "run",
            "examples/reach.toml",
            "--controller",
            "examples/controllers/mpc.toml",
        ]
        cold_and_warm("MPC reach (skelarm run)", mpc, 8.0)


if __name__ == "__main__":
    main()
