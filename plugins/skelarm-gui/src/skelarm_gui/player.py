"""The log player: replay a ``.sklog.npz`` run log, or export it as a video headless.

::

    skelarm-gui play run.sklog.npz [--speed 0.5] [--show-com]
    skelarm-gui play run.sklog.npz --export out.mp4 [--fps 30] [--speed 1] [--size 800x640]
    uv run python tools/player.py run.sklog.npz ...          # the same

The window: the arm at the time shown (pose from the log's ``q`` and embedded
geometry), the task overlay of the embedded scenario (when its task plugin is
installed; otherwise the status bar says so), the external tip force ``f_ext`` as a
red arrow, a tip trail, and plots of any channels with a cursor at the current time.
Toolbar: Play/Pause, step, speed (0.25×…4×), COM, force, trail, loop; a timeline
slider below scrubs frame by frame.

Keys: Space play/pause; ← / → one frame back / forward (pauses); Home / End first /
last frame; and the viewer keys of every window (`skelarm_gui.viewer`): F fit, the
wheel zooms, a right/middle drag pans, ? or F1 help, Ctrl+P screenshot, Ctrl+W/Ctrl+Q
close.

``--export`` writes an MP4 or a GIF (by the suffix) without opening a window; see
`skelarm_gui.video` for the frame count and timing.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QSplitter,
    QStatusBar,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from skelarm import ConfigError, LogFormatError, StateLog
from skelarm_gui.argtypes import parse_number
from skelarm_gui.arm_view import ArmView
from skelarm_gui.player_timeline import SPEEDS, LogPlayback
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.scene import (
    DisplayUnavailable,
    ensure_application,
    require_display,
    run_until_closed,
)
from skelarm_gui.video import (
    DEFAULT_FPS,
    DEFAULT_SIZE,
    MAX_FPS,
    MAX_SIDE,
    export_video,
    terminal_progress,
)
from skelarm_gui.viewer import ViewerWindow
from skelarm_gui.widgets import SEPARATOR, ElidedLabel

__all__ = ["ChannelPlots", "PlayerWindow", "build_parser", "main"]

TICK_MS = 16
MAX_TICK = 0.1  # s of wall time one tick may advance (a stalled window does not jump)


def _speed_text(speed: float) -> str:
    return f"{speed:g}×"


class ChannelPlots(QWidget):
    """A column of whole-log `ChannelPlot`s, each with a channel chooser, sharing a time cursor."""

    def __init__(
        self, playback: LogPlayback, channels: Sequence[str], parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.playback = playback
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        self.plots: list[ChannelPlot] = []
        self.choosers: list[QComboBox] = []
        available = playback.plottable_channels()
        for name in channels:
            chooser = QComboBox()
            chooser.addItems(available)
            chooser.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            chooser.setToolTip("Channel shown in this plot")
            plot = ChannelPlot()
            chooser.currentTextChanged.connect(lambda text, p=plot: self._show(p, text))
            layout.addWidget(chooser)
            layout.addWidget(plot, 1)
            self.plots.append(plot)
            self.choosers.append(chooser)
            chooser.setCurrentText(name)
            self._show(plot, name)
        for plot in self.plots:
            plot.align_with(self.plots)  # the cursor and one time at one x in every plot

    def _show(self, plot: ChannelPlot, name: str) -> None:
        log = self.playback.log
        if name not in log:
            return
        info = log.info(name)
        plot.clear()
        plot.set_title(info.label or name)
        plot.set_series(name, self.playback.times, log[name], info.columns, info.unit)

    def channels(self) -> list[str]:
        """The channel shown in each plot."""
        return [chooser.currentText() for chooser in self.choosers]

    def choose(self, index: int, name: str) -> None:
        """Show channel ``name`` in plot ``index``."""
        self.choosers[index].setCurrentText(name)

    def set_cursor(self, t: float) -> None:
        """Move every plot's time cursor to ``t`` (s)."""
        for plot in self.plots:
            plot.set_cursor(t)


