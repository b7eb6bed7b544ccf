"""Running a chunk of a study's runs in this process: batched where possible, else singly.

`run_chunk` is the unit of work everywhere — called in-process for a local study and
sent to Dask workers otherwise — so a table is the same wherever its chunks ran.
Runs whose controllers the batched loop knows (`skelarm_study.batch`) and that share
the joint count, controller type and step count run together in one compiled loop
over all their arms; every other run goes through `run_scenario`, one at a time.
Either way a run's log is the one `run_scenario` gives for that run alone.
"""

from __future__ import annotations

import contextlib
import functools
import gc
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from skelarm.lazyjit import compiling
from skelarm.plugins import Registry, get_registry
from skelarm.recording import StateLog
from skelarm.scenario import Scenario, run_scenario
from skelarm.simulate import SimulationError
from skelarm.task import Task
from skelarm_study.batch import (
    FramePool,
    Group,
    arm_log,
    arm_status,
    batch_groups,
    pack,
    quicker_singly,
    run_group,
)
from skelarm_study.metrics import MetricSets, group_metrics, log_metrics
from skelarm_study.references import prebuild_references, study_registry
from skelarm_study.rows import (
    OK,
    final_columns_of,
    final_state,
    make_row,
    status_diverged,
    status_error,
)
from skelarm_study.studyfile import RunMemo, Study

__all__ = ["collector_as_outside", "collector_paused", "log_path", "run_chunk", "run_single"]

Outcome = tuple[str, StateLog | None]
"""A run's status and its log (complete when ok, partial when it diverged)."""


def run_single(scenario: Scenario, *, compiled: bool = True) -> Outcome:
    """Run one scenario with `run_scenario`; divergence and errors become a status.

    ``compiled``: on the compiled loop (a study's runs are many, and the batched loop
    runs compiled too); else on the loop `run_scenario` picks (`quicker_singly`)."""
    try:
        with compiling() if compiled else contextlib.nullcontext():
            return OK, run_scenario(scenario)
    except SimulationError as exc:
        return status_diverged(exc.time), exc.log
    except Exception as exc:  # a failing run is recorded, the others go on
        return status_error(exc), None


_OUTSIDE: list[bool] = []
"""Whether the collector was on outside the outermost `collector_paused` in progress,
once per pause in progress."""


@contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off inside, as it was outside.

    Building a study's variants allocates many small objects (configs, tasks,
    controllers, arrays) while thousands of others stay alive, and each allocation
    burst runs a collection that walks the live ones: ~10 % of a 1000-variant study's
    CPU, measured, for no garbage (such a study leaves no reference cycle to collect,
    measured: `gc.collect()` after it finds 0 objects). Memory is still freed by
    reference counting; a cycle made inside waits for the next collection after.
    """
    enabled = gc.isenabled()
    _OUTSIDE.append(_OUTSIDE[0] if _OUTSIDE else enabled)
    gc.disable()
    try:
        yield
    finally:
        _OUTSIDE.pop()
        if enabled:
            gc.enable()


@contextmanager
def collector_as_outside() -> Iterator[None]:
    """The collector as it was outside every `collector_paused` in progress (on, unless
    the caller turned it off), and inside as it was."""
    enabled = gc.isenabled()
    if _OUTSIDE and _OUTSIDE[0]:
        gc.enable()
    try:
        yield
    finally:
        if not enabled:
            gc.disable()


def log_path(directory: str | Path, run: int) -> Path:
    """Where ``--save-logs`` keeps run ``run``'s log."""
    return Path(directory) / f"run-{run:06d}.sklog.npz"


