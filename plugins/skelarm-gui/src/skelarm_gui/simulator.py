"""`SimulatorWindow`: one window for every controlled scenario (reaching, multi-target,
periodic curve, trajectory tracking…).

Nothing here depends on the task type: what is drawn comes from the task plugin's
overlay (targets with tolerance rings, inactive targets dashed, curves, reference
paths); number keys switch targets whenever the task has a ``targets`` list.

Mouse and keys (? or F1 shows them): left-drag on the arm pulls the grabbed point with
a spring (red arrow, stiffness in the toolbar); the wheel zooms, a right/middle drag
pans, F fits; Space pause/resume; → one step while paused; Backspace reset; 1..9
choose the active target of a multi-target task; F5 reloads the scenario; Ctrl+P
screenshot; Ctrl+W/Ctrl+Q close. Record (on by default) keeps the run since the last
reset, up to `skelarm_gui.session.MAX_RECORDING_TIME` of simulated time; Export…
writes it as a ``.sklog.npz``, Video… as an MP4/GIF. An unsaved recording is never
lost silently: closing asks, and a reset or Record off first keeps it (≥ 1 s) in
`skelarm_gui.session.recovery_dir`. The task's end is marked on the plots and the
view; a periodic task can *loop*.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFileDialog,
    QMessageBox,
    QPushButton,
    QToolBar,
)

from skelarm import ConfigError, Scenario, load_scenario
from skelarm_gui.live import LivePlots, LiveWindow
from skelarm_gui.references import NeedsBuild, building_held_off
from skelarm_gui.scene import Scene, ViewBox
from skelarm_gui.session import SEPARATOR, Pacer, ScenarioSession

__all__ = ["DEFAULT_PLOTS", "SimulatorWindow"]

DEFAULT_PLOTS = ("tau", "tip_error", "tip_speed")
"""Channels shown in the live plots at start (each plot has a chooser)."""


class SimulatorWindow(LiveWindow):
    """The interactive simulator of a scenario.

    Args:
        scenario: a loaded scenario with ``[task]`` and ``[controller]``.
        show_com: draw the link centres of mass.
        speed: real-time multiplier.
        record: start with Record on.
        stiffness: drag spring stiffness (N/m).
        autostart: run the timer at once (tests pass False and drive `advance`).
        paused: open paused (Space starts the run).
        clock: the wall clock (s) of the pacing and the per-tick step budget.
        reloader: builds the scenario again from its files (F5); default: reload
            ``scenario.source`` as it is now.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        show_com: bool = False,
        speed: float = 1.0,
        record: bool = True,
        stiffness: float = 300.0,
        autostart: bool = True,
        paused: bool = False,
        clock: Callable[[], float] = time.perf_counter,
        reloader: Callable[[], Scenario] | None = None,
    ) -> None:
        session = ScenarioSession(scenario, record=record, stiffness=stiffness)
        super().__init__(session, speed=speed, autostart=autostart, clock=clock)
        self.session: ScenarioSession = session
        self._kept_at_reset: Path | None = None  # the recording a reset kept for recovery
        name = Path(scenario.source).name if scenario.source else "scenario"
        self.setWindowTitle(f"skelarm — {name} ({session.task.type}, {scenario.controller_type})")
        # A second row: the window stays usable down to 640 px wide, every control shown.
        self.addToolBarBreak()
        self.record_bar = QToolBar("recording")
        self.record_bar.setMovable(False)
        self.addToolBar(self.record_bar)
        self.record_box = QCheckBox("Record")
        self.record_box.setChecked(record)
        self.record_box.setToolTip("Keep the run since the last reset for Export…")
        self.record_box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.record_box.toggled.connect(self._set_recording)
        self.record_bar.addWidget(self.record_box)
        self.export_button = QPushButton("Export…")
        self.export_button.setToolTip("Save the recording as a .sklog.npz run log")
        self.export_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.export_button.clicked.connect(self._export_dialog)
        self.record_bar.addWidget(self.export_button)
        self.video_button = QPushButton("Video…")
        self.video_button.setToolTip("Save the recording as an MP4 or GIF video")
        self.video_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.video_button.clicked.connect(self._video_dialog)
        self.record_bar.addWidget(self.video_button)
        self.loop_box: QCheckBox | None = None
        if session.periodic:
            self.record_bar.addSeparator()  # apart from Video…, as the target box is
            self.loop_box = QCheckBox("loop")
            self.loop_box.setToolTip("Start the periodic task over at its end instead of stopping")
            self.loop_box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            self.loop_box.toggled.connect(self._set_loop)
            self.record_bar.addWidget(self.loop_box)
        self.target_box: QComboBox | None = None
        if session.targets is not None:
            self.record_bar.addSeparator()
            box = QComboBox()
            box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            box.setToolTip(
                "Active target (keys 1..9); target N is [task].active = N − 1 in the file"
            )
            box.activated.connect(self.retarget)
            self._labelled("target", box, self.record_bar)
            self.target_box = box
            self._fill_target_box()
        for digit in range(1, 10):
            self.key(getattr(Qt.Key, f"Key_{digit}"), lambda d=digit: self.retarget(d - 1))
        self.key(Qt.Key.Key_F5, self.reload)
        self.reloader = reloader
        self.com_box.setChecked(show_com)

        self.plots = LivePlots(DEFAULT_PLOTS)
        self.central_splitter(self.plots)
        self.fit_view(ViewBox.fit(scenario.skeleton.model, session.overlay))
        self.resize(1180, 680)
        if paused:
            self.set_running(False)
        self.refresh()

    # -- help, reload ------------------------------------------------------------------
    def window_help(self) -> list[str]:
        """The live windows' keys plus the simulator's own."""
        targets = self.session.targets
        extra = [
            *([f"1 … {min(len(targets), 9)}\tmake that target active"] if targets else []),
            "F5\treload the scenario from its file(s)",
            "Record / Export… / Video…\tkeep the run; save it as a log / a video",
        ]
        if self.loop_box is not None:
            extra.append("loop\tstart the periodic task over at its end")
        return [*super().window_help(), *extra]

    def reload(self) -> bool:
        """Read the scenario again (after editing its file) and restart with it; a bad
        file leaves the current run as it is and says why. Returns whether it reloaded
        now (False, and done later, while the first step compiles or while a new
        reference is built in the worker thread).

        The file is read on this thread with building held off: an unchanged task's
        reference is the one kept, and a task that needs a new one (an edited file) is
        loaded again in the worker (`in_worker`), the run held meanwhile."""
        if self.when_compiled(self.reload, "F5 reloads"):
            return False
        self.settle()
        if self.reloader is None and not self.session.source:
            self.message = "nothing to reload: this scenario has no file"
            self.refresh()
            return False
        try:
            with building_held_off():
                fresh = self._load_again()
        except NeedsBuild:
            loaded: list[ScenarioSession | Exception] = []

            def work() -> None:
                try:
                    loaded.append(self._load_again())
                except (ConfigError, OSError) as exc:  # said in the status bar, run kept
                    loaded.append(exc)

            self.in_worker(
                work,
                "reloading: building the task's reference…",
                lambda: self._reloaded(loaded[0]),
            )
            return False
        except (ConfigError, OSError) as exc:
            return self._reloaded(exc)
        return self._reloaded(fresh)

    def _fill_target_box(self) -> None:
        """The *target* box lists the session's targets, the active one chosen (again
        after F5: the file may list other targets, and the run starts at its own)."""
        box, targets = self.target_box, self.session.targets
        if box is None:
            return
        box.clear()
        box.setEnabled(targets is not None)
        for i, target in enumerate(targets or ()):
            named = target.label and target.label != str(i + 1)  # not "2: 2"
            box.addItem(f"{i + 1}: {target.label}" if named else f"target {i + 1}")
        box.setCurrentIndex(self.session.active_index or 0)

    def _load_again(self) -> ScenarioSession:
        """A session of the scenario as its files are now (raises `ConfigError`)."""
        if self.reloader is not None:
            scenario = self.reloader()
        else:
            assert self.session.source is not None
            scenario = load_scenario(self.session.source, registry=self.session.registry)
        return ScenarioSession(
            scenario,
            record=self.session.record_requested,
            stiffness=self.session.spring.stiffness,
        )

    def _reloaded(self, fresh: ScenarioSession | Exception) -> bool:
        """Run ``fresh`` from now on (the unsaved recording kept for recovery first), or
        say why the reload failed and keep the run."""
        if isinstance(fresh, Exception):
            self.message = f"reload failed: {fresh}"
            self.refresh()
            return False
        try:
            kept = self.session.keep_for_recovery()
        except OSError as exc:
            self.message = f"reload failed: the recording could not be kept: {exc}"
            self.refresh()
            return False
        fresh.loop = self.session.loop
        self.session = fresh
        self.first_step_pending = True  # another controller, maybe: its first step compiles
        self.pacer = Pacer(fresh.simulation.dt, speed=self.pacer.speed)
        self.plots.clear()
        self._fill_target_box()
        scenario = fresh.scenario
        self.fit_view(ViewBox.fit(scenario.skeleton.model, fresh.overlay))
        self.message = "reloaded" + (f" (previous recording kept in {kept})" if kept else "")
        self.refresh()
        return True

    # -- actions -------------------------------------------------------------------
    def retarget(self, index: int) -> None:
        """Make target ``index`` (0-based: the window's target ``index + 1``, key
        ``index + 1``) active; a target that is not there is said in the status bar."""
        if self.when_compiled(lambda: self.retarget(index), f"key {index + 1} switches"):
            return
        self.settle()
        # Before the first step a retarget starts a new run (as a reset); mid-run it plans
        # from the motion in progress. Either way a reference not built yet is built in
        # the worker, the arm held meanwhile (it stays at the step of the key press).
        try:
            with building_held_off():
                switched = self.session.retarget(index)
        except NeedsBuild:
            self.in_worker(
                lambda: self.session.retarget(index),
                f"switching to target {index + 1}: building its reference…",
                lambda: self._retargeted(index, True),
            )
            return
        self._retargeted(index, switched)

    def _retargeted(self, index: int, switched: bool) -> None:
        if switched:
            if self.target_box is not None:
                self.target_box.setCurrentIndex(index)
            # The status text already names the active target: no second "target N".
            self.message = ""
        elif self.session.targets is None:
            self.message = f"key {index + 1}: this task has no target list to choose from"
        else:
            count = len(self.session.targets)
            self.message = f"no target {index + 1}: this task has targets 1 … {count}"
        self.refresh()

    def _set_loop(self, on: bool) -> None:
        self.session.loop = bool(on)

    def _set_recording(self, on: bool) -> None:
        if self.when_compiled(lambda: self._set_recording(on), f"Record {'on' if on else 'off'}"):
            return
        self.settle()
        kept = None if on else self.session.keep_for_recovery()
        self.message = self.session.set_recording(on)
        if kept is not None:
            self.message += f" — the recording is kept in {kept}"
        self.refresh()

    def reset(self) -> None:
        """As `LiveWindow.reset`; an unsaved recording (≥ 1 s) is kept for recovery first."""
        if self.when_compiled(self.reset, "Backspace resets"):
            return
        self.settle()
        self._kept_at_reset = self.session.keep_for_recovery()
        super().reset()

    def confirm_close(self) -> str:
        """Ask what to do with an unsaved recording: "save", "discard" or "cancel"."""
        box = QMessageBox(self)
        box.setWindowTitle("Unsaved recording")
        box.setText(
            f"The recording ({self.session.unsaved_time:.1f} s) is not exported. "
            "Save it before closing?"
        )
        save = box.addButton("Export…", QMessageBox.ButtonRole.AcceptRole)
        discard = box.addButton("Discard", QMessageBox.ButtonRole.DestructiveRole)
        box.addButton(QMessageBox.StandardButton.Cancel)
        box.exec()
        clicked = box.clickedButton()
        return "save" if clicked is save else "discard" if clicked is discard else "cancel"

    def closeEvent(self, event: object) -> None:  # Qt API name
        """Ask before an unsaved recording of ≥ 1 s is thrown away with the window (not
        while the first step compiles: nothing is recorded yet, and the close waits for
        nothing)."""
        if self.compiling or self.forced_close:  # forced: kept for recovery already
            super().closeEvent(event)
            return
        self.settle()
        if self.session.unsaved_time >= 1.0:
            with self.asking(), self.paused_for_dialog():
                answer = self.confirm_close()
                if answer == "save":
                    self._export_dialog()
            refused = answer == "cancel" or (answer == "save" and self.session.unsaved_time > 0)
            # A second Ctrl-C while asking kept the recording and closes regardless.
            if refused and not self.forced_close:
                event.ignore()  # type: ignore[attr-defined]
                return
        super().closeEvent(event)

    def keep_unsaved(self) -> Path | None:
        """The recording not exported yet (≥ 1 s), saved in the recovery folder."""
        if self.compiling:
            return None  # the first step: nothing recorded yet
        self.settle()
        return self.session.keep_for_recovery()

    def export_video_to(self, path: str | Path) -> Path:
        """Write the recording as a video (``.mp4`` or ``.gif``); returns the path."""
        from skelarm_gui.video import export_video

        self.settle()
        info = export_video(self.session.recorded_log(), path)
        self.message = f"saved {info.path} ({info.frames} frames)"
        self.refresh()
        return info.path

    def _video_dialog(self) -> None:
        self.settle()
        if not self.session.has_recording:
            self.message = "nothing to save: Record is off"
            self.refresh()
            return
        with self.paused_for_dialog():  # the video is of the run until the click
            path, _ = QFileDialog.getSaveFileName(
                self, "Save a video of the recording", "run.mp4", "Videos (*.mp4 *.gif)"
            )
            if path:
                try:
                    self.export_video_to(path)
                except (OSError, ValueError) as exc:
                    self.message = f"video failed: {exc}"
                    self.refresh()

    def export_to(self, path: str | Path) -> Path:
        """Write the recording to ``path`` (a ``.sklog.npz``); returns the path."""
        self.settle()
        written = self.session.export(path)
        self.message = f"saved {written}"
        self.refresh()
        return written

    def _export_dialog(self) -> None:
        self.settle()
        if not self.session.has_recording:
            self.message = "nothing to export: Record is off"
            self.refresh()
            return
        with self.paused_for_dialog():  # the log is the run until the click
            path, _ = QFileDialog.getSaveFileName(
                self, "Export run log", "run.sklog.npz", "skelarm run logs (*.sklog.npz)"
            )
            if path:
                if not path.endswith(".npz"):
                    path += ".sklog.npz"
                try:
                    self.export_to(path)
                except (OSError, ValueError) as exc:
                    self.message = f"export failed: {exc}"
                    self.refresh()

    # -- hooks ---------------------------------------------------------------------
    def after_steps(self) -> None:
        """Feed the live plots; mark the task's end; show the session's notices (the
        recording limit)."""
        s = self.session
        self.plots.feed_frames(*s.batch_channels())  # every frame, at its own time
        self.plots.set_marker(s.task_end, "task end")
        notice = s.take_notice()
        if notice is not None:
            self.message = notice

    def after_reset(self) -> None:
        """Clear the plots; the recording restarts with the run."""
        self.plots.clear()
        self.message = "reset" + (" — recording" if self.session.recording else "")
        kept, self._kept_at_reset = self._kept_at_reset, None
        if kept is not None:
            self.message = f"reset — the previous recording is kept in {kept}"

    def make_scene(self) -> Scene:
        """The arm, the task overlay, the drag spring and force, the trail and a HUD."""
        s = self.session
        status = s.status()
        hud = [f"t = {status.time:7.3f} s"]
        if status.target_label is not None:
            hud.append(f"target {status.target_label}")
        error = status.error_text(width=6)
        if error is not None:
            hud.append(error.replace(" reached", ""))  # the HUD is narrow: ✓ says it
        if s.time >= s.task_end:
            hud.append(f"task ended at {s.task_end:.2f} s — holding")
        return self.live_scene(hud, s.overlay)

    def refresh_readouts(self) -> None:
        """Status bar: time, target, tip, error, reached; recording state; notices."""
        text = self.session.status().text()
        rec = f"{SEPARATOR}● REC" if self.session.recording else ""
        # The notice (saved where, stopped why) keeps its place when the bar is narrow.
        self.status_label.set_status(text + rec, self.message)
        self.export_button.setEnabled(self.session.has_recording)
        self.video_button.setEnabled(self.session.has_recording)
