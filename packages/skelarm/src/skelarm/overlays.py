"""The task overlay of a run log: what a viewer or a plot draws over the arm.

`log_overlay` rebuilds the task of a log's embedded config and asks its task type's
``overlay`` callable (from the registry) for the targets and paths to draw. The log
player and video export of ``skelarm-gui`` and ``skelarm plot`` all draw this one.
"""

from __future__ import annotations

from collections.abc import Mapping

from skelarm.config import ConfigError
from skelarm.model import Skeleton
from skelarm.plugins import Registry, get_registry
from skelarm.recording import StateLog
from skelarm.scenario import task_from_log
from skelarm.specs import Overlay, TargetMarker
from skelarm.task import Task

__all__ = ["log_overlay"]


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
    spec = registry.task_types[task.type]
    if spec.overlay is not None:
        try:
            return task, spec.overlay(task, skeleton.clone()), None
        except Exception as exc:  # a plugin's drawing bug must not stop playback
            return task, Overlay(), f"no task overlay: the {task.type!r} overlay failed ({exc})"
    t = task.target_spec
    if t is not None:
        return (
            task,
            Overlay(targets=[TargetMarker(tuple(t.pos), t.tolerance, t.color, t.label)]),
            None,
        )
    return task, Overlay(), None
