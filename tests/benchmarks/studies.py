"""Benchmark of studies (a script; pytest does not collect it).

    uv run python tests/benchmarks/studies.py [--arms 1000] [--steps 1000] [--loop 100] [--repeats 5]
        [--only arms|study] [--parts]

1. The batched loop: ``--arms`` two-link computed-torque arms (the seed arm of
   examples/reach.toml, each with its own target and gains) × ``--steps`` steps, in
   arm-steps per second, against ``mujoco.rollout`` on the equivalent two-link MJCF model
   (same links, masses, inertias, dt, zero gravity, MuJoCo's semi-implicit Euler) rolling
   out the torques our runs applied, open loop. One thread each (numba set to one
   thread, one MjData), timed with ``time.thread_time``, interleaved repeats; the ratio
   is the median of the per-repeat ratios. Target ≥ 15×. (MuJoCo does less work here:
   it applies given torques, while ours computes the control law every step.)
   ``--parts`` also times the loop's parts alone, in ns per arm-step, over the same
   blocks of arms, as the two-joint block loop runs them: the law with its reference
   sample and the checks (the law's form over a block), the reference sample alone,
   the plant (`skelarm.batched.step2` per arm, the checks, the new link angles' four
   libm calls) and the recording (the tip from those angles, the frame copies); the
   rest of the loop is the whole minus those.
2. A study end to end (parse, every run's scenario and reference, the runs, the
   metrics, the Parquet file) of ``--arms`` variants, against a Python loop doing the
   same per variant with ``run_scenario`` (config → scenario → run_scenario →
   run_metrics, then one Parquet file). The loop is timed over ``--loop`` variants and
   scaled to ``--arms`` (its cost per variant is constant once warm: it is warmed until
   `run_scenario` picks the compiled loop, as it does a few runs into any long loop).
   Both process CPU time and wall clock are measured, interleaved: the study runs its
   batched loop and its references over every core numba has, the anchor is one
   thread by nature, so the two ratios differ. The target (≥ 50×) is judged on wall
   clock, the time a user waits for the table; on a machine shared with other work the
   wall clock is noisy, and the CPU ratio is the floor of what the cores can give.
   The ceiling is the wall-clock ratio the study would have if everything but its
   batched loop took no time: the anchor's wall / (the batched loops' process CPU,
   measured in the same runs, / the threads), the most that cutting the rest can give
   (and on CPU, the anchor's CPU / the loops' CPU; the anchor's wall clock, and so the
   wall-clock ceiling, grows with the machine's load, the CPU one much less). The
   tighter ceiling counts the references' kernel too: the anchor's wall / ((the
   batched loops' CPU + the CPU of the compiled passes that build the references, each
   timed with ``time.thread_time`` on the thread that ran it) / the threads), both
   measured in the same runs. A study must build every reference before it runs
   anything (a reference that cannot be built is a config error, found first), and
   those passes' arithmetic is fixed by the bit-for-bit rule, so this is what the
   hardware allows however little the rest of the study costs.
   ``--parts`` then prints the CPU per variant of each step of `run_study`, timed
   where it is called (process CPU, so every thread's): the references are built on a
   thread of their own while the scenarios are built, and a scenario waits for its
   reference, so that thread's CPU counts mostly in the scenarios' part, and the
   references' part is the parsing of their requests. The second column is the main
   thread's own CPU in each part (``time.thread_time``): the Python that runs in
   series, without the reference thread's or the loop's worker threads' CPU.
"""

from __future__ import annotations

import argparse
import math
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

from skelarm import compiled
from skelarm.compiled import sample_joint_reference_into
from skelarm.config import load_toml
from skelarm.integrators import CLAMP
from skelarm.lazyjit import compiling
from skelarm.scenario import run_metrics, run_scenario, scenario_from_config
from skelarm_study import run_study, study_from_config
from skelarm_study.batch import (
    BLOCK,
    _angles2,
    _block2_arrays,
    _law_pass,
    _plant2,
    _record2,
    batch_groups,
    pack,
    run_group,
)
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


