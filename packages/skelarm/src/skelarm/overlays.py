"""The task overlay of a run log: what a viewer or a plot draws over the arm.

`log_overlay` rebuilds the task of a log's embedded config and asks its task type's
``overlay`` callable (from the registry) for the targets and paths to draw. The log
player and video export of ``skelarm-gui`` and ``skelarm plot`` all draw this one.
`switched_overlays` gives the overlays after each target switch a GUI recording lists
(``extra.run.interactive.retargets``), for a viewer that follows the run in time.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from skelarm import tomlio
from skelarm.config import ConfigError
from skelarm.interactive import retargets_of
from skelarm.model import Skeleton
from skelarm.plugins import Registry, get_registry, use_registry
from skelarm.recording import StateLog
from skelarm.scenario import task_from_log
from skelarm.specs import Overlay, TargetMarker
from skelarm.task import Task, multi_target_specs, task_from_table, with_active_target

__all__ = ["log_overlay", "switched_overlays"]


def log_overlay(
    log: StateLog, skeleton: Skeleton, registry: Registry | None = None
) -> tuple[Task | None, Overlay, str | None]:
    """The task of ``log``'s embedded config, its overlay on ``skeleton`` (the arm at
    the first frame) and a note for the user when no overlay can be drawn (None when
    all went well or the log simply has no task)."""
    config = log.extra.get("source_config")
    if not isinstance(config, Mapping) or not isinstance(config.get("task"), Mapping):
        return None, Overlay(), None
    registry = registry or get_registry()
    task_type = config["task"].get("type")
    if task_type not in registry.task_types:
        return (
            None,
            Overlay(),
            f"no task overlay: task type {task_type!r} is not installed (install its plugin)",
        )
    try:
        task = task_from_log(log, registry=registry)
    except ConfigError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid [task]"
        return None, Overlay(), f"no task overlay: {first}"
    if task is None:  # pragma: no cover - the config has a [task] table
        return None, Overlay(), None
    try:
        return task, _overlay(task, skeleton, registry), None
    except Exception as exc:  # a plugin's drawing bug must not stop playback
        return task, Overlay(), f"no task overlay: the {task.type!r} overlay failed ({exc})"


def _overlay(task: Task, skeleton: Skeleton, registry: Registry) -> Overlay:
    """``task``'s overlay on ``skeleton``: its type's ``overlay``, else a target ring."""
    spec = registry.task_types[task.type]
    if spec.overlay is not None:
        return spec.overlay(task, skeleton.clone())
    t = task.target_spec
    if t is not None:
        return Overlay(targets=[TargetMarker(tuple(t.pos), t.tolerance, t.color, t.label)])
    return Overlay()


def switched_overlays(
    log: StateLog, task: Task | None, registry: Registry | None = None
) -> list[tuple[int, Overlay]]:
    """``(frame, overlay)`` from each target switch of a GUI recording on (the
    ``{step, target}`` entries of ``extra.run.interactive.retargets``): the task with
    that target active, drawn on the arm as it was at the switch (frame ``step``), so
    the active target and the plan from there are the ones the run followed.

    ``task`` is the log's task (`log_overlay`'s). Empty for a log without switches, a
    task without a target list, or a switch list that does not read (the first
    overlay then stays, as before the list was kept); loops (restarts) change nothing.
    """
    config = log.extra.get("source_config")
    if task is None or "targets" not in task.params or not isinstance(config, Mapping):
        return []
    registry = registry or get_registry()
    try:
        events = retargets_of(log, len(log) - 1, len(multi_target_specs(task)))
    except ConfigError:
        return []
    skeleton = log.skeleton(0)
    q = np.asarray(log["q"], dtype=np.float64)
    out: list[tuple[int, Overlay]] = []
    for step, target in events:
        if target is None:
            continue
        table = tomlio.copy_data(with_active_target(config, target)["task"])
        with use_registry(registry):
            switched, problems, _ = task_from_table(table, registry, None)
        if switched is None or problems:
            continue
        skeleton.set_state(q[step], np.zeros_like(q[step]))
        try:
            out.append((step, _overlay(switched, skeleton, registry)))
        except Exception:  # a plugin's drawing bug must not stop playback
            continue
    return out
