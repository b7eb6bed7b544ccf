"""The metric columns of a study's runs: per batched group in one pass, or run by run.

A run's metric sets are those `skelarm.scenario.run_metrics` computes from its log
(every `MetricSpec` that applies to its task type). For the runs of one batched loop
a metric set with a batched form (a plugin's ``skelarm_batched_metrics`` record) is
computed for all of them at once from the loop's arrays (`skelarm.specs.RunBatch`),
without building their logs; the others run per run on the run's log, as
``run_metrics`` does. A batched form that fails falls back to the per-run one, so a
run's values — and its error, when a metric plugin fails — are those of a single run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from skelarm.plugins import Registry
from skelarm.recording import StateLog
from skelarm.scenario import run_metrics
from skelarm.specs import MetricSpec, RunBatch
from skelarm.task import Task
from skelarm_study.batch import Group, _Arm
from skelarm_study.rows import _PLAIN, plain

__all__ = ["MetricSets", "group_metrics", "log_metrics", "run_batch"]

MetricSets = dict[str, dict[str, Any]]
"""{metric set: {metric: value}} of one run, as `run_metrics` returns it."""


def metric_failure(exc: BaseException) -> str:
    """The status of a run whose metric plugin failed."""
    return f"error: a metric plugin failed: {type(exc).__name__}: {exc}"


def log_metrics(log: StateLog, registry: Registry) -> MetricSets | str:
    """`run_metrics` of one log, or the status saying which metric plugin failed."""
    try:
        return {
            group: {name: plain(value) for name, value in named.items()}
            for group, named in run_metrics(log, registry=registry).items()
        }
    except Exception as exc:  # a failing metric plugin is recorded, the study goes on
        return metric_failure(exc)


def run_batch(group: Group, arms: Sequence[_Arm], members: Sequence[int]) -> RunBatch:
    """The finished arms ``members`` of ``group`` as a `RunBatch` (views when it is all of them)."""
    every = len(members) == group.T.shape[1]
    pick: Any = slice(None) if every else list(members)
    channels = {}
    for name, start, width, scalar in arms[members[0]].law.layout:
        block = group.CH[:, start, pick] if scalar else group.CH[:, start : start + width, pick]
        channels[name] = block
    return RunBatch(
        time=group.T[:, pick],
        q=group.Q[:, :, pick],
        dq=group.DQ[:, :, pick],
        tau=group.TAU[:, :, pick],
        tip=group.TIP[:, :, pick],
        models=[arms[a].initial.model for a in members],
        channels=channels,
    )


def group_metrics(
    group: Group,
    arms: Sequence[_Arm],
    tasks: Sequence[Task],
    finished: Sequence[int],
    log_of: Callable[[int], StateLog],
    registry: Registry,
) -> dict[int, MetricSets | str]:
    """The metric sets of the ``finished`` arms of a run ``group`` (by arm index).

    ``tasks[a]`` is arm ``a``'s task and ``log_of(a)`` its log (built only for a
    metric set without a batched form).
    """
    by_sets: dict[tuple[str, ...], tuple[list[MetricSpec], list[int]]] = {}
    by_type: dict[Any, tuple[list[MetricSpec], list[int]]] = {}  # a group's runs share a few
    for a in finished:
        kind = tasks[a].type
        entry = by_type.get(kind)
        if entry is None:
            specs = registry.metrics_for(kind)
            entry = by_type[kind] = by_sets.setdefault(tuple(s.name for s in specs), (specs, []))
        entry[1].append(a)
    out: dict[int, MetricSets | str] = {}
    for specs, members in by_sets.values():
        results: dict[int, MetricSets | str] = {a: {} for a in members}
        batch: RunBatch | None = None
        for spec in specs:
            batched = registry.batched_metric(spec.name)
            values = None
            if batched is not None:
                batch = batch or run_batch(group, arms, members)
                values = _batched_values(batched.compute, batch, [tasks[a] for a in members])
            # Each run's values of a batched set: its row of the columns, made plain
            # column by column (one pass per column, not a lookup per value).
            rows = _rows(values, len(members)) if values is not None else None
            for i, a in enumerate(members):
                sets = results[a]
                if isinstance(sets, str):
                    continue  # an earlier metric set failed on this run
                if rows is not None:
                    sets[spec.name] = rows[i]
                    continue
                try:
                    named = spec.compute(log_of(a), tasks[a])
                except Exception as exc:  # as run_metrics: the run's metrics fail
                    results[a] = metric_failure(exc)
                else:
                    sets[spec.name] = {name: plain(value) for name, value in named.items()}
        out.update(results)
    return out


def _rows(values: dict[str, list[Any]], runs: int) -> list[dict[str, Any]]:
    """The per-run {metric: plain value} of a batched set's columns of ``runs`` values
    each (each run's ``{name: plain(column[i])}``)."""
    names = list(values)
    if not names:
        return [{} for _ in range(runs)]
    columns = [
        column if _PLAIN.issuperset(map(type, column)) else [plain(v) for v in column]
        for column in values.values()
    ]
    return [dict(zip(names, row, strict=True)) for row in zip(*columns, strict=True)]


def _batched_values(
    compute: Callable[[RunBatch, Sequence[Task]], Any], batch: RunBatch, tasks: Sequence[Task]
) -> dict[str, list[Any]] | None:
    """A batched metric set's columns, or None (use the per-run form) when it fails or
    does not give one value per run."""
    try:
        values = {str(name): list(column) for name, column in compute(batch, tasks).items()}
    except Exception:  # the per-run form then decides (and reports) each run's metrics
        return None
    if any(len(column) != len(tasks) for column in values.values()):
        return None
    return values