@numba.njit(nogil=True)
def _law_part(
    law, update, arms, P3, P, base, dt, gs, mus, params, state, ref, work, q, dq, steps, tau_a,
    chan_a, T,
):  # fmt: skip
    # As the two-joint block loop runs it: per block and step, `_law_pass` (the law's
    # form over the block on the block's arms-innermost arrays, or the law per arm; the
    # checks, the times), the state and link angles held still.
    P3, params, state, ref = (
        compiled.borrowed(P3),
        compiled.borrowed(params),
        compiled.borrowed(state),
        compiled.borrowed(ref),
    )
    work, q, dq = compiled.borrowed(work), compiled.borrowed(q), compiled.borrowed(dq)
    tau_a, chan_a = compiled.borrowed(tau_a), compiled.borrowed(chan_a)
    count = q.shape[0]
    W = BLOCK
    frames = np.zeros(count, dtype=np.int64)
    failed = np.zeros(count, dtype=np.int64)
    for a0 in range(0, count, BLOCK):
        a1 = min(count, a0 + BLOCK)
        B = a1 - a0
        Pf, _, _, x, _, _ = _block2_arrays(P, base, dt, gs, mus, q, dq, a0, a1)
        cs, tau, chan = np.zeros(4 * W), np.zeros((2, W)), np.zeros((chan_a.shape[1], W))
        _angles2(x, B, cs)
        Pv, csv, xv = Pf.reshape((2, 7, W)), cs.reshape((4, W)), x.reshape((4, W))
        alive = np.ones(B, dtype=np.bool_)
        for k in range(steps + 1):
            _law_pass(
                law, update, arms, True, k, dt, P3, q[a0:], dq[a0:], params, state, ref, work,
                tau_a[a0:], chan_a[a0:], Pv, csv, xv, tau, chan, a0, B, alive, frames, failed, T,
            )  # fmt: skip


@numba.njit(nogil=True)
def _reference_part(ref, work, dt, steps):
    ref, work = compiled.borrowed(ref), compiled.borrowed(work)
    count = work.shape[0]
    for a0 in range(0, count, BLOCK):
        for k in range(steps + 1):
            for a in range(a0, min(count, a0 + BLOCK)):
                sample_joint_reference_into(ref[a], k * dt[a], work[a], 0)


@numba.njit(nogil=True)
def _plant_part(P, base, dt, g, mu, q0, dq0, steps, limits):
    # As the two-joint block loop steps a block: the step of every arm (step2,
    # vectorised), the finite check and commit, the new link angles (libm).
    count = q0.shape[0]
    W = BLOCK
    for a0 in range(0, count, BLOCK):
        a1 = min(count, a0 + BLOCK)
        B = a1 - a0
        Pf, gb, mub, x, dtb, _ = _block2_arrays(P, base, dt, g, mu, q0, dq0, a0, a1)
        nxt, tau, cs = np.zeros(4 * W), np.zeros(2 * W), np.zeros(4 * W)
        alive = np.ones(B, dtype=np.bool_)
        _angles2(x, B, cs)
        for _ in range(steps):
            _plant2(Pf, x, tau, cs, dtb, gb, mub, limits == CLAMP, B, nxt)
            for a in range(B):
                for r in range(4):
                    if not math.isfinite(nxt[r * W + a]):
                        alive[a] = False
                for r in range(4):
                    x[r * W + a] = nxt[r * W + a]
            _angles2(x, B, cs)


