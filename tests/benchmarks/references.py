"""The reaching references a study builds: CPU per path, against another revision's code.

    uv run python tests/benchmarks/references.py                     # this checkout alone
    uv run python tests/benchmarks/references.py --against c630fc4   # and that revision
    uv run --group dev python tests/benchmarks/references.py --against c630fc4 --study

The work is what a 1000-variant study's reference builder does (the benchmark study of
``studies.py``): the straight reaches of ``examples/reach.toml``'s arm, 2 s at 2 ms
(1001 samples), targets uniform in [0.45, 0.7] × [1.0, 1.3] m, built by
`joint_references_along_lines` (the path IK and the rates, compiled) on one thread.
``--against REV`` loads that revision's ``skelarm/ik.py`` and the plugin's
``reference.py`` (``git show``) beside this checkout's, under other module names, and
times both in this process, interleaved (thread CPU time, medians), after checking
that they build the same bytes. ``--study`` then times ``studies.py``'s 1000-variant
study end to end (wall clock and process CPU, medians, every study its own variants)
with either builder behind the reaching task type: what the builder's CPU is worth
to a study, whose main thread waits for the last references.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
IK = "packages/skelarm/src/skelarm/ik.py"
REFERENCE = "plugins/skelarm-tasks-reaching/src/skelarm_tasks_reaching/reference.py"


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _revision(rev: str, scratch: Path) -> ModuleType:
    """``reference.py`` of ``rev``, calling ``rev``'s ``ik.py`` (both under other names)."""
    for path, name in ((IK, "_bench_ik"), (REFERENCE, "_bench_reference")):
        text = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{rev}:{path}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        (scratch / f"{name}.py").write_text(
            text.replace("from skelarm.ik import", "from _bench_ik import")
        )
    sys.path.insert(0, str(scratch))
    _load("_bench_ik", scratch / "_bench_ik.py")
    return _load("_bench_reference", scratch / "_bench_reference.py")


def _arguments(paths: int) -> tuple[Any, ...]:
    from skelarm.config import load_toml
    from skelarm.scenario import scenario_from_config
    from skelarm_tasks_reaching.reference import reference_grid
    from skelarm_tasks_reaching.schedules import evaluate_schedule

    config = load_toml(REPO / "examples" / "reach.toml")
    del config["controller"]
    arm = scenario_from_config(config, controlled=False).skeleton
    rng = np.random.default_rng(1)
    targets = np.column_stack([rng.uniform(0.45, 0.7, paths), rng.uniform(1.0, 1.3, paths)])
    times = reference_grid(2.0, 0.002)
    schedule = evaluate_schedule("minimum_jerk", times, 2.0)
    return (
        [arm.model] * paths, times, schedule, [arm.tip] * paths, targets, [arm.q] * paths,
        ["lm_sugihara"] * paths,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--paths", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--against", metavar="REV", help="a git revision to time beside this one")
    parser.add_argument("--study", action="store_true", help="and the study end to end")
    args = parser.parse_args()

    from skelarm import lazyjit
    from skelarm_tasks_reaching import reference

    lazyjit.materialize()
    lazyjit.always_compile()  # the compiled tier, as a study builds them
    arguments = _arguments(args.paths)
    with tempfile.TemporaryDirectory() as scratch:
        builders = {"this checkout": reference}
        if args.against:
            builders[args.against] = _revision(args.against, Path(scratch))
        built: dict[str, list[Any]] = {}
        for name, module in builders.items():  # compiled (or loaded) before timing
            built[name] = module.joint_references_along_lines(*arguments, threads=1)
        mine = built["this checkout"]
        for name, other in built.items():
            same = all(
                getattr(a, k).tobytes() == getattr(b, k).tobytes()
                for a, b in zip(mine, other, strict=True)
                for k in ("times", "value", "rate", "accel")
            )
            print(f"{name}: {'the same bytes' if same else 'DIFFERENT references'}")
        cpu: dict[str, list[float]] = {name: [] for name in builders}
        for _ in range(args.repeats):
            for name, module in builders.items():
                start = time.thread_time()
                module.joint_references_along_lines(*arguments, threads=1)
                cpu[name].append(time.thread_time() - start)
    for name, seconds in cpu.items():
        print(
            f"{name:14s} {statistics.median(seconds) / args.paths * 1e6:7.1f} µs CPU per path "
            f"({statistics.median(seconds) * 1e3:.0f} ms per {args.paths}, one thread)"
        )
    if args.against:
        ratio = statistics.median(
            o / m for o, m in zip(cpu[args.against], cpu["this checkout"], strict=True)
        )
        print(f"{args.against} / this checkout: {ratio:.2f}x")
    if args.study:
        _studies(builders, args.repeats)


def _studies(builders: dict[str, ModuleType], repeats: int) -> None:
    """The benchmark study end to end with each builder, interleaved."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import numba
    import studies

    import skelarm_tasks_reaching.tasks as tasks
    from skelarm_study import run_study

    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    mine = tasks.joint_references_along_lines
    spent: dict[str, list[tuple[float, float]]] = {name: [] for name in builders}
    seed = 1000
    try:
        with tempfile.TemporaryDirectory() as scratch:
            run_study(studies._study(4, 1000), output=Path(scratch) / "warm.parquet")
            for _ in range(repeats):
                for name, module in builders.items():
                    tasks.joint_references_along_lines = module.joint_references_along_lines
                    seed += 1  # fresh variants: no reference left cached by another study
                    study = studies._study(1000, 1000, seed=seed)
                    wall, cpu = time.perf_counter(), time.process_time()
                    run_study(study, output=Path(scratch) / "study.parquet")
                    spent[name].append((time.perf_counter() - wall, time.process_time() - cpu))
    finally:
        tasks.joint_references_along_lines = mine
    for name, runs in spent.items():
        wall = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        print(f"study with {name:14s} {wall:.3f} s wall clock, {cpu:.3f} s CPU (1000 variants)")


if __name__ == "__main__":
    main()
