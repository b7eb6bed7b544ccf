"""The teach recorder: record a trajectory by dragging the arm's tip with the mouse.

::

    uv run python tools/trajectory_recorder.py robot.toml [--mode ik|dynamics]
        [--output recording.sklog.npz] [--sample-rate 100] [--duration 30]
        [--friction 0.5] [--stiffness 300]

``robot.toml`` is any file with ``[skeleton]`` (and optionally ``[initial]``,
``[simulator]``); other tables are ignored. Press **Record** (or R), then drag the tip
with the left button: the clock starts at the grab. **Stop** (or S) ends the
recording, which also ends by itself after ``--duration`` seconds; **Save** (Ctrl+S)
writes it to ``--output``; **Reset** (Backspace) puts the arm back and discards it (both ask before an unsaved
recording goes). The viewer keys of every window work here too (`skelarm_gui.viewer`):
F fit, wheel zoom, right/middle-drag pan, ? or F1 help, Ctrl+P screenshot, Ctrl+W/Ctrl+Q
close.

``--mode ik`` poses the arm by inverse kinematics so the tip follows the mouse;
``--mode dynamics`` pulls the tip with a spring and lets the unactuated arm move under
forward dynamics with joint friction (``[simulator].friction`` of the file, default
0.5 N·m·s/rad). The saved log is a reference for the tracking tasks::

    [task]
    type = "trajectory_tracking"          # follows the recorded tip path
    file = "recording.sklog.npz"          # or joint_trajectory_tracking: the recorded q

The logic (sampling, IK, dynamics, the log) is `skelarm_gui.recorder_session`.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import (
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QMessageBox,
    QPushButton,
    QSizePolicy,
    QSplitter,
    QStatusBar,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from skelarm import ConfigError, Overlay, PathMarker
from skelarm_gui.argtypes import parse_number
from skelarm_gui.arm_view import ArmView
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.recorder_session import (
    DEFAULT_DURATION,
    DEFAULT_SAMPLE_RATE,
    DEFAULT_STIFFNESS,
    MODES,
    TeachRecorder,
    load_robot,
)
from skelarm_gui.scene import (
    DisplayUnavailable,
    Scene,
    ViewBox,
    ensure_application,
    require_display,
    run_until_closed,
)
from skelarm_gui.session import save_for_recovery
from skelarm_gui.viewer import ViewerWindow
from skelarm_gui.widgets import SEPARATOR, ElidedLabel, ViewerSpinBox

__all__ = ["TeachRecorderWindow", "build_parser", "main"]

TICK_MS = 16
MAX_TICK = 0.1  # s: a stalled window slows the recording's clock instead of jumping
RECORDING_COLOR = "#d9480f"

_MODE_HELP = {
    "ik": "the tip follows the mouse (inverse kinematics)",
    "dynamics": "a spring pulls the tip; the arm moves under its own dynamics",
}


class TeachRecorderWindow(ViewerWindow):
    """The teach recorder window around a `TeachRecorder`.

    Args:
        recorder: the recording logic (its arm, mode and rates).
        output: where Save writes the recording.
        autostart: run the timer at once (tests pass False and call `advance`).
        name: the robot's name for the title.
    """

    def __init__(
        self,
        recorder: TeachRecorder,
        *,
        output: str | Path = "recording.sklog.npz",
        autostart: bool = True,
        name: str = "robot",
    ) -> None:
        super().__init__()
        self.recorder = recorder
        self.output = Path(output)
        self.message = ""  # the last notice (saved, errors, the duration limit)
        self._last_wall: float | None = None
        self.setWindowTitle(f"skelarm teach recorder — {name} ({recorder.mode} mode)")

        self.view = ArmView()
        self.view.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.view.set_view_box(ViewBox.fit(recorder.skeleton.model))
        self.view.pressed.connect(self._pressed)
        self.view.dragged.connect(self._dragged)
        self.view.released.connect(self._released)

        self.toolbar = QToolBar("recording")
        self.toolbar.setMovable(False)
        self.addToolBar(self.toolbar)
        self.record_button = self._button("● Record", self.record, "Start a recording (R)")
        self.stop_button = self._button("■ Stop", self.stop, "End the recording (S)")
        self.save_button = self._button("Save", self.save, f"Write the recording to {self.output}")
        self.reset_button = self._button(
            "Reset", self.reset, "Arm back to the start, recording discarded (Backspace)"
        )
        self.stiffness_box: QDoubleSpinBox | None = None
        if recorder.mode == "dynamics":
            self.toolbar.addSeparator()
            box = ViewerSpinBox(self.view.setFocus)  # arrow clicks give the keys back
            box.setRange(1.0, 1e5)
            box.setDecimals(0)
            box.setSingleStep(50.0)
            box.setSuffix(" N/m")
            box.setValue(recorder.spring.stiffness)
            box.setToolTip("Stiffness of the drag spring")
            box.valueChanged.connect(self._set_stiffness)
            holder = QWidget()
            row = QHBoxLayout(holder)
            row.setContentsMargins(6, 0, 6, 0)
            row.addWidget(QLabel("drag spring"))
            row.addWidget(box)
            self.toolbar.addWidget(holder)
            self.stiffness_box = box
        self.toolbar.addSeparator()
        # Elided and expanding: on a narrow window it shortens instead of falling into
        # the toolbar's overflow menu, where nobody would see it.
        self.info_label = ElidedLabel(
            SEPARATOR.join(
                [
                    f"{recorder.mode} mode",
                    f"{recorder.sample_rate:g} Hz",
                    f"up to {recorder.duration:g} s → {self.output.name}",
                ]
            )
        )
        self.info_label.setContentsMargins(6, 0, 6, 0)
        self.info_label.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)
        self.toolbar.addWidget(self.info_label)

        self.tip_plot = ChannelPlot(title="recorded tip position")
        self.q_plot = ChannelPlot(title="recorded joint angles")
        side = QWidget()
        column = QVBoxLayout(side)
        column.setContentsMargins(4, 4, 4, 4)
        column.addWidget(self.tip_plot, 1)
        column.addWidget(self.q_plot, 1)
        for plot in (self.tip_plot, self.q_plot):
            plot.align_with((self.tip_plot, self.q_plot))  # one time, one x in both
        splitter = QSplitter(Qt.Orientation.Horizontal)
        splitter.addWidget(self.view)
        splitter.addWidget(side)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 2)
        self.setCentralWidget(splitter)

        self.status_label = ElidedLabel()  # a long path cannot widen the window
        bar = QStatusBar()
        bar.addWidget(self.status_label, 1)
        self.setStatusBar(bar)

        self.key(Qt.Key.Key_R, self.record)
        self.key(Qt.Key.Key_S, self.stop)
        self.key(QKeySequence.StandardKey.Save, self.save)
        self.key(Qt.Key.Key_Backspace, self.reset)
        self.install_viewer_keys()

        self.timer = QTimer(self)
        self.timer.setInterval(TICK_MS)
        self.timer.timeout.connect(self._tick)
        self.resize(1180, 680)
        self.refresh()
        if autostart:
            self.timer.start()

    def window_help(self) -> list[str]:
        """The recorder's keys and mouse actions."""
        drag = (
            "pull the tip with a spring" if self.recorder.mode == "dynamics" else "the tip follows"
        )
        return [
            "R\tarm a recording (it starts at the grab)",
            f"left-drag on the tip\t{drag}",
            "S\tstop the recording",
            "Ctrl+S\tsave it",
            "Backspace\tarm back to the start (asks before discarding)",
        ]

    def notify(self, text: str) -> None:
        """Show ``text`` as the status bar's notice."""
        self.message = text
        self.refresh()

    def _button(self, text: str, slot: object, tip: str) -> QPushButton:
        button = QPushButton(text)
        button.setToolTip(tip)
        button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        button.clicked.connect(slot)
        self.toolbar.addWidget(button)
        return button

    # -- actions -------------------------------------------------------------------
    def record(self) -> None:
        """Arm the recorder (recording starts at the next grab); an unsaved recording is
        only discarded once `confirm_discard` agrees."""
        if self.recorder.unsaved and not self.confirm_discard():
            return
        self.recorder.record()
        self.message = ""
        self.refresh()

    def confirm_discard(self) -> bool:
        """Ask what to do with the unsaved recording before it goes: Save (to the output
        path; go ahead once it is written), Discard (go ahead) or Cancel (the default:
        keep it). True: go ahead. Like the simulator's question, it offers to save: with
        Discard and Cancel only, keeping the work took Cancel, Ctrl+S and again."""
        box = QMessageBox(self)
        box.setIcon(QMessageBox.Icon.Question)
        box.setWindowTitle("Discard the recording?")
        box.setText(
            f"The last recording ({self.recorder.recorded_time:.2f} s) is not saved.\n"
            f"Save it to {self.output.name} first?"
        )
        save = box.addButton("Save", QMessageBox.ButtonRole.AcceptRole)
        save.setToolTip(f"Write it to {self.output}")
        discard = box.addButton(QMessageBox.StandardButton.Discard)
        cancel = box.addButton(QMessageBox.StandardButton.Cancel)
        box.setDefaultButton(cancel)
        box.setEscapeButton(cancel)
        box.exec()
        self.keys_back()
        clicked = box.clickedButton()
        if clicked is save:
            return self.save() is not None  # a failed save keeps it (the bar says why)
        return clicked is discard

    def stop(self) -> None:
        """End the recording."""
        self.recorder.stop()
        self.message = ""
        self.refresh()

    def save(self) -> Path | None:
        """Write the recording to the output path; returns it (None when nothing to save)."""
        if self.recorder.state == "recording":
            self.recorder.stop()
        try:
            path = self.recorder.save(self.output)
        except ValueError as exc:
            self.message = str(exc)
            self.refresh()
            return None
        except OSError as exc:
            self.message = f"save failed: {exc}"
            self.refresh()
            return None
        self.message = (
            f"saved {path} ({self.recorder.samples} samples, {self.recorder.recorded_time:.2f} s)"
        )
        self.refresh()
        return path

    def _may_discard(self) -> bool:
        """Whether the recording may go: one in progress is stopped first (it is then
        the unsaved one), and an unsaved one goes only once `confirm_discard` agrees."""
        if self.recorder.state == "recording":
            self.recorder.stop()
            self.refresh()
        return not self.recorder.unsaved or self.confirm_discard()

    def reset(self) -> None:
        """Arm back to the start; a recording (in progress or finished) not saved is
        only discarded once `confirm_discard` agrees."""
        if not self._may_discard():
            return
        self.recorder.reset()
        self.message = ""
        self.refresh()

    def _set_stiffness(self, value: float) -> None:
        self.recorder.spring.stiffness = float(value)

    # -- mouse and time ------------------------------------------------------------
    def _pressed(self, point: np.ndarray) -> None:
        self.recorder.grab(point)
        self.refresh()

    def _dragged(self, point: np.ndarray) -> None:
        self.recorder.drag(point)

    def _released(self, _point: np.ndarray) -> None:
        self.recorder.release()
        self.refresh()

    def _tick(self) -> None:
        now = time.perf_counter()
        elapsed = 0.0 if self._last_wall is None else min(now - self._last_wall, MAX_TICK)
        self._last_wall = now
        self.advance(elapsed)

    def advance(self, seconds: float) -> None:
        """Run the recorder for ``seconds`` and redraw."""
        was = self.recorder.state
        self.recorder.advance(seconds)
        if was == "recording" and self.recorder.state == "done":
            self.message = f"stopped at the {self.recorder.duration:g} s limit"
        self.refresh()

    # -- drawing -------------------------------------------------------------------
    def _hud(self) -> list[str]:
        rec = self.recorder
        state = {
            "idle": "idle — press Record",
            "armed": "armed — drag the tip",
            "recording": f"● REC {rec.recorded_time:6.2f} s / {rec.duration:g} s",
            "done": f"recorded {rec.recorded_time:.2f} s ({rec.samples} samples)",
        }[rec.state]
        tip = rec.skeleton.tip
        return [state, f"tip ({tip[0]:+.3f}, {tip[1]:+.3f}) m", f"mode {rec.mode}"]

    def make_scene(self) -> Scene:
        """The arm, the recorded path so far, the drag goal (ik) or spring (dynamics)."""
        rec = self.recorder
        tips = rec.recorded("tip")
        paths = (
            [PathMarker(tips, color=RECORDING_COLOR, style="solid", label="recording")]
            if len(tips) > 1
            else []
        )
        dynamics = rec.mode == "dynamics"
        return Scene.from_skeleton(
            rec.skeleton,
            overlay=Overlay(paths=paths),
            tip_force=rec.tip_force if dynamics else None,
            drag_anchor=rec.cursor if dynamics else None,
            highlight=None if dynamics else rec.goal,
            hud=self._hud(),
        )

    def refresh(self) -> None:
        """Redraw the arm, the plots, the buttons and the status bar."""
        rec = self.recorder
        self.view.set_scene(self.make_scene())
        if rec.samples:
            times = rec.recorded("time")
            self.tip_plot.set_series(
                "tip", times, rec.recorded("tip"), column_labels=("x", "y"), unit="m"
            )
            q = rec.recorded("q")
            labels = tuple(f"q{i + 1}" for i in range(q.shape[1]))
            self.q_plot.set_series("q", times, q, column_labels=labels, unit="rad")
        else:
            self.tip_plot.clear()
            self.q_plot.clear()
        self.record_button.setEnabled(rec.state in ("idle", "done"))
        self.stop_button.setEnabled(rec.state in ("armed", "recording"))
        self.save_button.setEnabled(rec.samples > 0 and rec.state != "armed")
        self.status_label.set_status(self._state_text(), self.message)

    def _state_text(self) -> str:
        rec = self.recorder
        if rec.state == "idle":
            return f"{rec.mode} mode: {_MODE_HELP[rec.mode]} — press Record (R)"
        if rec.state == "armed":
            return "armed: drag the tip with the left button to start recording"
        if rec.state == "recording":
            return f"● recording {rec.samples} samples — Stop (S) when done"
        done = f"recorded {rec.recorded_time:.2f} s ({rec.samples} samples)"
        return done if self.message else f"{done} — Save (Ctrl+S) writes {self.output}"

    def keep_unsaved(self) -> Path | None:
        """The recording not saved yet, saved in the recovery folder
        (`skelarm_gui.session.recovery_dir`); one in progress is stopped first (it was
        not kept: `unsaved` is about finished recordings)."""
        if self.recorder.state == "recording":
            self.recorder.stop()
        if not self.recorder.unsaved:
            return None
        return save_for_recovery(self.recorder.recorded_log())

    def showEvent(self, event: object) -> None:  # Qt API name
        """Focus the arm view so the keys reach the shortcuts."""
        super().showEvent(event)  # type: ignore[arg-type]
        self.view.setFocus()

    def closeEvent(self, event: object) -> None:  # Qt API name
        """Ask before a recording not saved (in progress or finished) goes with the
        window; stop the timer. Not after `abandon_unsaved` (a SIGTERM, a second Ctrl-C):
        the recording is kept for recovery and nobody may be there to answer."""
        if self.forced_close:
            self.timer.stop()
            super().closeEvent(event)  # type: ignore[arg-type]
            return
        # A second Ctrl-C while asking kept the recording and closes regardless.
        with self.asking():
            may = self._may_discard()
        if not may and not self.forced_close:
            event.ignore()  # type: ignore[attr-defined]
            return
        self.timer.stop()
        super().closeEvent(event)  # type: ignore[arg-type]