class PlayerWindow(ViewerWindow):
    """The log player window (see the module docstring).

    Args:
        source: the log, or a prepared `LogPlayback`.
        speed: playback speed (simulated seconds per wall second).
        show_com: start with the centres of mass shown.
        autoplay: start playing at once (tests pass False and call `advance`).
        name: shown in the title and status bar (default: the log's file name).
    """

    def __init__(
        self,
        source: StateLog | LogPlayback,
        *,
        speed: float = 1.0,
        show_com: bool = False,
        autoplay: bool = True,
        name: str = "run log",
    ) -> None:
        super().__init__()
        self.playback = source if isinstance(source, LogPlayback) else LogPlayback(source)
        pb = self.playback
        self.name = name
        self.time = pb.start
        self.speed = float(speed)
        self.playing = False
        self.show_com = bool(show_com)
        self.show_force = pb.forces is not None
        self.show_trail = True
        self.loop = False
        self._last_wall: float | None = None
        self.setWindowTitle(f"skelarm player — {name}")

        self.view = ArmView()
        self.view.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.view.set_view_box(pb.view)
        self.plots = ChannelPlots(pb, pb.default_plot_channels())

        self.toolbar = QToolBar("playback")
        self.toolbar.setMovable(False)
        self.addToolBar(self.toolbar)
        self.play_button = self._button("Play", self.toggle_play, "Play / pause (Space)")
        self.play_button.setMinimumWidth(64)
        for text, slot, tip in (
            ("|◀", self.first_frame, "First frame (Home)"),
            ("◀", lambda: self.step(-1), "One frame back (←)"),
            ("▶", lambda: self.step(1), "One frame forward (→)"),
            ("▶|", self.last_frame, "Last frame (End)"),
        ):
            self._button(text, slot, tip).setMaximumWidth(40)
        self.toolbar.addSeparator()
        self.speed_box = QComboBox()
        self.speed_box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.speed_box.setToolTip("Playback speed (simulated time per wall time)")
        for value in sorted({*SPEEDS, self.speed}):
            self.speed_box.addItem(_speed_text(value), value)
        self.speed_box.setCurrentIndex(self.speed_box.findData(self.speed))
        self.speed_box.currentIndexChanged.connect(
            lambda i: self.set_speed(float(self.speed_box.itemData(i)))
        )
        holder = QWidget()
        row = QHBoxLayout(holder)
        row.setContentsMargins(6, 0, 6, 0)
        row.addWidget(QLabel("speed"))
        row.addWidget(self.speed_box)
        self.toolbar.addWidget(holder)
        self.toolbar.addSeparator()
        self.com_box = self._check("COM", self.show_com, "Show the link centres of mass")
        self.com_box.toggled.connect(self.set_show_com)
        self.force_box = self._check(
            "force",
            self.show_force,
            "Draw the external tip force (f_ext)"
            if pb.forces is not None
            else "This log has no f_ext channel",
        )
        self.force_box.setEnabled(pb.forces is not None)
        self.force_box.toggled.connect(self._set_show_force)
        self.trail_box = self._check("trail", True, "Draw the last 1.5 s of the tip path")
        self.trail_box.toggled.connect(self._set_show_trail)
        self.loop_box = self._check("loop", False, "Start over at the end")
        self.loop_box.toggled.connect(self._set_loop)

        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setRange(0, len(pb) - 1)
        self.slider.setPageStep(max(1, len(pb) // 20))
        self.slider.setFocusPolicy(Qt.FocusPolicy.NoFocus)  # the arrow keys belong to the view
        self.slider.setToolTip("Timeline: drag to scrub")
        self.slider.valueChanged.connect(self._slider_moved)
        self.time_label = QLabel()
        # As wide as its widest text (every digit an 8, the widest) from the start: one
        # that grew with the text ("t = 10.770 / 10.770 s   frame 5386 / 5386") moved
        # the slider's end as the time went on.
        metrics = self.time_label.fontMetrics()
        widest = max(
            metrics.horizontalAdvance(re.sub(r"\d", "8", _time_text(t, pb, frame)))
            for t, frame in ((pb.start, 0), (pb.end, len(pb) - 1))
        )
        self.time_label.setMinimumWidth(max(230, widest + 8))
        self.time_label.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)

        splitter = QSplitter(Qt.Orientation.Horizontal)
        splitter.addWidget(self.view)
        splitter.addWidget(self.plots)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 2)
        timeline = QWidget()
        line = QHBoxLayout(timeline)
        line.setContentsMargins(8, 2, 8, 4)
        line.addWidget(self.slider, 1)
        line.addWidget(self.time_label)
        central = QWidget()
        column = QVBoxLayout(central)
        column.setContentsMargins(0, 0, 0, 0)
        column.setSpacing(0)
        column.addWidget(splitter, 1)
        column.addWidget(timeline)
        self.setCentralWidget(central)

        self.message = ""  # the last notice (a screenshot saved), after the log's summary
        self.status_label = ElidedLabel()  # a long file name cannot widen the window
        self.status_label.setText(self._status_text())
        bar = QStatusBar()
        bar.addWidget(self.status_label, 1)
        self.setStatusBar(bar)

        self.timer = QTimer(self)
        self.timer.setInterval(TICK_MS)
        self.timer.timeout.connect(self._tick)
        self.key(Qt.Key.Key_Space, self.toggle_play)
        self.key(Qt.Key.Key_Left, lambda: self.step(-1))
        self.key(Qt.Key.Key_Right, lambda: self.step(1))
        self.key(Qt.Key.Key_Home, self.first_frame)
        self.key(Qt.Key.Key_End, self.last_frame)
        self.install_viewer_keys()
        self.resize(1200, 700)
        self.refresh()
        if autoplay:
            self.play()

    # -- widget helpers ------------------------------------------------------------
    def _button(self, text: str, slot: object, tip: str) -> QPushButton:
        button = QPushButton(text)
        button.setToolTip(tip)
        button.setFocusPolicy(Qt.FocusPolicy.NoFocus)  # Space must not click a focused button
        button.clicked.connect(slot)
        self.toolbar.addWidget(button)
        return button

    def _check(self, text: str, on: bool, tip: str) -> QCheckBox:
        box = QCheckBox(text)
        box.setChecked(on)
        box.setToolTip(tip)
        box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.toolbar.addWidget(box)
        return box

    def _status_text(self) -> str:
        pb = self.playback
        parts = [self.name, f"{len(pb)} frames", f"{pb.duration:.3f} s"]
        run = pb.log.extra.get("run", {})
        if pb.task is not None:
            parts.append(f"task {pb.task.type}")
        if isinstance(run, dict) and run.get("controller_type"):
            parts.append(f"controller {run['controller_type']}")
        if pb.overlay_note:
            parts.append(pb.overlay_note)
        elif pb.task is None:
            parts.append("no task in this log (no overlay)")
        if self.message:
            parts.append(self.message)
        return SEPARATOR.join(parts)

    def window_help(self) -> list[str]:
        """The player's keys."""
        return [
            "Space\tplay / pause",
            "← / →\tone frame back / forward (pauses)",
            "Home / End\tfirst / last frame",
            "timeline\tdrag to scrub",
        ]

    def notify(self, text: str) -> None:
        """Show ``text`` after the log's summary in the status bar."""
        self.message = text
        self.status_label.setText(self._status_text())

    # -- playback ------------------------------------------------------------------
    @property
    def frame(self) -> int:
        """The recorded frame shown now."""
        return self.playback.frame_at(self.time)

    def play(self) -> None:
        """Start playing (from the start again when at the end)."""
        if self.time >= self.playback.end:
            self.time = self.playback.start
        self.playing = True
        self._last_wall = None
        self.play_button.setText("Pause")
        self.timer.start()
        self.refresh()

    def pause(self) -> None:
        """Stop playing; the frame stays."""
        self.playing = False
        self.play_button.setText("Play")
        self.timer.stop()
        self.refresh()

    def toggle_play(self) -> None:
        """Play or pause."""
        if self.playing:
            self.pause()
        else:
            self.play()

    def seek_frame(self, frame: int) -> None:
        """Show recorded frame ``frame`` (clamped to the log) exactly."""
        i = min(max(int(frame), 0), len(self.playback) - 1)
        self.time = float(self.playback.times[i])
        self.refresh()

    def seek_time(self, t: float) -> None:
        """Show time ``t`` (s, clamped to the log)."""
        self.time = self.playback.clamp(t)
        self.refresh()

    def step(self, frames: int) -> None:
        """Pause and move ``frames`` recorded frames forward (negative: back)."""
        if self.playing:
            self.pause()
        self.seek_frame(self.frame + int(frames))

    def first_frame(self) -> None:
        """Pause on the first frame."""
        self.step(-len(self.playback))

    def last_frame(self) -> None:
        """Pause on the last frame."""
        self.step(len(self.playback))

    def advance(self, wall_seconds: float) -> None:
        """Play on for ``wall_seconds`` of wall time (× speed); at the end stop or loop."""
        if not self.playing:
            return
        pb = self.playback
        t = self.time + max(float(wall_seconds), 0.0) * self.speed
        if t > pb.end:
            if self.loop and pb.duration > 0:
                t = pb.start + (t - pb.end) % pb.duration
            else:
                self.time = pb.end
                self.pause()
                return
        self.time = t
        self.refresh()

    def _tick(self) -> None:
        now = time.perf_counter()
        elapsed = 0.0 if self._last_wall is None else min(now - self._last_wall, MAX_TICK)
        self._last_wall = now
        self.advance(elapsed)

    def set_speed(self, speed: float) -> None:
        """Playback speed (simulated seconds per wall second, > 0)."""
        self.speed = float(speed)
        index = self.speed_box.findData(self.speed)
        if index >= 0 and index != self.speed_box.currentIndex():
            self.speed_box.setCurrentIndex(index)
        self.refresh()

    def set_show_com(self, on: bool) -> None:
        """Show or hide the link centres of mass."""
        self.show_com = bool(on)
        if self.com_box.isChecked() != self.show_com:
            self.com_box.setChecked(self.show_com)
        self.refresh()

    def _set_show_force(self, on: bool) -> None:
        self.show_force = bool(on)
        self.refresh()

    def _set_show_trail(self, on: bool) -> None:
        self.show_trail = bool(on)
        self.refresh()

    def _set_loop(self, on: bool) -> None:
        self.loop = bool(on)

    def _slider_moved(self, value: int) -> None:
        if value != self.frame:  # a user scrub (programmatic moves are blocked below)
            self.seek_frame(value)

    # -- drawing -------------------------------------------------------------------
    def refresh(self) -> None:
        """Redraw the arm, the plot cursors, the slider and the time readout."""
        pb, t = self.playback, self.time
        hud = pb.hud_at(t)
        if not self.playing:
            hud.append("paused")
        elif self.speed != 1.0:
            hud.append(f"playing {_speed_text(self.speed)}")
        self.view.set_scene(
            pb.scene_at(
                t,
                show_com=self.show_com,
                show_force=self.show_force,
                show_trail=self.show_trail,
                hud=hud,
            )
        )
        self.plots.set_cursor(t)
        frame = self.frame
        self.slider.blockSignals(True)
        self.slider.setValue(frame)
        self.slider.blockSignals(False)
        self.time_label.setText(_time_text(t, pb, frame))

    def showEvent(self, event: object) -> None:  # Qt API name
        """Focus the arm view so the keys reach the shortcuts."""
        super().showEvent(event)  # type: ignore[arg-type]
        self.view.setFocus()

    def closeEvent(self, event: object) -> None:  # Qt API name
        """Stop the timer with the window."""
        self.timer.stop()
        super().closeEvent(event)  # type: ignore[arg-type]


