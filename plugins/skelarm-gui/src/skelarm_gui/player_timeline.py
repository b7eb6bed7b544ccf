"""What a run log shows at a given time — the model behind the log player and the
video export, without widgets.

`LogPlayback` wraps a `skelarm.StateLog` (``time``, ``q`` and the embedded geometry
are required; ``tip``, ``f_ext`` and any other channel are optional) and answers:

* `LogPlayback.frame_at` — the recorded frame shown at time t: the last frame whose
  time is ≤ t (clamped to the log);
* `LogPlayback.pose_at` — the joint angles at t, linear between the two recorded
  frames around t, so exact at every recorded time (the player's scrubbing, a video
  frame falling on a sample) and smooth between samples (a 100 Hz teach recording
  played slowly);
* `LogPlayback.scene_at` — the `Scene` to draw: the arm at that pose, the task
  overlay, the external tip force ``f_ext`` of the frame shown (red arrow), a trail of
  the last `trail_seconds` of tip path and a HUD.

The overlay comes from the embedded config: `skelarm.scenario.task_from_log` and the
task type's ``overlay`` callable from the registry. A log whose task type is not
installed (or has no task, like a teach recording) plays without one;
`overlay_note` then says why, for the status bar.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from skelarm import (
    LogFormatError,
    Registry,
    Skeleton,
    StateLog,
    tip_position,
)
from skelarm.overlays import log_overlay, switched_overlays
from skelarm.specs import Overlay
from skelarm_gui.scene import Scene, ViewBox
from skelarm_gui.session import fixed

__all__ = ["SPEEDS", "LogPlayback", "log_overlay"]

FloatArray = NDArray[np.float64]

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0)
"""The playback speeds offered by the player (multiples of real time)."""

# A time this close above a frame's time still shows that frame (float round-off
# in k·dt must not show the previous frame).
_TIME_TOLERANCE = 1e-9
_MAX_TRAIL_POINTS = 240
# The longest force arrow, as a fraction of the arm's reach.
_ARROW_FRACTION = 0.3


class LogPlayback:
    """A run log prepared for playback (see the module docstring).

    Args:
        log: the log; needs ``time``, ``q`` and the embedded geometry.
        registry: where task types are looked up (default: the installed plugins).
        trail_seconds: length of the tip trail drawn behind the tip (s); 0 for none.

    Raises:
        LogFormatError: the log lacks ``time``/``q``/geometry, is empty, or its ``q``
            does not match the geometry.
    """

    def __init__(
        self, log: StateLog, *, registry: Registry | None = None, trail_seconds: float = 1.5
    ) -> None:
        missing = [name for name in ("time", "q") if name not in log]
        if missing:
            raise LogFormatError(f"the log has no {' or '.join(missing)} channel to play")
        if len(log) == 0:
            raise LogFormatError("the log has no frames to play")
        if log.geometry is None:
            raise LogFormatError("the log has no embedded robot geometry to draw the arm")
        try:
            self._skeleton = log.skeleton(0)
        except ValueError as exc:
            raise LogFormatError(f"cannot pose the logged arm: {exc}") from None
        self.log = log
        self.times: FloatArray = np.asarray(log.time, dtype=np.float64)
        if np.any(np.diff(self.times) < 0):
            raise LogFormatError("the log's time channel goes backwards")
        self.q: FloatArray = np.asarray(log["q"], dtype=np.float64)
        self.model = self._skeleton.model
        self.tips: FloatArray = (
            np.asarray(log["tip"], dtype=np.float64)
            if "tip" in log
            else np.asarray(tip_position(self.model, self.q))
        )
        self.forces: FloatArray | None = (
            np.asarray(log["f_ext"], dtype=np.float64) if "f_ext" in log else None
        )
        self.trail_seconds = float(trail_seconds)
        self.task, self.overlay, self.overlay_note = log_overlay(
            log, self._skeleton, registry=registry
        )
        # After a target switch (keys 1..9 in the simulator) the overlay shows the target
        # then active, not the one the run started with.
        self._switches = [
            (float(self.times[frame]), overlay)
            for frame, overlay in switched_overlays(log, self.task, registry)
        ]
        peak = 0.0 if self.forces is None else float(np.max(np.hypot(*self.forces.T)))
        # Scale arrows to the run's largest push, so small and large forces both read.
        self.force_scale = _ARROW_FRACTION * self.model.reach / peak if peak > 1e-9 else 0.01
        self.view = ViewBox.fit(self.model, self.overlay, extra_points=self.tips)

    # -- time ----------------------------------------------------------------------
    def __len__(self) -> int:
        """Number of recorded frames."""
        return len(self.times)

    @property
    def start(self) -> float:
        """Time of the first frame (s)."""
        return float(self.times[0])

    @property
    def end(self) -> float:
        """Time of the last frame (s)."""
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        """Recorded time span, last frame time − first (s)."""
        return self.end - self.start

    def frame_at(self, t: float) -> int:
        """Index of the frame shown at time ``t`` (s): the last one recorded at or before t."""
        i = int(np.searchsorted(self.times, float(t) + _TIME_TOLERANCE, side="right")) - 1
        return min(max(i, 0), len(self.times) - 1)

    def clamp(self, t: float) -> float:
        """``t`` limited to the recorded span."""
        return min(max(float(t), self.start), self.end)

    def pose_at(self, t: float) -> FloatArray:
        """Joint angles (rad) at ``t``: linear between the recorded frames around it."""
        i = self.frame_at(t)
        if i + 1 >= len(self.times):
            return self.q[i].copy()
        span = self.times[i + 1] - self.times[i]
        w = 0.0 if span <= 0 else min(max((float(t) - self.times[i]) / span, 0.0), 1.0)
        if w == 0.0:
            return self.q[i].copy()
        return (1.0 - w) * self.q[i] + w * self.q[i + 1]

    # -- drawing -------------------------------------------------------------------
    def overlay_at(self, t: float) -> Overlay:
        """The task overlay at ``t``: the log's, or that of the last target switch at
        or before ``t``."""
        shown = self.overlay
        for start, overlay in self._switches:
            if start <= float(t) + _TIME_TOLERANCE:
                shown = overlay
        return shown

    def skeleton_at(self, t: float) -> Skeleton:
        """The arm posed at time ``t`` (velocity of the frame shown)."""
        dq = self.log["dq"][self.frame_at(t)] if "dq" in self.log else np.zeros(self.q.shape[1])
        self._skeleton.set_state(self.pose_at(t), np.asarray(dq, dtype=np.float64))
        return self._skeleton

    def force_at(self, t: float) -> FloatArray | None:
        """The external tip force (N) of the frame shown at ``t``, None without ``f_ext``."""
        return None if self.forces is None else self.forces[self.frame_at(t)].copy()

    def trail_at(self, t: float, tip: FloatArray) -> FloatArray | None:
        """Recorded tip points of the last `trail_seconds` before ``t``, ending at ``tip``."""
        if self.trail_seconds <= 0:
            return None
        i = self.frame_at(t)
        first = int(np.searchsorted(self.times, float(t) - self.trail_seconds, side="left"))
        points = self.tips[first : i + 1]
        stride = max(1, len(points) // _MAX_TRAIL_POINTS)
        points = np.vstack([points[::stride], tip[None, :]])
        return points if len(points) > 1 else None

    def hud_at(self, t: float, *, decimals: int = 3) -> list[str]:
        """HUD lines at ``t``: time / duration, tip position, external force magnitude."""
        tip = np.asarray(tip_position(self.model, self.pose_at(t)))
        lines = [
            f"t = {t:.{decimals}f} s / {self.end:.{decimals}f} s",
            f"tip ({fixed(tip[0], sign=True)}, {fixed(tip[1], sign=True)}) m",
        ]
        force = self.force_at(t)
        if force is not None and float(np.hypot(*force)) > 1e-9:
            lines.append(f"|f_ext| = {float(np.hypot(*force)):.1f} N")
        return lines

    def scene_at(
        self,
        t: float,
        *,
        show_com: bool = False,
        show_force: bool = True,
        show_trail: bool = True,
        hud: Sequence[str] | None = None,
    ) -> Scene:
        """The picture at time ``t`` (clamped to the log); ``hud`` replaces `hud_at`'s lines."""
        t = self.clamp(t)
        skeleton = self.skeleton_at(t)
        tip = np.asarray(skeleton.tip, dtype=np.float64)
        force = self.force_at(t) if show_force else None
        return Scene.from_skeleton(
            skeleton,
            overlay=self.overlay_at(t),
            show_com=show_com,
            tip_force=force,
            force_scale=self.force_scale,
            trail=self.trail_at(t, tip) if show_trail else None,
            hud=list(self.hud_at(t) if hud is None else hud),
        )

    # -- plots ---------------------------------------------------------------------
    def plottable_channels(self) -> list[str]:
        """Channels that can be plotted against time (every channel but ``time``)."""
        return [name for name in self.log.channels if name != "time"]

    def default_plot_channels(self, count: int = 3) -> list[str]:
        """The channels the player plots at start: q, tau, then the tracking error, the
        external force or another controller channel, then dq and tip."""
        available = self.plottable_channels()
        loop_channels = ("q", "dq", "tau", "tip", "f_ext")
        controller = [name for name in available if name not in loop_channels]
        order = ["q", "tau", "error", "f_ext", *controller, "dq", "tip"]
        chosen: list[str] = []
        for name in order:
            if name in available and name not in chosen:
                chosen.append(name)
        # A channel that never changes (the zero torque of a teach recording) says
        # little: plot it only when nothing else is left.
        varying = [name for name in chosen if np.ptp(np.asarray(self.log[name])) > 0]
        return (varying + [name for name in chosen if name not in varying])[:count]
