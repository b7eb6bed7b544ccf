"""The ``trajectory_tracking`` and ``joint_trajectory_tracking`` tasks: follow a recording.

Both read a recorded run (``.sklog.npz``): ``trajectory_tracking`` its tip path (the
``tip`` channel, or the tip computed from ``q`` and the log's geometry), converted to
joint angles by IK on the tracking arm; ``joint_trajectory_tracking`` its joint
angles ``q`` directly (the joint count must match the arm's).

Keys of ``[task]`` (besides the shared ``type`` and ``duration``):

| key | default | meaning |
|---|---|---|
| ``file`` | required | the log, relative to the scenario file's folder |
| ``filter`` | ``"none"`` | zero-phase smoothing of the samples (`skelarm_tasks_tracking.filters`) |
| ``interpolator`` | ``"cubic_spline"`` | resampling onto the simulator's grid (`skelarm_tasks_tracking.interpolate`) |
| ``start`` | ``"initial"`` | ``"on_path"`` poses the arm on the reference's first point before the run |
| ``ik_method`` | ``"lm_sugihara"`` | IK method of the tip → joint conversion (``trajectory_tracking``) |
| ``duration`` | the reference's length | run length (s); past the recording's end the reference rests at its end point |

When the scenario loads, the recording's samples replace ``file`` in the ``[task]``
table: ``reference = { source = "<file as given>", time = [...], tip = [[x, y], ...] }``
(``q = [[...], ...]`` for joint tracking). Run logs embed that table, so ``rerun_log``
and exported scenarios need no external file; a ``reference`` table may also be
written by hand. Samples are re-timed to start at t = 0.

The filters assume uniform sampling: a recording with uneven time steps is first
resampled linearly onto a uniform grid with as many samples.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

from skelarm import Overlay, PathMarker, SampledJointReference, Skeleton, Task
from skelarm.config import ConfigError, FiniteList, Problem, structure
from skelarm.kinematics import tip_position
from skelarm.scenario import load_reference_log
from skelarm_tasks_reaching.reference import joint_reference_from_tip_path, reference_grid
from skelarm_tasks_tracking.common import check_ik_method, check_start, pose_at_tip
from skelarm_tasks_tracking.filters import FilterSettings, apply_filter, parse_filter
from skelarm_tasks_tracking.interpolate import InterpolatorSettings, interpolate, parse_interpolator

__all__ = [
    "JOINT_CHANNEL",
    "TIP_CHANNEL",
    "RecordedReference",
    "build_joint_tracking_reference",
    "build_tip_tracking_reference",
    "joint_tracking_initial_pose",
    "joint_tracking_overlay",
    "prepare_recorded",
    "recorded_reference",
    "tip_tracking_initial_pose",
    "tip_tracking_overlay",
    "validate_recorded",
]

FloatArray = NDArray[np.float64]
KeyPath = tuple[str | int, ...]

TIP_CHANNEL = "tip"
JOINT_CHANNEL = "q"
TASK_KEYS = ("reference", "filter", "interpolator", "start", "ik_method")
# Relative spread of the time steps below which a recording counts as uniformly sampled.
_UNIFORM_TOLERANCE = 1e-6


# --------------------------------------------------------------------------------------
# prepare: the file's samples into the [task] table
# --------------------------------------------------------------------------------------
_RECORDINGS: dict[tuple[Any, ...], tuple[FloatArray, FloatArray]] = {}
"""`_samples_from_log`'s results by file (path, size, modification time) and channel."""
_RECORDINGS_KEPT = 16


def _recorded_samples(path: Path, channel: str) -> tuple[FloatArray, FloatArray]:
    """`_samples_from_log`, read once per file version and channel in a process: a
    study's variants, a GUI's reloads and a notebook's re-runs tracking one recording
    load it once (~1 ms each time otherwise). A file rewritten since (another size or
    modification time) is read again. The arrays are read-only."""
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, channel)
    if key not in _RECORDINGS:
        times, values = _samples_from_log(path, channel)
        times.flags.writeable = values.flags.writeable = False
        if len(_RECORDINGS) >= _RECORDINGS_KEPT:
            del _RECORDINGS[next(iter(_RECORDINGS))]
        _RECORDINGS[key] = (times, values)
    return _RECORDINGS[key]


