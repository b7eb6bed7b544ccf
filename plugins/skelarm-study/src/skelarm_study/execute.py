"""`run_study`: check every run, run the chunks here or on a Dask cluster, gather the table.

Order of work: every run's scenario is built first (so every bad value is reported
before anything runs); finished rows of an interrupted study are read back
(``resume``); the remaining runs are cut into chunks, and each chunk is run by
`skelarm_study.engine.run_chunk` — in this process, or on the workers of a Dask
cluster (``workers=N`` starts a local one, ``scheduler="tcp://host:8786"`` joins a
running one). Chunks are saved as they finish, and the table is sorted by run, so it
is the same table, row for row, wherever and in whatever order the chunks ran.

Without a cluster, the batched runs run here (the batched loop uses every core
itself) and the single runs — controllers with no compiled law, or every run with
``batched=False`` — here too, or meanwhile in a pool of local worker processes
(``processes``; `single_processes` says when they are worth it).

Workers build the scenarios from the study (plain data) with their own installed
plugins; a registry passed here is used by the local path only.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import multiprocessing
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd

from skelarm.plugins import Registry, get_registry
from skelarm.scenario import Scenario, resolve_run
from skelarm_study.batch import FramePool, offers_law_of
from skelarm_study.engine import collector_paused, run_chunk
from skelarm_study.references import prebuild_references, study_registry
from skelarm_study.store import ResultStore, rows_to_table, write_bytes
from skelarm_study.studyfile import RunMemo, Study, load_study

__all__ = ["DEFAULT_CHUNK", "chunks", "run_study", "single_processes"]

DEFAULT_CHUNK = 256
"""Runs per chunk: enough arms to fill a batched loop, few enough to lose little on a kill."""

PROCESS_START_COST = 2.5
"""Seconds a fresh worker process takes before its first run (importing skelarm, numba
and the plugins, loading the kernels from the disk cache)."""
PYTHON_STEP_COST = 30e-6
"""Seconds per step of a single run on the Python loop (a controller with no compiled
law; 29 µs measured for the joint trackers before compiled runs existed)."""
COMPILED_STEP_COST = 2e-6
"""Seconds per step of a compiled single run."""
RUN_COST = 5e-3
"""Seconds per single run besides its steps (reference, log, metrics)."""

Progress = Callable[[int, int], None]


def chunks(runs: Sequence[int], size: int) -> list[list[int]]:
    """``runs`` cut into consecutive pieces of at most ``size``."""
    return [list(runs[i : i + size]) for i in range(0, len(runs), size)]


def run_study(
    study: Study | str | Path,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    save_logs: str | Path | None = None,
    log_runs: Iterable[int] | None = None,
    batched: bool | None = None,
    processes: int | None = 0,
    progress: Progress | None = None,
    registry: Registry | None = None,
) -> pd.DataFrame:
    """Run every run of ``study`` (a `Study` or a study file) and return the results table.

    ``output`` (``.parquet`` or ``.csv``) is written atomically at the end, with the
    finished chunks kept beside it meanwhile so that ``resume=True`` continues an
    interrupted study. ``save_logs`` keeps each finished run's ``.sklog.npz`` there
    (only the runs in ``log_runs``, when given). ``batched=False`` runs every run
    singly (the reference path the batched loop is checked against), ``batched=True``
    every run with a compiled law in the batched loop; the default, None, batches
    them unless running them one by one is sooner: a short study in a process whose
    kernel cache is cold (the first after installing or upgrading skelarm) runs each
    run on the loop `run_scenario` picks, rather than wait a minute for the batched
    loop to compile (`skelarm_study.batch.quicker_singly`).
    ``processes`` is how many local worker processes run the single runs (0: all in
    this process; None: as `single_processes` decides; ``skelarm study`` passes
    None); a cluster (``workers``, ``scheduler``) runs everything instead. Worker
    processes, local or a local cluster's, start as fresh interpreters that import
    the main module: a script starting them needs ``if __name__ == "__main__":``.
    ``progress(done, total)`` is called as chunks finish.
    Raises `ConfigError` (naming the study file and key) before running anything.
    """
    if not isinstance(study, Study):
        study = load_study(study)
    if workers is not None and scheduler is not None:
        raise ValueError("give workers (a local cluster) or scheduler (a running one), not both")
    if processes and (workers is not None or scheduler is not None):
        raise ValueError("processes is for a study run without a cluster (workers, scheduler)")
    if processes is not None and processes < 0:
        raise ValueError(f"processes must be >= 0, got {processes}")
    base = registry or get_registry()
    prepared = study_registry(base)
    with contextlib.ExitStack() as paused, contextlib.ExitStack() as writing:
        # The collector paused while the study builds and runs here, as run_chunk
        # pauses it for its batched runs (see there; its single runs run with it on):
        # one pause, not one per chunk, each of whose ends had the collector walk
        # every object the study made. A cluster's client runs with it on.
        paused.enter_context(collector_paused())
        memo = RunMemo()  # what the reference requests parse, their scenarios reuse
        if batched is not False:
            prebuild_references(study, range(len(study)), prepared, memo)
        built = study.check(registry=prepared, memo=memo)
        if workers is not None or scheduler is not None:
            paused.close()
        # The chunk files written on a thread of the store's while the study goes on.
        store = ResultStore(study, output, background=True) if output is not None else None
        writing.enter_context(_chunks_written(store))
        done = store.start(resume=resume) if store is not None else {}
        pending = [run for run in range(len(study)) if run not in done]
        total = len(study)
        if progress is not None:
            progress(len(done), total)
        selected = None if log_runs is None else frozenset(log_runs)
        options: dict[str, Any] = {"save_logs": save_logs, "log_runs": selected, "batched": batched}
        if save_logs is not None:
            Path(save_logs).mkdir(parents=True, exist_ok=True)
        rows = dict(done)
        if workers is None and scheduler is None:
            size = chunk_size or DEFAULT_CHUNK
            scenarios = dict(enumerate(built))
            singles = [
                run
                for run in pending
                if not (batched is not False and offers_law_of(scenarios[run]))
            ]
            if processes is None:
                processes = 0 if registry is not None else single_processes(scenarios, singles)
            elsewhere = singles if processes > 0 else []
            sent = set(elsewhere)
            here = [run for run in pending if run not in sent]
            with _process_pool(processes if elsewhere else 0) as pool:
                # The pool's chunks run while this process runs its own.
                submitted = [
                    pool.submit(run_chunk, study, piece, **options)
                    for piece in chunks(
                        elsewhere, chunk_size or _piece_size(len(elsewhere), processes)
                    )
                ]
                frames = FramePool()  # the chunks here reuse their frame arrays
                local: Iterator[list[dict[str, Any]]] = (
                    run_chunk(
                        study, chunk, scenarios=scenarios, registry=base, frames=frames, **options
                    )
                    for chunk in chunks(here, size)
                )
                _gather(itertools.chain(local, _finished(submitted)), rows, store, progress, total)
            # The scenarios freed now, with the collector still off: by reference
            # counting alone. Kept until it is back on, they would all be walked by
            # the collection its first allocation then starts (it counted every
            # object the study made meanwhile): 6-12 ms per 1000 runs, 2-3 without.
            del built, scenarios
        else:
            del built  # workers build their own
            with _dask_client(workers, scheduler) as client:
                count = workers or max(1, len(client.scheduler_info().get("workers", {})))
                size = chunk_size or _piece_size(len(pending), count)
                _gather(
                    _on_cluster(client, study, chunks(pending, size), options),
                    rows,
                    store,
                    progress,
                    total,
                )
        table = rows_to_table(study, rows.values())
        if store is not None:
            store.finish(table)
    return table


@contextmanager
def _chunks_written(store: ResultStore | None) -> Iterator[None]:
    """On the way out by an exception (Ctrl-C included), the chunks handed to the
    store's writer are waited for (so that ``--resume`` finds them; a failed write is
    not raised over the exception). On the way out otherwise, `ResultStore.finish`
    has waited for them."""
    try:
        yield
    except BaseException:
        if store is not None:
            with contextlib.suppress(Exception):
                store.wait()
        raise


def single_processes(scenarios: dict[int, Scenario], singles: Sequence[int]) -> int:
    """How many local worker processes the single runs ``singles`` are worth: the cores
    this process may use (at most one per run) when the runs' estimated time alone
    exceeds what starting that many processes costs and gives back; 0 otherwise.

    A run's estimate is its steps × `PYTHON_STEP_COST` (no compiled law) or
    `COMPILED_STEP_COST`, plus `RUN_COST`; spread over P processes the work W takes
    `PROCESS_START_COST` + W / P instead of W.
    """
    count = min(_usable_cores(), len(singles))
    if count < 2:
        return 0
    work = 0.0
    for run in singles:
        scenario = scenarios[run]
        try:
            steps = resolve_run(scenario).steps
        except Exception:  # the run itself reports it
            continue
        step = COMPILED_STEP_COST if offers_law_of(scenario) else PYTHON_STEP_COST
        work += RUN_COST + steps * step
    return count if work * (1.0 - 1.0 / count) > PROCESS_START_COST else 0


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _piece_size(runs: int, processes: int) -> int:
    """Chunks small enough that ``processes`` share the work evenly (four each)."""
    return max(1, min(DEFAULT_CHUNK, math.ceil(runs / (4 * max(1, processes)))))


@contextmanager
def _process_pool(processes: int) -> Iterator[Any]:
    """A pool of ``processes`` fresh interpreters (spawned: forking a process whose numba
    threads are running is unsafe), or None for 0; on the way out (Ctrl-C included)
    the chunks not started are cancelled and the pool waits for its workers."""
    if processes == 0:
        yield None
        return
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn"))
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _finished(futures: list[Any]) -> Iterator[list[dict[str, Any]]]:
    from concurrent.futures import as_completed

    for future in as_completed(futures):
        yield future.result()


def _gather(
    results: Iterable[list[dict[str, Any]]],
    rows: dict[int, dict[str, Any]],
    store: ResultStore | None,
    progress: Progress | None,
    total: int,
) -> None:
    for chunk_rows in results:
        if store is not None:
            store.add(chunk_rows)
        for row in chunk_rows:
            rows[row["run"]] = row
        if progress is not None:
            progress(len(rows), total)


@contextmanager
def _dask_client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler)
        except OSError as exc:  # distributed's own text is "Timed out trying to connect…"
            raise ConnectionError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        with client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _on_cluster(
    client: Any, study: Study, pieces: list[list[int]], options: dict[str, Any]
) -> Iterator[list[dict[str, Any]]]:
    from dask.distributed import as_completed

    shared = client.scatter(study, broadcast=True)
    save_logs = options["save_logs"]
    sent = {**options, "save_logs": save_logs is not None}
    futures = [
        client.submit(_chunk_and_logs, shared, piece, pure=False, **sent) for piece in pieces
    ]
    try:
        for future in as_completed(futures):
            rows, logs = future.result()
            for name, data in logs.items():
                write_bytes(Path(save_logs) / name, data)
            yield rows
    finally:
        client.cancel(futures)


def _chunk_and_logs(
    study: Study, runs: Sequence[int], *, save_logs: bool, **options: Any
) -> tuple[list[dict[str, Any]], dict[str, bytes]]:
    """`run_chunk` on a cluster's worker, its logs sent back with its rows (by file
    name): ``--save-logs DIR`` is a folder where the study was started, which a
    worker on another machine (or in another working directory) does not see."""
    with tempfile.TemporaryDirectory(prefix="skelarm-study-logs-") as scratch:
        rows = run_chunk(study, runs, save_logs=scratch if save_logs else None, **options)
        logs = {path.name: path.read_bytes() for path in sorted(Path(scratch).iterdir())}
    return rows, logs