@numba.njit(nogil=True)
def _recording_part(P, base, dt, g, mu, q0, dq0, steps, TIP, Q, DQ, TAU, CH):
    # The two-joint block loop's recording of a frame (the values copied do not matter).
    count = q0.shape[0]
    width = CH.shape[1]
    W = BLOCK
    for a0 in range(0, count, BLOCK):
        a1 = min(count, a0 + BLOCK)
        B = a1 - a0
        Pf, _, _, x, _, baseb = _block2_arrays(P, base, dt, g, mu, q0, dq0, a0, a1)
        tau, cs = np.zeros(2 * W), np.zeros(4 * W)
        chan = np.zeros((B, width))
        for k in range(steps + 1):
            _record2(
                Pf, baseb, x, tau, cs, B, TIP[k, :, a0:a1], Q[k, 0, a0:a1], Q[k, 1, a0:a1],
                DQ[k, 0, a0:a1], DQ[k, 1, a0:a1], TAU[k, 0, a0:a1], TAU[k, 1, a0:a1],
            )  # fmt: skip
            for j in range(width):
                for a in range(B):
                    CH[k, j, a0 + a] = chan[a, j]


def bench_loop_parts(group: Any, repeats: int) -> None:
    """The block loop's parts alone (ns per arm-step), each timed as the loop does it."""
    count, steps = group.q0.shape[0], group.steps
    work = group.work.copy()
    tau, chan = np.empty_like(group.q0), np.empty((count, group.CH.shape[1]))
    stamps = np.empty_like(group.T)  # the law part's times (T is the loop's)
    limits = group.limits
    plant_inputs = (group.P, group.base, group.dt, group.gs, group.mus, group.q0, group.dq0)
    parts = {
        "whole loop": lambda: run_group(group, threads=1),
        "law (with its reference)": lambda: _law_part(
            group.law,
            group.update,
            group.arms,
            group.P3,
            group.P,
            group.base,
            group.dt,
            group.gs,
            group.mus,
            group.params,
            group.state,
            group.ref,
            work,
            group.q0,
            group.dq0,
            steps,
            tau,
            chan,
            stamps,
        ),
        "reference sample alone": lambda: _reference_part(group.ref, work, group.dt, steps),
        "plant (step2 + angles)": lambda: _plant_part(*plant_inputs, steps, limits),
        "recording (tip + frames)": lambda: _recording_part(
            *plant_inputs, steps, group.TIP, group.Q, group.DQ, group.TAU, group.CH
        ),
    }
    for part in parts.values():
        part()  # compile
    times: dict[str, list[float]] = {name: [] for name in parts}
    for _ in range(repeats):
        for name, part in parts.items():
            start = time.thread_time()
            part()
            times[name].append(time.thread_time() - start)
    run_group(group, threads=1)  # leave the group's frames as the loop wrote them
    per = {name: statistics.median(t) / (count * (steps + 1)) * 1e9 for name, t in times.items()}
    print("   parts, ns per arm-step (median):")
    for name, ns in per.items():
        print(f"     {name:28s} {ns:7.0f}")
    rest = per["whole loop"] - sum(
        per[name]
        for name in (
            "law (with its reference)",
            "plant (step2 + angles)",
            "recording (tip + frames)",
        )
    )
    print(f"     {'rest (checks, copies, calls)':28s} {rest:7.0f}")


def bench_arms(arms: int, steps: int, repeats: int, parts: bool = False) -> None:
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
    if parts:
        bench_loop_parts(group, repeats)


def _loop(study: Any, variants: range, path: Path) -> list[str]:
    """The anchor: one `run_scenario` per variant, then one Parquet file; returns the
    path each run took (``run.loop``)."""
    rows, loops = [], []
    for run in variants:
        scenario = scenario_from_config(study.config(run), base_dir=study.base_dir)
        log = run_scenario(scenario)
        loops.append(log.extra["run"]["loop"])
        row: dict[str, Any] = {"run": run, **study.values(run)}
        for group, metrics in run_metrics(log).items():
            row.update({f"{group}.{k}": plain(v) for k, v in metrics.items()})
        rows.append(row)
    pd.DataFrame.from_records(rows).to_parquet(path)
    return loops


class _LoopClock:
    """Process CPU spent in the study's batched loops (`engine.run_group`, wrapped while
    the clock is on: a few calls per study, one per group of a chunk)."""

    def __init__(self) -> None:
        import skelarm_study.engine as engine

        self.engine = engine
        self.original = engine.run_group
        self.cpu = 0.0

    def __enter__(self) -> _LoopClock:
        original = self.original

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                self.cpu += time.process_time() - start

        self.engine.run_group = timed
        return self

    def __exit__(self, *exc: object) -> None:
        self.engine.run_group = self.original