def run_chunk(
    study: Study,
    runs: Sequence[int],
    *,
    save_logs: str | Path | None = None,
    log_runs: frozenset[int] | None = None,
    batched: bool | None = None,
    scenarios: Mapping[int, Scenario] | None = None,
    registry: Registry | None = None,
    frames: FramePool | None = None,
) -> list[dict[str, Any]]:
    """The rows of ``runs`` (in that order).

    ``batched``: True runs every run with a compiled law in the batched loop, False
    every run singly, None (the default) batched where that is sooner than running
    them one by one (`quicker_singly`: a short study on a cold kernel cache).
    ``scenarios`` are already built scenarios to reuse (a local study built them all
    to check them); the others are built here. ``save_logs`` keeps the runs' logs in
    that directory (only those in ``log_runs``, when given): a finished run's whole
    log, a diverged run's frames up to the divergence. ``frames``: the frame arrays
    of the batched groups are taken from there and given back (a study's chunks reuse
    them); None: a pool for this chunk's groups alone.
    """
    base = registry or get_registry()
    pool = FramePool() if frames is None else frames
    registry = study_registry(base)
    rows: dict[int, dict[str, Any]] = {}

    def add(run: int, status: str, metrics: MetricSets | str | None, final: dict) -> None:
        repeat = study.repeat(run) if study.repeats > 1 else None
        rows[run] = make_row(run, study.values(run), repeat, status, metrics, final)

    def wanted(run: int) -> bool:
        return log_runs is None or run in log_runs

    tiered: set[int] = set()  # runs left to run_scenario's own choice of loop
    with collector_paused():
        built = _built(study, runs, batched is not False, scenarios, registry)
        if batched is not False:
            for members, arms in batch_groups(built):
                if batched is None and quicker_singly(arms):
                    tiered.update(members)
                    continue
                group = pack(arms, pool)
                run_group(group)
                log_of = functools.cache(functools.partial(_arm_log, arms, group))
                statuses = [arm_status(arm, group, a) for a, arm in enumerate(arms)]
                finished = [a for a, status in enumerate(statuses) if status == OK]
                tasks = [_task(built[run]) for run in members]
                metrics = group_metrics(group, arms, tasks, finished, log_of, registry)
                finals = _finals(group)
                for a, run in enumerate(members):
                    # A diverged run keeps the frames recorded before it diverged (as
                    # `skelarm run --save` does).
                    if save_logs is not None and wanted(run):
                        log_of(a).save(log_path(save_logs, run))
                    add(run, statuses[a], metrics.get(a), finals[a])
                log_of.cache_clear()  # its logs are views of the frames
                pool.release(group)
    # The single runs with the collector on (even in a study paused around this): a
    # controller with no compiled law runs its own Python every step, which may well
    # make reference cycles.
    for run in runs:
        if run in rows:
            continue
        with collector_as_outside():
            status, log = run_single(built[run], compiled=run not in tiered)
        # A run that failed otherwise than by diverging has no log.
        if save_logs is not None and log is not None and wanted(run):
            log.save(log_path(save_logs, run))
        add(
            run,
            status,
            log_metrics(log, registry) if log is not None and status == OK else None,
            final_state(log) if log is not None else {},
        )
    return [rows[run] for run in runs]


def _built(
    study: Study,
    runs: Sequence[int],
    batched: bool,
    scenarios: Mapping[int, Scenario] | None,
    registry: Registry,
) -> dict[int, Scenario]:
    """The scenarios of ``runs``: those in ``scenarios``, the others built (their
    references first, together, when the runs are batched)."""
    missing = [run for run in runs if not scenarios or run not in scenarios]
    memo = RunMemo()  # what the reference requests parse, their scenarios reuse
    if batched and missing:
        prebuild_references(study, missing, registry, memo)
    return {
        run: (
            scenarios[run]
            if scenarios and run in scenarios
            else study.scenario(run, registry=registry, memo=memo)
        )
        for run in runs
    }


def _arm_log(arms: Sequence[Any], group: Group, a: int) -> StateLog:
    return arm_log(arms[a], group, a)


def _task(scenario: Scenario) -> Task:
    assert scenario.task is not None  # a batched run is a controlled run
    return scenario.task


def _finals(group: Group) -> list[dict[str, float]]:
    """Each arm's final-state columns: its last kept frame (none: no columns), every
    arm's gathered at once (one index per array, not three per arm)."""
    kept = group.frames.tolist()
    arms = np.arange(len(kept))
    last = np.maximum(group.frames - 1, 0)  # an arm with no frame is left out below
    q, dq, tip = (array[last, :, arms] for array in (group.Q, group.DQ, group.TIP))
    finals = final_columns_of(q, dq, tip)
    return [final if frames > 0 else {} for final, frames in zip(finals, kept, strict=True)]