def _samples_from_log(path: Path, channel: str) -> tuple[FloatArray, FloatArray]:
    """The ``time`` channel and the ``channel`` samples of the log at ``path``."""
    try:
        log = load_reference_log(path)
    except FileNotFoundError:
        raise ConfigError([Problem(("task", "file"), f"file not found: {path}")]) from None
    times = np.asarray(log.time, dtype=float)
    if channel in log.channels:
        return times, np.asarray(log[channel], dtype=float)
    if channel == TIP_CHANNEL and JOINT_CHANNEL in log.channels and log.geometry is not None:
        try:
            model = log.skeleton().model
            return times, np.asarray(tip_position(model, log[JOINT_CHANNEL]), dtype=float)
        except ValueError as exc:
            raise ConfigError([Problem(("task", "file"), f"{path}: {exc}")]) from None
    raise ConfigError(
        [
            Problem(
                ("task", "file"),
                f"{path} has no {channel!r} channel to track (channels: {', '.join(log.channels)})",
            )
        ]
    )


def prepare_recorded(table: dict[str, Any], base_dir: Path | None, channel: str) -> dict[str, Any]:
    """Replace ``file`` by an inline ``reference`` table holding ``time`` and ``channel`` samples.

    A table that already has ``reference`` (a re-run, an exported config, a hand-written
    reference) is returned unchanged.
    """
    if "reference" in table:
        if "file" in table:
            raise ConfigError(
                [Problem(("task", "file"), "and [task].reference are both given; keep one of them")]
            )
        return table
    if "file" not in table:
        raise ConfigError(
            [Problem(("task", "file"), "is required: the .sklog.npz run log whose path to follow")]
        )
    given = table["file"]
    if not isinstance(given, str) or not given:
        raise ConfigError([Problem(("task", "file"), f"must be a file path, got {given!r}")])
    path = Path(given).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        where = f" (relative paths start in the scenario's folder {base_dir})" if base_dir else ""
        raise ConfigError([Problem(("task", "file"), f"file not found: {path}{where}")])
    log_time, values = _recorded_samples(path, channel)
    prepared = {key: value for key, value in table.items() if key != "file"}
    prepared["reference"] = {"source": given, "time": log_time.tolist(), channel: values.tolist()}
    return prepared


# --------------------------------------------------------------------------------------
# The validated reference
# --------------------------------------------------------------------------------------
_SMOOTHED: dict[tuple[Any, ...], tuple[FloatArray, FloatArray]] = {}
_SMOOTHED_KEPT = 8