class _ReferenceClock:
    """CPU spent in the compiled passes that build a study's references (the reaching
    task's batch builder shares its paths out with `skelarm.threads.share_out`, wrapped
    while the clock is on): each range is timed with ``time.thread_time`` on the thread
    that runs it, so the passes' CPU counts and nothing else does."""

    def __init__(self) -> None:
        import threading

        import skelarm_tasks_reaching.reference as reference

        self.module = reference
        self.original = reference.share_out
        self.lock = threading.Lock()
        self.cpu = 0.0

    def __enter__(self) -> _ReferenceClock:
        original = self.original

        def shared(part: Any, bounds: Any) -> None:
            def timed(v0: int, v1: int) -> None:
                start = time.thread_time()
                try:
                    part(v0, v1)
                finally:
                    spent = time.thread_time() - start
                    with self.lock:
                        self.cpu += spent

            original(timed, bounds)

        self.module.share_out = shared
        return self

    def __exit__(self, *exc: object) -> None:
        self.module.share_out = self.original


def bench_study(arms: int, steps: int, loop: int, repeats: int) -> None:
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    loop = min(loop, arms)
    ours: dict[str, list[float]] = {"cpu": [], "wall": [], "loop": [], "references": []}
    theirs: dict[str, list[float]] = {"cpu": [], "wall": []}
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "study.parquet"
        with compiling():  # compile / load the batched loop's kernels, not tier a short study
            run_study(_study(4, steps), output=out)
        # The anchor warmed until run_scenario runs compiled: a process looping over
        # 1000 runs interprets only its first few (tiered runs, docs/kernel.md), which
        # the --loop variants timed here, scaled to 1000, would overstate tenfold. One
        # run compiled on purpose gets its kernels (and so warms a cold disk cache).
        warm = _study(40, steps)
        with compiling():
            run_scenario(scenario_from_config(warm.config(0), base_dir=warm.base_dir))
        for run in range(1, 40):
            if _loop(warm, range(run, run + 1), out) == ["compiled"]:
                break
        else:
            raise RuntimeError("run_scenario never chose the compiled loop in 40 runs")
        for repeat in range(repeats):
            # Fresh variants each repeat: a study's references stay cached in the
            # process, and a repeat of the same study would find them built.
            study = _study(arms, steps, seed=10 + repeat)
            with _LoopClock() as clock, _ReferenceClock() as references:
                wall, cpu = time.perf_counter(), time.process_time()
                table = run_study(study, output=out)
                ours["wall"].append(time.perf_counter() - wall)
                ours["cpu"].append(time.process_time() - cpu)
            ours["loop"].append(clock.cpu)
            ours["references"].append(references.cpu)
            wall, cpu = time.perf_counter(), time.process_time()
            paths = _loop(study, range(loop), out)
            theirs["wall"].append((time.perf_counter() - wall) * arms / loop)
            theirs["cpu"].append((time.process_time() - cpu) * arms / loop)
            assert set(paths) == {"compiled"}, paths
    assert len(table) == arms and set(table["status"]) == {"ok"}
    threads = numba.get_num_threads()
    print(
        f"2. a study of {arms} variants end to end (the study on {threads} threads, "
        "the loop on one; medians)"
    )
    print("                          process CPU     wall clock")
    print(
        f"   skelarm study        : {statistics.median(ours['cpu']):8.2f} s   "
        f"{statistics.median(ours['wall']):8.2f} s"
    )
    print(
        f"   run_scenario loop    : {statistics.median(theirs['cpu']):8.2f} s   "
        f"{statistics.median(theirs['wall']):8.2f} s   "
        f"(timed over {loop} variants, scaled to {arms})"
    )
    cpu_ratio = _median_ratio(ours["cpu"], theirs["cpu"])
    wall_ratio = _median_ratio(ours["wall"], theirs["wall"])
    print(
        f"   ratio {wall_ratio:.1f}x wall clock (the target, >= {STUDY_TARGET:.0f}x), "
        f"{cpu_ratio:.1f}x process CPU"
    )
    # The ceiling: the study's batched loops alone, their CPU spread over the threads.
    ceiling = _median_ratio([o / threads for o in ours["loop"]], theirs["wall"])
    on_cpu = _median_ratio(ours["loop"], theirs["cpu"])
    print(
        f"   ceiling {ceiling:.1f}x wall clock ({on_cpu:.1f}x process CPU): the ratio if all "
        "but the batched loop took no time"
    )
    print(
        f"     (the anchor's wall over the batched loop's {statistics.median(ours['loop']):.2f} s "
        f"of CPU on {threads} threads, measured in these runs: no cut elsewhere gets past it)"
    )
    # The tighter one: the batched loops and the references' compiled passes alone.
    kernels = [o + r for o, r in zip(ours["loop"], ours["references"], strict=True)]
    tighter = _median_ratio([k / threads for k in kernels], theirs["wall"])
    tighter_cpu = _median_ratio(kernels, theirs["cpu"])
    print(
        f"   ceiling {tighter:.1f}x wall clock ({tighter_cpu:.1f}x process CPU): the ratio if all "
        "but the batched loop and the references' kernel took no time"
    )
    print(
        f"     (the anchor's wall over the loop's {statistics.median(ours['loop']):.2f} s and the "
        f"references' passes' {statistics.median(ours['references']):.2f} s of CPU on {threads} "
        "threads: every reference is built before a run starts, its arithmetic fixed)"
    )