# -- command line ----------------------------------------------------------------------
def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--size needs WIDTHxHEIGHT, e.g. 800x640; got {text!r}"
        ) from None
    if not (16 <= width <= MAX_SIDE and 16 <= height <= MAX_SIDE):
        raise argparse.ArgumentTypeError(
            f"--size must be 16..{MAX_SIDE} pixels a side, got {text!r}"
        )
    return width, height


def _fps(text: str) -> float:
    value = parse_number(text)
    if value > MAX_FPS:
        raise argparse.ArgumentTypeError(f"--fps must be at most {MAX_FPS:g}, got {text}")
    return value


def build_parser(prog: str = "skelarm-gui play") -> argparse.ArgumentParser:
    """The player's flags: LOG, ``--speed``, ``--show-com``, ``--export``, ``--fps``, ``--size``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Replay a skelarm run log (.sklog.npz), or export it as a video with --export.",
        epilog="examples:\n"
        f"  {prog} reach.sklog.npz                      # the player window\n"
        f"  {prog} reach.sklog.npz --speed 0.5 --show-com\n"
        f"  {prog} reach.sklog.npz --export reach.gif --fps 15 --size 480x384   # no window\n"
        "\n"
        "exit codes: 0 ok (the window closed, or the video written), 2 bad usage or bad\n"
        "  input (an unreadable log, a bad --export name or folder, a failed export, no\n"
        "  display), 130 interrupted (Ctrl-C).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", help="run log (.sklog.npz)")
    parser.add_argument(
        "--speed", type=parse_number, default=1.0, help="playback speed vs real time (default 1)"
    )
    parser.add_argument("--show-com", action="store_true", help="draw the link centres of mass")
    parser.add_argument(
        "--export",
        metavar="OUT",
        help="write OUT.mp4 or OUT.gif headless (no window) and exit",
    )
    parser.add_argument(
        "--fps",
        type=_fps,
        default=DEFAULT_FPS,
        help=f"video frames per second for --export (default {DEFAULT_FPS:g})",
    )
    parser.add_argument(
        "--size",
        type=_size,
        default=DEFAULT_SIZE,
        metavar="WxH",
        help=f"video frame size for --export (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})",
    )
    return parser


def _no_display() -> bool:
    if sys.platform in ("win32", "darwin"):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def main(argv: Sequence[str] | None = None, *, prog: str = "skelarm-gui play") -> int:
    """Run the player command (see the module docstring); returns the exit code."""
    args = build_parser(prog).parse_args(None if argv is None else list(argv))
    path = Path(args.log)
    name = Path(prog).name
    if args.export and Path(args.export).suffix.lower() not in (".mp4", ".gif"):
        print(
            f"{name}: --export needs a .mp4 or .gif file name, got {args.export!r}", file=sys.stderr
        )
        return 2
    if args.export:
        # Check where the video goes before rendering every frame only to fail at the end.
        folder = Path(args.export).resolve().parent
        if not folder.is_dir():
            print(f"{name}: --export folder {folder} does not exist", file=sys.stderr)
            return 2
    if args.export and _no_display() and "QT_QPA_PLATFORM" not in os.environ:
        # Export draws offscreen; without a display Qt must not try to open one.
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
    try:
        log = StateLog.load(path)
        playback = LogPlayback(log)
    except (LogFormatError, ConfigError) as exc:
        text = str(exc)
        print(f"{name}: {text if str(path) in text else f'{path}: {text}'}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{name}: cannot read {path}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    if args.export:
        out = Path(args.export)
        try:
            info = export_video(
                playback,
                out,
                fps=args.fps,
                speed=args.speed,
                show_com=args.show_com,
                size=args.size,
                progress=terminal_progress(f"exporting {out.name}"),
            )
        except (OSError, ValueError) as exc:
            print(f"{name}: export failed: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {info.path} ({info.frames} frames at {info.fps:g} fps, {info.seconds:.2f} s)")
        return 0
    try:
        require_display()
    except DisplayUnavailable as exc:
        print(str(exc), file=sys.stderr)
        return 2
    app = ensure_application()
    window = PlayerWindow(playback, speed=args.speed, show_com=args.show_com, name=path.name)
    if playback.overlay_note:
        print(f"{name}: {playback.overlay_note}", file=sys.stderr)
    window.show()
    return run_until_closed(app, name)


def _time_text(t: float, playback: LogPlayback, frame: int) -> str:
    """The timeline's readout: ``t = 1.751 / 10.770 s   frame 876 / 5386``."""
    return f"t = {t:.3f} / {playback.end:.3f} s   frame {frame + 1} / {len(playback)}"