@attrs.frozen(eq=False)
class RecordedReference:
    """The validated keys of a tracking task: samples, filter, interpolator, start, IK method.

    ``times`` (K,) start at 0 s; ``values`` (K, d) are the recorded samples as given.
    """

    channel: str
    times: FloatArray
    values: FloatArray
    filter: FilterSettings
    interpolator: InterpolatorSettings
    start: str
    ik_method: str
    source: str | None

    @property
    def duration(self) -> float:
        """Length of the recording (s)."""
        return float(self.times[-1])

    @property
    def key_path(self) -> KeyPath:
        """Where problems with the samples are reported (``[task].file`` when they came from one)."""
        return ("task", "file") if self.source is not None else ("task", "reference")

    @property
    def sample_rate(self) -> float:
        """Mean sample rate (Hz) of the recording."""
        return (len(self.times) - 1) / self.duration

    def smoothed(self) -> tuple[FloatArray, FloatArray]:
        """Node times (K,) and filtered samples (K, d), uniformly resampled first if needed
        (read-only arrays)."""
        # Filtering is most of loading a tracking scenario, and one load asks for it
        # three times (the reference, the start pose, the metrics), each through a fresh
        # RecordedReference: the last few results are kept, by content.
        key = (self.filter, self.times.tobytes(), self.values.tobytes(), self.values.shape)
        cached = _SMOOTHED.get(key)
        if cached is None:
            times, values = (np.array(a, dtype=np.float64) for a in self._smooth())  # own copies
            cached = (times, values)
            for array in cached:
                array.flags.writeable = False
            if len(_SMOOTHED) >= _SMOOTHED_KEPT:
                del _SMOOTHED[next(iter(_SMOOTHED))]
            _SMOOTHED[key] = cached
        return cached

    def _smooth(self) -> tuple[FloatArray, FloatArray]:
        times, values = self.times, self.values
        uniform = np.linspace(0.0, times[-1], len(times))
        if self.filter.kind != "none" and np.max(np.abs(times - uniform)) > _UNIFORM_TOLERANCE * (
            times[-1] / (len(times) - 1)
        ):
            values = np.stack([np.interp(uniform, times, col) for col in values.T], axis=-1)
            times = uniform
        return times, apply_filter(self.filter, values, self.sample_rate)

    def resample(self, query: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Value, rate and acceleration (each (Q, d)) at ``query`` times (s)."""
        times, values = self.smoothed()
        return interpolate(self.interpolator, times, values, query)

    def check_joints(self, skeleton: Skeleton) -> None:
        """`ConfigError` unless joint samples have one column per joint of ``skeleton``."""
        recorded, n = self.values.shape[1], skeleton.num_joints
        if self.channel == JOINT_CHANNEL and recorded != n:
            origin = f" ({self.source})" if self.source else ""
            raise ConfigError(
                [
                    Problem(
                        self.key_path,
                        f"records {recorded} joint angles per sample{origin}, but the arm has "
                        f"{n} joints; joint_trajectory_tracking needs a recording of the same arm",
                    )
                ]
            )


_NUMBER_TYPES = frozenset((float, int))


def _numbers(value: Any) -> FloatArray | None:
    """A list of finite numbers, or of equally long lists of them, as an array; None for
    anything else (the key-by-key check then says what is wrong).

    The fast path of a recording's thousands of samples: a loaded scenario checks its
    reference several times (validation, the reference, the start pose, the metrics).
    """
    if not isinstance(value, list) or not value:
        return None
    items: Any = value
    if type(value[0]) is list:
        if not {list} >= set(map(type, value)) or len(set(map(len, value))) != 1:
            return None
        items = itertools.chain.from_iterable(value)
    # bool is an int subclass and numpy would take numeric strings: exact types only
    # (checked by C loops: map(type, …) into a set, no Python per number).
    if not _NUMBER_TYPES.issuperset(map(type, items)):
        return None
    array = np.array(value, dtype=np.float64)
    return array if np.all(np.isfinite(array)) else None


def _samples(reference: Any, channel: str) -> tuple[FloatArray, FloatArray, str | None]:
    path: KeyPath = ("task", "reference")
    if not isinstance(reference, dict):
        raise ConfigError(
            [Problem(path, f"must be a table with time and {channel}, got {reference!r}")]
        )
    unknown = sorted(set(reference) - {"time", channel, "source"})
    problems = [
        Problem((*path, key), f"is not a reference key (keys: time, {channel}, source)")
        for key in unknown
    ]
    for key in ("time", channel):
        if key not in reference:
            problems.append(Problem((*path, key), "is required"))
    if problems:
        raise ConfigError(problems)
    source = reference.get("source")
    if source is not None and not isinstance(source, str):
        raise ConfigError([Problem((*path, "source"), f"must be a string, got {source!r}")])
    times = _numbers(reference["time"])
    if times is None or times.ndim != 1:
        times = np.array(structure(reference["time"], FiniteList, path=(*path, "time")))
    rows = reference[channel]
    if not isinstance(rows, list) or not rows:
        raise ConfigError([Problem((*path, channel), "must be a non-empty list of samples")])
    values = _numbers(rows)
    try:
        if values is None or values.ndim != 2:
            values = np.array(
                [structure(row, FiniteList, path=(*path, channel, i)) for i, row in enumerate(rows)]
            )
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(
            [Problem((*path, channel), "rows must all have the same length")]
        ) from None
    if values.ndim != 2 or values.shape[1] < 1:
        raise ConfigError(
            [Problem((*path, channel), "must be a list of samples, each a list of numbers")]
        )
    if channel == TIP_CHANNEL and values.shape[1] != 2:
        raise ConfigError(
            [
                Problem(
                    (*path, channel),
                    f"samples must be [x, y] points, got {values.shape[1]} numbers each",
                )
            ]
        )
    if len(times) != len(values):
        raise ConfigError(
            [Problem((*path, "time"), f"has {len(times)} samples but {channel} has {len(values)}")]
        )
    if len(times) < 2:
        raise ConfigError([Problem((*path, "time"), "needs at least 2 samples")])
    if not np.all(np.diff(times) > 0):
        raise ConfigError([Problem((*path, "time"), "must increase strictly")])
    return times - times[0], values, source


def recorded_reference(task: Task, channel: str) -> RecordedReference:
    """Validate the keys of a tracking ``task`` whose samples are of ``channel`` (tip or q)."""
    params = dict(task.params)
    problems = [
        Problem(
            ("task", key), f"is not a key of {task.type} (keys: file, {', '.join(TASK_KEYS[1:])})"
        )
        for key in params
        if key not in TASK_KEYS
    ]
    if "reference" not in params:
        problems.append(
            Problem(("task", "file"), "is required: the .sklog.npz run log whose path to follow")
        )
    start = params.get("start", "initial")
    ik_method = params.get("ik_method", "lm_sugihara")
    problems += check_start(start) + check_ik_method(ik_method)
    interpolator = InterpolatorSettings()
    try:
        interpolator = parse_interpolator(params.get("interpolator"))
    except ConfigError as exc:
        problems += exc.problems
    if problems:
        raise ConfigError(problems)
    times, values, source = _samples(params["reference"], channel)
    settings = parse_filter(
        params.get("filter"), sample_rate=(len(times) - 1) / times[-1], samples=len(times)
    )
    return RecordedReference(
        channel, times, values, settings, interpolator, start, ik_method, source
    )


def validate_recorded(task: Task, channel: str) -> Task:
    """Check the keys; ``duration`` defaults to the recording's length."""
    reference = recorded_reference(task, channel)
    return attrs.evolve(task, duration=reference.duration)


# --------------------------------------------------------------------------------------
# trajectory_tracking: the tip path, through IK
# --------------------------------------------------------------------------------------
def build_tip_tracking_reference(
    task: Task, skeleton: Skeleton, dt: float
) -> SampledJointReference:
    """Joint reference following the recorded (filtered, resampled) tip path on the grid k·dt."""
    reference = recorded_reference(task, TIP_CHANNEL)
    times = reference_grid(task.duration, dt)
    p, dp, ddp = reference.resample(times)
    return joint_reference_from_tip_path(
        skeleton, times, p, dp, ddp, ik_method=reference.ik_method, key_path=reference.key_path
    )


def tip_tracking_initial_pose(task: Task, skeleton: Skeleton) -> FloatArray | None:
    """With ``start = "on_path"``, the pose (rad) that puts the tip on the reference's first point."""
    reference = recorded_reference(task, TIP_CHANNEL)
    if reference.start != "on_path":
        return None
    p, _, _ = reference.resample(np.zeros(1))
    return pose_at_tip(
        skeleton, p[0], ik_method=reference.ik_method, what="the reference's first point"
    )


def tip_tracking_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    """The (filtered) recorded tip path."""
    _, points = recorded_reference(task, TIP_CHANNEL).smoothed()
    return Overlay(paths=[PathMarker(points, color="gray", style="dashed", label="reference")])


# --------------------------------------------------------------------------------------
# joint_trajectory_tracking: the recorded joint angles
# --------------------------------------------------------------------------------------
def build_joint_tracking_reference(
    task: Task, skeleton: Skeleton, dt: float
) -> SampledJointReference:
    """Joint reference from the recorded (filtered, resampled) q on the grid k·dt."""
    reference = recorded_reference(task, JOINT_CHANNEL)
    reference.check_joints(skeleton)
    times = reference_grid(task.duration, dt)
    q, dq, ddq = reference.resample(times)
    return SampledJointReference(times=times, value=q, rate=dq, accel=ddq)


def joint_tracking_initial_pose(task: Task, skeleton: Skeleton) -> FloatArray | None:
    """With ``start = "on_path"``, the first (filtered) recorded q; checks the joint count always."""
    reference = recorded_reference(task, JOINT_CHANNEL)
    reference.check_joints(skeleton)
    if reference.start != "on_path":
        return None
    q, _, _ = reference.resample(np.zeros(1))
    return np.asarray(q[0], dtype=float)


def joint_tracking_overlay(task: Task, skeleton: Skeleton) -> Overlay:
    """The tip path the recorded q gives on this arm (nothing when the joint count differs)."""
    reference = recorded_reference(task, JOINT_CHANNEL)
    _, q = reference.smoothed()
    if q.shape[1] != skeleton.num_joints:
        return Overlay()
    points = tip_position(skeleton.model, q)
    return Overlay(paths=[PathMarker(points, color="gray", style="dashed", label="reference")])


def preparer(channel: str) -> Callable[[dict[str, Any], Path | None], dict[str, Any]]:
    """The ``prepare`` hook of the task type tracking ``channel``."""
    return lambda table, base_dir: prepare_recorded(table, base_dir, channel)


def validator(channel: str) -> Callable[[Task], Task]:
    """The ``validate`` hook of the task type tracking ``channel``."""
    return lambda task: validate_recorded(task, channel)
