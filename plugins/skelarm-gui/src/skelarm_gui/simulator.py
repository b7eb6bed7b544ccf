"""`SimulatorWindow`: one window for every controlled scenario (reaching, multi-target,
periodic curve, trajectory tracking…).

Nothing here depends on the task type: what is drawn comes from the task plugin's
overlay (targets with tolerance rings, inactive targets dashed, curves, reference
paths); number keys switch targets whenever the task has a ``targets`` list.

Mouse and keys: left-drag pulls the tip with a spring (red arrow, stiffness in the
toolbar); Space pause/resume; → one step while paused; Backspace reset; 1..9 choose
the active target of a multi-target task. Record (on by default) keeps the run since
the last reset, up to `skelarm_gui.session.MAX_RECORDING_TIME` of simulated time;
Export… writes it as a ``.sklog.npz``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QCheckBox, QComboBox, QFileDialog, QPushButton, QToolBar

from skelarm import Scenario
from skelarm_gui.live import LivePlots, LiveWindow
from skelarm_gui.scene import Scene, ViewBox
from skelarm_gui.session import ScenarioSession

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
    ) -> None:
        session = ScenarioSession(scenario, record=record, stiffness=stiffness)
        super().__init__(session, speed=speed, autostart=autostart, clock=clock)
        self.session: ScenarioSession = session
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
        self.target_box: QComboBox | None = None
        if session.targets is not None:
            self.record_bar.addSeparator()
            box = QComboBox()
            box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            box.setToolTip("Active target (keys 1..9)")
            for i, target in enumerate(session.targets):
                named = target.label and target.label != str(i + 1)  # not "2: 2"
                box.addItem(f"{i + 1}: {target.label}" if named else f"target {i + 1}")
            box.setCurrentIndex(session.active_index or 0)
            box.activated.connect(self.retarget)
            self._labelled("target", box, self.record_bar)
            self.target_box = box
        for digit in range(1, 10):
            self._shortcut(getattr(Qt.Key, f"Key_{digit}"), lambda d=digit: self.retarget(d - 1))
        self.com_box.setChecked(show_com)

        self.plots = LivePlots(DEFAULT_PLOTS)
        self.central_splitter(self.plots)
        self.fit_view(ViewBox.fit(scenario.skeleton.model, session.overlay))
        self.resize(1180, 680)
        if paused:
            self.set_running(False)
        self.refresh()

    # -- actions -------------------------------------------------------------------
    def retarget(self, index: int) -> None:
        """Make target ``index`` (0-based) active (no-op for tasks without a target list)."""
        if self.session.retarget(index):
            if self.target_box is not None:
                self.target_box.setCurrentIndex(index)
            # The status text already names the active target: no second "target N".
            self.message = ""
            self.refresh()

    def _set_recording(self, on: bool) -> None:
        self.message = self.session.set_recording(on)
        self.refresh()

    def export_to(self, path: str | Path) -> Path:
        """Write the recording to ``path`` (a ``.sklog.npz``); returns the path."""
        written = self.session.export(path)
        self.message = f"saved {written}"
        self.refresh()
        return written

    def _export_dialog(self) -> None:
        if not self.session.has_recording:
            self.message = "nothing to export: Record is off"
            self.refresh()
            return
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
        """Feed the live plots; show the session's notices (the recording limit)."""
        self.plots.feed(self.session.time, self.session.live_channels())
        notice = self.session.take_notice()
        if notice is not None:
            self.message = notice

    def after_reset(self) -> None:
        """Clear the plots; the recording restarts with the run."""
        self.plots.clear()
        self.message = "reset" + (" — recording" if self.session.recording else "")

    def make_scene(self) -> Scene:
        """The arm, the task overlay, the drag spring and force, the trail and a HUD."""
        s = self.session
        status = s.status()
        hud = [f"t = {status.time:7.3f} s"]
        if status.target_label is not None:
            hud.append(f"target {status.target_label}")
        if status.error is not None:
            hud.append(f"error {status.error * 1000:6.1f} mm" + (" ✓" if status.reached else ""))
        return self.live_scene(hud, s.overlay)

    def refresh_readouts(self) -> None:
        """Status bar: time, target, tip, error, reached; recording state; notices."""
        text = self.session.status().text()
        rec = " · ● REC" if self.session.recording else ""
        notice = f" · {self.message}" if self.message else ""
        self.status_label.setText(text + rec + notice)
        self.export_button.setEnabled(self.session.has_recording)
