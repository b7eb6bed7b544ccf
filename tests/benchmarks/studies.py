"""Benchmark of studies (a script; pytest does not collect it).

    uv run python tests/benchmarks/studies.py [--arms 1000] [--steps 1000] [--loop 100] [--repeats 5]

1. The batched loop: ``--arms`` two-link computed-torque arms (the seed arm of
   examples/reach.toml, each with its own target and gains) × ``--steps`` steps, in
   arm-steps per second, against ``mujoco.rollout`` on the equivalent two-link MJCF model
   (same links, masses, inertias, dt, zero gravity, MuJoCo's semi-implicit Euler) rolling
   out the torques our runs applied, open loop. One thread each (numba set to one
   thread, one MjData), timed with ``time.thread_time``, interleaved repeats; the ratio
   is the median of the per-repeat ratios. Target ≥ 15×. (MuJoCo does less work here:
   it applies given torques, while ours computes the control law every step.)
2. A study end to end (parse, every run's scenario and reference, the runs, the
   metrics, the Parquet file) of ``--arms`` variants, against a Python loop doing the
   same per variant with ``run_scenario`` (config → scenario → run_scenario →
   run_metrics, then one Parquet file). The loop is timed over ``--loop`` variants and
   scaled to ``--arms`` (its cost per variant is constant); process CPU time of this
   process. Target ≥ 50×.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numba
import numpy as np
import pandas as pd
from mujoco import rollout

from skelarm.config import load_toml
from skelarm.scenario import run_metrics, run_scenario, scenario_from_config
from skelarm_study import run_study, study_from_config
from skelarm_study.batch import batch_groups, pack, run_group
from skelarm_study.rows import plain

REPO = Path(__file__).resolve().parents[2]
ARM_TARGET = 15.0
STUDY_TARGET = 50.0

MJCF = """
<mujoco model="skelarm two-link">
  <option timestep="{dt}" gravity="0 0 0" integrator="Euler"/>
  <worldbody>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <inertial pos="0.5 0 0" mass="1.0" diaginertia="0.1 0.1 0.1"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.02" contype="0" conaffinity="0" mass="0"/>
      <body name="link2" pos="1 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <inertial pos="0.4 0 0" mass="0.8" diaginertia="0.05 0.05 0.05"/>
        <geom type="capsule" fromto="0 0 0 0.8 0 0" size="0.02" contype="0" conaffinity="0" mass="0"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="j1"/><motor joint="j2"/></actuator>