# -- command line ----------------------------------------------------------------------
def build_parser(prog: str = "trajectory_recorder.py") -> argparse.ArgumentParser:
    """The recorder's flags: ROBOT, ``--mode``, ``--output``, ``--sample-rate``,
    ``--duration``, ``--friction``, ``--stiffness``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Record a trajectory by dragging the arm's tip (a reference for the "
        "trajectory_tracking / joint_trajectory_tracking tasks).",
        epilog="examples:\n"
        f"  {prog} examples/reach.toml                      # --mode ik\n"
        f"  {prog} examples/reach.toml --mode dynamics --output teach.sklog.npz\n"
        f"  {prog} examples/reach.toml --sample-rate 50 --duration 10\n"
        "\n"
        "exit codes: 0 ok (the window closed), 2 bad usage or bad input (a problem in the\n"
        "  robot file, no display), 130 interrupted (Ctrl-C).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "robot", help="robot TOML file ([skeleton], optional [initial], [simulator])"
    )
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="ik",
        help="ik: the tip follows the mouse; "
        "dynamics: a spring pulls the tip of the passive arm (default ik)",
    )
    parser.add_argument(
        "--output",
        default="recording.sklog.npz",
        help="where Save writes the recording (default recording.sklog.npz)",
    )
    parser.add_argument(
        "--sample-rate",
        type=parse_number,
        default=DEFAULT_SAMPLE_RATE,
        help=f"samples per second (default {DEFAULT_SAMPLE_RATE:g} Hz)",
    )
    parser.add_argument(
        "--duration",
        type=parse_number,
        default=DEFAULT_DURATION,
        help=f"longest recording in seconds (default {DEFAULT_DURATION:g})",
    )
    parser.add_argument(
        "--friction",
        type=functools.partial(parse_number, allow_zero=True),
        help="joint friction of dynamics mode (N·m·s/rad; default [simulator].friction or 0.5)",
    )
    parser.add_argument(
        "--stiffness",
        type=parse_number,
        default=DEFAULT_STIFFNESS,
        help=f"drag spring of dynamics mode (N/m, default {DEFAULT_STIFFNESS:g})",
    )
    return parser


def build_recorder(args: argparse.Namespace) -> TeachRecorder:
    """The `TeachRecorder` the command line describes (raises `skelarm.ConfigError`)."""
    setup = load_robot(args.robot, friction=args.friction)
    return TeachRecorder(
        setup.skeleton,
        mode=args.mode,
        sample_rate=args.sample_rate,
        duration=args.duration,
        dt=setup.dt,
        gravity=setup.gravity,
        friction=setup.friction,
        stiffness=args.stiffness,
        enforce_limits=setup.enforce_limits,
        source=setup.source,
    )


def main(argv: Sequence[str] | None = None, *, prog: str = "trajectory_recorder.py") -> int:
    """Open the teach recorder (see the module docstring); returns the exit code."""
    args = build_parser(prog).parse_args(None if argv is None else list(argv))
    try:
        recorder = build_recorder(args)
    except ConfigError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    try:
        require_display()
    except DisplayUnavailable as exc:
        print(str(exc), file=sys.stderr)
        return 2
    app = ensure_application()
    window = TeachRecorderWindow(recorder, output=args.output, name=Path(args.robot).name)
    window.show()
    return run_until_closed(app, prog)