def bench_parts(arms: int, steps: int) -> None:
    """The CPU time per variant of each part of one study (see the module docstring)."""
    import functools

    import skelarm_study.engine as engine
    import skelarm_study.execute as execute
    from skelarm_study.studyfile import Study

    spent: dict[str, float] = {}
    own: dict[str, float] = {}  # the calling (main) thread's own CPU
    patched: list[tuple[Any, str, Any]] = []

    def timed(owner: Any, name: str, label: str) -> None:
        original = getattr(owner, name)

        @functools.wraps(original)
        def call(*args: Any, **kwargs: Any) -> Any:
            start, mine = time.process_time(), time.thread_time()
            try:
                return original(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.process_time() - start
                own[label] = own.get(label, 0.0) + time.thread_time() - mine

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
            own.clear()
            start, mine = time.process_time(), time.thread_time()
            # Its own variants: none of the references the timed studies left cached.
            run_study(_study(arms, steps, seed=2), output=Path(scratch) / "study.parquet")
            total, total_own = time.process_time() - start, time.thread_time() - mine
    finally:
        for owner, name, original in patched:
            setattr(owner, name, original)
    print(
        f"   per variant by part ({arms} variants, CPU: the process's, then the main thread's own)"
    )
    rest = ("other", total - sum(spent.values()), total_own - sum(own.values()))
    for label, seconds, mine in [*((k, v, own[k]) for k, v in spent.items()), rest]:
        print(f"     {label:32s} {seconds / arms * 1e3:7.3f} ms  {mine / arms * 1e3:7.3f} ms")
    print(f"     {'total':32s} {total / arms * 1e3:7.3f} ms  {total_own / arms * 1e3:7.3f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arms", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--loop", type=int, default=100, help="variants the run_scenario loop runs")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=("arms", "study"))
    parser.add_argument(
        "--parts",
        action="store_true",
        help="each section by part: the batched loop's, the study's time per variant",
    )
    args = parser.parse_args()
    if args.only in (None, "arms"):
        bench_arms(args.arms, args.steps, args.repeats, args.parts)
    if args.only in (None, "study"):
        bench_study(args.arms, args.steps, args.loop, max(1, args.repeats // 2))
        if args.parts:
            bench_parts(args.arms, args.steps)


if __name__ == "__main__":
    main()