</mujoco>
"""


def _study(arms: int, steps: int, seed: int = 1) -> Any:
    base = load_toml(REPO / "examples" / "reach.toml")
    dt = base["simulator"]["dt"]
    base["task"]["duration"] = steps * dt
    return study_from_config(
        {
            "scenario": base,
            "random": {
                "samples": arms,
                "seed": seed,
                "task.target.pos": {"uniform": [[0.45, 1.0], [0.7, 1.3]]},
                "controller.kp": {"uniform": [100.0, 400.0]},
                "controller.kd": {"uniform": [20.0, 40.0]},
            },
        },
        source="benchmark study",
        base_dir=REPO / "examples",
    )


def _median_ratio(ours: list[float], theirs: list[float]) -> float:
    return statistics.median(t / o for o, t in zip(ours, theirs, strict=True))


def bench_arms(arms: int, steps: int, repeats: int) -> None:
    study = _study(arms, steps)
    scenarios = dict(enumerate(study.check()))
    [(_, members)] = batch_groups(scenarios)
    group = pack(members)
    dt = float(group.dt[0])
    numba.set_num_threads(1)
    run_group(group, threads=1)  # compile / load from the cache
    model = mujoco.MjModel.from_xml_string(MJCF.format(dt=dt))
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.zeros((arms, mujoco.mj_stateSize(model, spec)))
    initial[:, 1:3] = group.q0  # [time, qpos, qvel, …]
    controls = np.ascontiguousarray(np.moveaxis(group.TAU[:steps], -1, 0))  # (arms, steps, 2)
    states, _ = rollout.rollout(model, data, initial, controls)
    gap = np.max(np.abs(states[:, -1, 1:3] - group.Q[steps].T))
    ours, theirs = [], []
    for _ in range(repeats):
        start = time.thread_time()
        run_group(group, threads=1)
        ours.append(time.thread_time() - start)
        start = time.thread_time()
        rollout.rollout(model, data, initial, controls)
        theirs.append(time.thread_time() - start)
    work = arms * steps
    print(f"1. {arms} two-link computed-torque arms x {steps} steps (dt {dt} s), one thread")
    print(f"   skelarm batched loop : {work / statistics.median(ours) / 1e6:8.2f} M arm-steps/s")
    print(f"   mujoco.rollout       : {work / statistics.median(theirs) / 1e6:8.2f} M arm-steps/s")
    ratio = _median_ratio(ours, theirs)
    print(
        f"   ratio {ratio:.1f}x (target >= {ARM_TARGET:.0f}x)  "
        f"[same torques open loop in MuJoCo: final |Δq| max {gap:.2e} rad]"
    )


def _loop(study: Any, variants: range, path: Path) -> None:
    rows = []
    for run in variants:
        scenario = scenario_from_config(study.config(run), base_dir=study.base_dir)
        log = run_scenario(scenario)
        row: dict[str, Any] = {"run": run, **study.values(run)}
        for group, metrics in run_metrics(log).items():
            row.update({f"{group}.{k}": plain(v) for k, v in metrics.items()})
        rows.append(row)
    pd.DataFrame.from_records(rows).to_parquet(path)


def bench_study(arms: int, steps: int, loop: int, repeats: int) -> None:
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    loop = min(loop, arms)
    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch)
        run_study(_study(4, steps), output=out / "warm.parquet")  # compile / load caches
        _loop(_study(4, steps), range(2), out / "warm-loop.parquet")
        for repeat in range(repeats):
            # Fresh variants each repeat: a study's references stay cached in the
            # process, and a repeat of the same study would find them built.
            study = _study(arms, steps, seed=10 + repeat)
            start = time.process_time()
            table = run_study(study, output=out / "study.parquet")
            ours.append(time.process_time() - start)
            start = time.process_time()
            _loop(study, range(loop), out / "loop.parquet")
            theirs.append((time.process_time() - start) * arms / loop)
    assert len(table) == arms and set(table["status"]) == {"ok"}
    print(f"2. a study of {arms} variants end to end (CPU time of this process)")
    print(f"   skelarm study        : {statistics.median(ours):8.2f} s")
    print(
        f"   run_scenario loop    : {statistics.median(theirs):8.2f} s "
        f"(timed over {loop} variants, scaled to {arms})"
    )
    ratio = _median_ratio(ours, theirs)
    print(f"   ratio {ratio:.1f}x (target >= {STUDY_TARGET:.0f}x)")


def bench_parts(arms: int, steps: int) -> None:
    """The CPU time per variant of each part of one study (see the module docstring)."""
    import functools

    import skelarm_study.engine as engine
    import skelarm_study.execute as execute
    from skelarm_study.studyfile import Study

    spent: dict[str, float] = {}
    patched: list[tuple[Any, str, Any]] = []

    def timed(owner: Any, name: str, label: str) -> None:
        original = getattr(owner, name)

        @functools.wraps(original)
        def call(*args: Any, **kwargs: Any) -> Any:
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.process_time() - start

        patched.append((owner, name, original))
        setattr(owner, name, call)

    timed(execute, "prebuild_references", "references (batched, ahead)")
    timed(Study, "check", "scenarios (Study.check)")
    timed(engine, "batch_groups", "batched-loop setup per arm")
    timed(engine, "pack", "packing the arrays")
    timed(engine, "run_group", "the batched loop")
    timed(engine, "group_metrics", "metrics (batched)")
    timed(engine, "make_row", "rows")
    timed(execute, "rows_to_table", "table")
    timed(execute.ResultStore, "finish", "Parquet (and removing the chunks)")
    try:
        with tempfile.TemporaryDirectory() as scratch:
            run_study(_study(4, steps), output=Path(scratch) / "warm.parquet")
            spent.clear()
            start = time.process_time()
            # Its own variants: none of the references the timed studies left cached.
            run_study(_study(arms, steps, seed=2), output=Path(scratch) / "study.parquet")
            total = time.process_time() - start
    finally:
        for owner, name, original in patched:
            setattr(owner, name, original)
    print(f"   per variant by part ({arms} variants, CPU):")
    for label, seconds in [*spent.items(), ("other", total - sum(spent.values()))]:
        print(f"     {label:32s} {seconds / arms * 1e3:7.3f} ms")
    print(f"     {'total':32s} {total / arms * 1e3:7.3f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arms", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--loop", type=int, default=100, help="variants the run_scenario loop runs")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=("arms", "study"))
    parser.add_argument("--parts", action="store_true", help="the study's time per variant by part")
    args = parser.parse_args()
    if args.only in (None, "arms"):
        bench_arms(args.arms, args.steps, args.repeats)
    if args.only in (None, "study"):
        bench_study(args.arms, args.steps, args.loop, max(1, args.repeats // 2))
        if args.parts:
            bench_parts(args.arms, args.steps)


if __name__ == "__main__":
    main()
