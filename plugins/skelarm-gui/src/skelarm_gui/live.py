"""What the live windows (scenario simulator, dynamics sandbox) share: a paced timer
driving a `LiveSession`, the arm view with the drag spring, the pause / step / reset
controls and keys, and a panel of live channel plots.

The session's first step runs in a worker thread (`skelarm_gui.stepping`): it is the
one that compiles the controller's and the plant's kernels (seconds to a minute with
a cold numba cache). The window keeps drawing and taking input meanwhile, says what is
happening in the status bar and the HUD, and holds the arm until the step is done;
what would change the run meanwhile (reset, retarget, reload, Record) is done as soon
as it is, closing the window is not held up.

A reset (and a target switch, a reload, and a loop of a periodic task) is done on the
GUI thread when what it needs is built already (`skelarm_gui.references` keeps the
task's reference), and in the worker thread, as that first step, when it must build a
reference: the window holds the arm meanwhile, says *resetting: building
the task's reference…* when it takes long, and keeps the keys pressed meanwhile for
when it is done.

Keys: Space pauses/resumes, → steps once while paused, Backspace resets, F fits the
view, ? or F1 shows the help, Ctrl+P saves a screenshot, Ctrl+W / Ctrl+Q close.
Mouse: left-drag on the arm pulls it, the wheel zooms, right or middle drag pans.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import attrs
import numpy as np
from numpy.typing import NDArray
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSplitter,
    QStatusBar,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from skelarm import Overlay, SimulationError, Skeleton
from skelarm.compilewatch import compiles_started
from skelarm.recording import ChannelInfo
from skelarm_gui.arm_view import ArmView
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.references import NeedsBuild, building_held_off
from skelarm_gui.scene import Scene, ViewBox
from skelarm_gui.session import LiveSession, Pacer, RunStopped
from skelarm_gui.stepping import BackgroundStep
from skelarm_gui.viewer import ViewerWindow
from skelarm_gui.widgets import ElidedLabel, ViewerSpinBox

__all__ = ["LivePlots", "LiveWindow"]

FloatArray = NDArray[np.float64]

TICK_MS = 16  # ~60 Hz redraw; the plant runs as many steps per tick as real time needs
STEP_BUDGET = 0.012
"""Wall time (s) a tick may spend stepping the plant: with a slow controller the run
falls behind real time (the RTF label says by how much) while the window keeps
redrawing and taking input at every tick. Once a single step costs more than this,
the steps run in a worker thread (`skelarm_gui.stepping`) and the ticks only redraw
and handle input until the batch is done."""
NOTICE_SECONDS = 10.0
"""Simulated seconds a status-bar notice (saved where, reset, recording…) stays while
the run goes on: the notice takes the room of the status parts (the error, ● REC), so
one left there for good hid them for the rest of the session."""
JOB_NOTICE_AFTER = 0.15
"""Wall seconds a rebuild in the worker thread (a reset that builds the task's
reference) runs before the HUD and the status bar say what the window waits for."""
WORKER_LINES = ("computing", "compiling", "paused", "resetting", "looping", "switching")
"""How the HUD lines the window adds while the worker runs start (replaced each tick)."""
PICK_RADIUS_PX = 14.0
"""A left press grabs the arm only this close (pixels) to a link or the tip."""


class LivePlots(QWidget):
    """A column of `ChannelPlot`s, each with a channel chooser, fed one sample per tick.

    Every channel fed is kept for the last ``window`` seconds, so choosing another
    channel shows what is already recorded at once, not an empty plot.

    Args:
        defaults: the channel initially shown in each plot (one plot per entry).
        window: seconds of history shown.
    """

    def __init__(
        self, defaults: Sequence[str], *, window: float = 5.0, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        self.seconds = float(window)  # not ``window``: that is QWidget.window()
        self.plots: list[ChannelPlot] = []
        self.choosers: list[QComboBox] = []
        self._known: list[str] = []
        self._history: dict[str, tuple[list[float], list[FloatArray], ChannelInfo]] = {}
        self._marker: tuple[float, str] | None = None
        for name in defaults:
            chooser = QComboBox()
            chooser.addItem(name)
            chooser.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            plot = ChannelPlot(window=window)
            chooser.currentTextChanged.connect(lambda text, p=plot: self._show(p, text))
            layout.addWidget(chooser)
            layout.addWidget(plot, 1)
            self.plots.append(plot)
            self.choosers.append(chooser)
        for plot in self.plots:
            plot.align_with(self.plots)  # one time at one x in every plot

    def channels(self) -> list[str]:
        """The channel shown in each plot."""
        return [c.currentText() for c in self.choosers]

    def choose(self, index: int, name: str) -> None:
        """Show channel ``name`` in plot ``index``."""
        chooser = self.choosers[index]
        if chooser.findText(name) < 0:
            chooser.addItem(name)
        chooser.setCurrentText(name)

    def _show(self, plot: ChannelPlot, name: str) -> None:
        plot.clear()
        kept = self._history.get(name)
        if kept is not None and kept[0]:
            times, values, info = kept
            plot.set_title(info.label or name)
            plot.set_series(
                name, times, np.array(values), column_labels=info.columns, unit=info.unit
            )

    def feed(self, t: float, values: dict[str, tuple[FloatArray, ChannelInfo]]) -> None:
        """Append the current value of every channel at time ``t`` (s); the shown ones
        are plotted."""
        self.feed_frames(
            np.array([float(t)]),
            {name: (np.asarray(value)[None, ...], info) for name, (value, info) in values.items()},
        )

    def feed_frames(
        self, times: FloatArray, rows: dict[str, tuple[FloatArray, ChannelInfo]]
    ) -> None:
        """Append frames at ``times`` (K,) (s): every channel's rows (K, …), one per
        frame; the shown ones are plotted. Every frame, not one a redraw: a short peak
        (a torque step lasting a few frames) is drawn at its height and time."""
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        if not len(times):
            return
        names = sorted(rows)
        if names != self._known:
            self._known = names
            for chooser in self.choosers:
                current = chooser.currentText()
                chooser.blockSignals(True)
                chooser.clear()
                chooser.addItems(sorted(set(names) | {current}))
                chooser.setCurrentText(current)
                chooser.blockSignals(False)
        newest = float(times[-1])
        for name, (values, info) in rows.items():
            kept_times, kept_rows, _ = self._history.setdefault(name, ([], [], info))
            shape = np.shape(values)[1:]
            if kept_rows and np.shape(kept_rows[-1]) != shape:
                kept_times.clear()
                kept_rows.clear()
            kept_times.extend(float(t) for t in times)
            kept_rows.extend(np.array(row, dtype=np.float64) for row in values)
            drop = 0
            while drop < len(kept_times) - 1 and kept_times[drop] < newest - self.seconds:
                drop += 1
            del kept_times[:drop], kept_rows[:drop]
        for chooser, plot in zip(self.choosers, self.plots, strict=True):
            name = chooser.currentText()
            if name not in rows:
                continue
            values, info = rows[name]
            plot.set_title(info.label or name)
            plot.extend(name, times, values, column_labels=info.columns, unit=info.unit)

    def set_marker(self, t: float | None, label: str = "") -> None:
        """A labelled vertical line at ``t`` (s) on every plot (None removes it)."""
        for plot in self.plots:
            plot.set_marker(t, label)

    def clear(self) -> None:
        """Empty every plot and the kept history (after a reset)."""
        self._history.clear()
        for plot in self.plots:
            plot.clear()


class LiveWindow(ViewerWindow):
    """Base of the live windows: subclasses set ``self.session``, build their panels,
    and implement `make_scene` and `refresh_readouts`.

    Args:
        speed: real-time multiplier (2.0 runs twice as fast as the wall clock).
        autostart: start the timer at once (tests pass False and call `advance`).
    """

    def __init__(
        self,
        session: LiveSession,
        *,
        speed: float = 1.0,
        autostart: bool = True,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        super().__init__()
        self.session = session
        self.clock = clock  # wall clock of the pacing and the step budget (tests fake it)
        self.pacer = Pacer(session.simulation.dt, speed=speed)
        self.running = True
        self.show_com = False
        self._last_wall: float | None = None
        # Slow-controller mode: the measured wall time of one plant step, and the batch
        # of steps running in a worker thread (None: the GUI thread owns the plant).
        self.step_cost = 0.0
        self.background: BackgroundStep[tuple[int, float]] | None = None
        self._batch_started = 0.0
        self._snapshot: Skeleton | None = None
        # The session's first step may compile (numba): it runs in the worker, and what
        # would change the run meanwhile waits in `_deferred` (not on the GUI thread).
        self.first_step_pending = True
        self._first_batch = False  # the batch in the worker is that first step
        self._compiles_before = 0  # numba compilations started before it
        self._deferred: list[Callable[[], object]] = []
        # A rebuild in the worker (a reset that builds a reference): what it is, for the
        # HUD, and what the GUI thread does once it is done.
        self._job: str | None = None
        self._job_then: Callable[[], object] | None = None
        self.view = ArmView()
        # The arm view holds the keyboard focus, so Space, arrows, Backspace and digits
        # reach the shortcuts instead of being typed into a spin box.
        self.view.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.view.pressed.connect(self._grab)
        self.view.dragged.connect(self._drag)
        self.view.released.connect(self._let_go)
        self.timer = QTimer(self)
        self.timer.setInterval(TICK_MS)
        self.timer.timeout.connect(self._tick)

        self.toolbar = QToolBar("controls")
        self.toolbar.setMovable(False)
        self.addToolBar(self.toolbar)
        self.pause_button = self._button("Pause", self.toggle_pause, "Pause / resume (Space)")
        self.step_button = self._button("Step", self.step_once, "One plant step while paused (→)")
        self.reset_button = self._button(
            "Reset", self.reset, "Back to the initial state (Backspace)"
        )
        self.step_button.setEnabled(False)
        self.toolbar.addSeparator()
        self.speed_box = self._spin(0.05, 10.0, speed, 0.25, " ×", "Simulation speed vs real time")
        self.speed_box.valueChanged.connect(self._set_speed)
        self._labelled("speed", self.speed_box)
        self.stiffness_box = self._spin(
            1.0, 1e5, session.spring.stiffness, 50.0, " N/m", "Stiffness of the drag spring"
        )
        self.stiffness_box.setDecimals(0)
        self.stiffness_box.valueChanged.connect(self._set_stiffness)
        self._labelled("drag spring", self.stiffness_box)
        self.com_box = QCheckBox("COM")
        self.com_box.setToolTip("Show the link centres of mass")
        self.com_box.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.com_box.toggled.connect(self._set_show_com)
        self.toolbar.addWidget(self.com_box)

        # Elided, so no message can widen the window; the RTF keeps its own fixed slot.
        self.status_label = ElidedLabel()
        self.rtf_label = QLabel()
        self.rtf_label.setFixedWidth(96)
        self.rtf_label.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        bar = QStatusBar()
        bar.addWidget(self.status_label, 1)
        bar.addPermanentWidget(self.rtf_label)
        self.setStatusBar(bar)
        self._message = ""
        self._notice_age = 0.0  # simulated seconds run since the notice was set

        self.key(Qt.Key.Key_Space, self.toggle_pause)
        self.key(Qt.Key.Key_Right, self.step_once)
        self.key(Qt.Key.Key_Backspace, self.reset)
        self.install_viewer_keys()
        self.view.setFocus()
        if autostart:
            self.timer.start()

    # -- help and notices ------------------------------------------------------------
    @property
    def message(self) -> str:
        """The last notice (errors, recording state), shown in the status bar after the
        status; it goes once the run has gone on `NOTICE_SECONDS` past it."""
        return self._message

    @message.setter
    def message(self, text: str) -> None:
        self._message = text
        self._notice_age = 0.0

    def _age_notice(self, steps: int) -> None:
        if steps > 0 and self._message:
            self._notice_age += steps * self.session.simulation.dt
            if self._notice_age >= NOTICE_SECONDS:
                self._message = ""

    def window_help(self) -> list[str]:
        """The live windows' keys and mouse actions (subclasses add theirs)."""
        return [
            "Space\tpause / resume",
            "→\tone plant step (while paused)",
            "Backspace\treset to the initial state",
            "left-drag on the arm\tpull the grabbed point with a spring",
        ]

    def notify(self, text: str) -> None:
        """Show ``text`` as the status bar's notice."""
        self.message = text
        self.refresh()

    # -- widget helpers ------------------------------------------------------------
    def _button(self, text: str, slot: object, tip: str) -> QPushButton:
        button = QPushButton(text)
        button.setToolTip(tip)
        # Buttons must not take keyboard focus, or Space would click the focused button.
        button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        button.clicked.connect(slot)
        self.toolbar.addWidget(button)
        return button

    def _spin(
        self,
        lo: float,
        hi: float,
        value: float,
        step: float,
        suffix: str,
        tip: str,
        *,
        decimals: int = 2,
    ) -> QDoubleSpinBox:
        # Arrow clicks, the wheel, Enter and Escape hand the keys back to the arm view.
        box = ViewerSpinBox(self.view.setFocus)
        box.setDecimals(decimals)  # before the value, which is rounded to the decimals
        box.setRange(lo, hi)
        box.setValue(value)
        box.setSingleStep(step)
        box.setSuffix(suffix)
        box.setToolTip(tip)
        return box

    def _labelled(self, text: str, widget: QWidget, bar: QToolBar | None = None) -> None:
        holder = QWidget()
        row = QHBoxLayout(holder)
        row.setContentsMargins(6, 0, 6, 0)
        row.addWidget(QLabel(text))
        row.addWidget(widget)
        (bar or self.toolbar).addWidget(holder)

    def central_splitter(self, side: QWidget | None) -> QSplitter:
        """Arm view on the left, ``side`` (plots, sliders…) on the right."""
        splitter = QSplitter(Qt.Orientation.Horizontal)
        splitter.addWidget(self.view)
        if side is not None:
            splitter.addWidget(side)
            splitter.setStretchFactor(0, 3)
            splitter.setStretchFactor(1, 2)
        self.setCentralWidget(splitter)
        return splitter

    # -- running -------------------------------------------------------------------
    def _tick(self) -> None:
        now = self.clock()
        elapsed = 0.0 if self._last_wall is None else now - self._last_wall
        self._last_wall = now
        if self.background is not None:
            if not self.background.done():
                self.refresh()  # the slow step goes on: redraw, the input is handled
                return
            quiet = self._first_batch or self._job is not None
            self._finish_batch()
            if quiet:
                return  # the run's pacing starts from the next tick
        if not self.running:
            return
        steps = self.pacer.due(elapsed)
        if steps <= 0:
            self.refresh()
            return
        if self.first_step_pending:
            self.start_first_step(now)
            return
        if self.step_cost > STEP_BUDGET:
            self._start_batch(steps, now)
            return
        done = self.advance(steps, until=now + STEP_BUDGET, hold_builds=True)
        # Only the steps that ran count: the RTF drops honestly when the budget ran out.
        self.pacer.note(elapsed, done)

    def _timed_steps(self, steps: int, until: float | None) -> tuple[int, float]:
        start = self.clock()
        done = self.session.step(steps, until=until, clock=self.clock)
        spent = self.clock() - start
        return done, spent

    def _start_batch(self, steps: int, now: float, *, first: bool = False) -> None:
        # The worker owns the plant from here: draw and pick on a copy of this state.
        self._snapshot = self.session.skeleton.clone()
        self._batch_started = now
        self._first_batch = first
        if first:
            self._compiles_before = compiles_started()
            self.background = BackgroundStep(self._first_steps)
        else:
            self.background = BackgroundStep(lambda: self._timed_steps(steps, now + STEP_BUDGET))
        self.refresh()

    def start_first_step(self, now: float | None = None) -> None:
        """Run the session's first plant step in the worker thread (it compiles the
        kernels the run needs when they are not compiled yet); the run goes on, paced
        from then, once it is done."""
        self.settle()
        self._start_batch(1, self.clock() if now is None else now, first=True)

    def _first_steps(self) -> tuple[int, float]:
        self.session.prime()  # a reset's reference, built here, not on the GUI thread
        done, spent = self._timed_steps(1, None)
        self.session.warm_up()  # what the GUI calls later (a push on a link): compiled here too
        return done, spent

    @property
    def compiling(self) -> bool:
        """Whether the session's first step (which compiles) is running in the worker."""
        return self._first_batch and self.background is not None and not self.background.done()

    @property
    def rebuilding(self) -> bool:
        """Whether a rebuild (a reset that builds the task's reference) runs in the worker."""
        return self._job is not None and self.background is not None and not self.background.done()

    def in_worker(self, work: Callable[[], object], what: str, then: Callable[[], object]) -> None:
        """Run ``work`` (it changes the session: a reset that builds a reference) in the
        worker thread, the arm held meanwhile (drawn as it is now); once it is done,
        ``then()`` on the GUI thread and the actions kept meanwhile (`when_compiled`).
        ``what`` is what the HUD says if it takes long."""
        self.settle()
        self._snapshot = self.session.skeleton.clone()
        self._batch_started = self.clock()
        self._job, self._job_then = what, then

        def job() -> tuple[int, float]:
            work()
            return 0, 0.0

        self.background = BackgroundStep(job)
        self.refresh()

    def _compiled_yet(self) -> bool:
        """Whether the first step has started a numba compilation."""
        return compiles_started() > self._compiles_before

    def first_step_text(self) -> str:
        """What the window says while the first step runs."""
        if self._compiled_yet():
            return f"compiling {self.session.compiled_subject()} (first use only)…"
        return "computing the first step…"

    def _finish_batch(self) -> None:
        batch, self.background, self._snapshot = self.background, None, None
        first, self._first_batch = self._first_batch, False
        job, then, self._job, self._job_then = self._job, self._job_then, None, None
        if batch is None:
            return
        if job is not None:
            try:
                batch.result()
            except Exception as exc:  # a plugin raised while rebuilding: say so, paused
                self.message = f"{job.split(':')[0]} failed: {type(exc).__name__}: {exc}"
                self.set_running(False)
            else:
                if then is not None:
                    then()
            self.pacer.restart()  # nothing owed for the wait
            self._last_wall = None
            deferred, self._deferred = self._deferred, []
            self.refresh()
            for action in deferred:
                action()
            return
        if first:
            self.first_step_pending = False
            took = self.clock() - self._batch_started
            compiled = self._compiled_yet()
            self._handled(batch.result, cost=False)  # the compile is not a step's cost
            self.pacer.restart()  # the run starts now: nothing owed for the wait
            self._last_wall = None
            if compiled and not self.message.startswith("stopped"):
                self.message = (
                    f"compiled {self.session.compiled_subject()} in {took:.1f} s "
                    "(kept in numba's cache for the next time)"
                )
            deferred, self._deferred = self._deferred, []
            self.refresh()
            for action in deferred:
                action()
            return
        done = self._handled(batch.result)
        self.pacer.note(self.clock() - self._batch_started, done)
        self.refresh()

    def settle(self) -> None:
        """Wait for a batch of steps running in the worker thread (slow controllers) and
        take its result: what changes the run (reset, retarget, export…) calls this
        first, so only one thread ever touches the plant."""
        if self.background is not None:
            self._finish_batch()

    def when_compiled(self, action: Callable[[], object], what: str) -> bool:
        """While the first step compiles in the worker, or a rebuild runs there
        (`in_worker`), keep ``action`` for when it is done (the GUI thread must not
        wait for it) and say so; True when kept, False when there is nothing to wait
        for (the caller goes on at once). Kept actions run in the order they came."""
        if not (self.compiling or self.rebuilding):
            return False
        self._deferred.append(action)
        self.message = f"{self.waiting_text()} — {what} as soon as it is done"
        self._show_first_step()
        return True

    def waiting_text(self) -> str:
        """What the worker is doing that the window waits for."""
        return self._job if self._job is not None else self.first_step_text()

    def advance(self, steps: int, *, until: float | None = None, hold_builds: bool = False) -> int:
        """Run up to ``steps`` plant steps now, on this thread (with ``until``, only
        while the wall clock is before it) and redraw; returns the steps done. A
        divergence, a plugin's exception or an absurd state pauses the run with a
        message. With ``hold_builds`` (the timer's ticks, →), a loop restart whose
        reference is not built yet stops the steps there and is built in the worker."""
        self.settle()
        done = 0
        if steps > 0:
            self.first_step_pending = False
            if hold_builds:
                done = self._handled(lambda: self._held_steps(steps, until))
            else:
                done = self._handled(lambda: self._timed_steps(steps, until))
        if getattr(self.session, "restart_owed", False) and self.background is None:
            # A loop restart needs a reference not built yet: built in the worker.
            self.in_worker(
                lambda: self.session.step(0),
                "looping: building the task's reference…",
                self.refresh,
            )
            return done
        self.refresh()
        return done

    def _held_steps(self, steps: int, until: float | None) -> tuple[int, float]:
        """`_timed_steps` on the GUI thread: a reference not built yet is not built
        here (a loop restart that needs one stops the steps there, `restart_owed`)."""
        start = self.clock()
        try:
            with building_held_off():
                return self._timed_steps(steps, until)
        except NeedsBuild:
            # The steps up to the loop's end were done; the restart waits (`restart_owed`).
            return self.session.last_steps, self.clock() - start

    def _handled(self, run: Callable[[], tuple[int, float]], *, cost: bool = True) -> int:
        """The steps ``run`` did (it returns (steps, wall seconds)), noting the cost of a
        step (unless not ``cost``); a divergence, a plugin's exception or an absurd
        state pauses the run."""
        done = 0
        try:
            done, spent = run()
            self._age_notice(done)
            if done > 0 and cost:
                self.step_cost = spent / done
        except SimulationError as exc:
            self.message = f"stopped: {exc}"
            self.set_running(False)  # paused like the Pause button: Step works
        except RunStopped as exc:
            self.message = str(exc)
            self.set_running(False)
        self.after_steps()
        return done

    def after_steps(self) -> None:
        """Hook after plant steps ran (subclasses feed plots)."""

    def toggle_pause(self) -> None:
        """Pause or resume."""
        self.set_running(not self.running)

    def set_running(self, running: bool) -> None:
        """Resume (True) or pause (False)."""
        self.running = running
        self.pause_button.setText("Pause" if running else "Resume")
        self.step_button.setEnabled(not running)
        self.pacer.restart()
        self._last_wall = None
        self.refresh()

    @contextmanager
    def paused_for_dialog(self) -> Iterator[None]:
        """Pause the run while a modal dialog (Export…, Video…, the question before
        closing) is open, and resume it after when it was running: the dialog's own
        event loop goes on firing the timer, so the run, and its recording, went on
        behind the dialog, and the file saved held what happened while choosing its
        name."""
        self.settle()
        was_running = self.running
        if was_running:
            self.set_running(False)
        try:
            yield
        finally:
            self.keys_back()
            if was_running and not self.running:
                self.set_running(True)

    def step_once(self) -> None:
        """One plant step (only while paused; the session's first in the worker)."""
        if self.running or self.when_compiled(self.step_once, "→ steps"):
            return
        if self.first_step_pending:
            self.start_first_step()
        else:
            self.advance(1, hold_builds=True)

    def reset(self) -> None:
        """Back to the initial state (the run stays paused or running as it was). On
        this thread when the run's reference is built already, else in the worker
        (`in_worker`), the arm held until it is done."""
        if self.when_compiled(self.reset, "Backspace resets"):
            return
        self.settle()
        try:
            with building_held_off():
                self.session.reset()
        except NeedsBuild:
            self.in_worker(
                self.session.reset, "resetting: building the task's reference…", self._was_reset
            )
            return
        self._was_reset()

    def _was_reset(self) -> None:
        if self.message.startswith("stopped"):
            self.message = ""  # the divergence is gone with the run it stopped
        self.pacer.restart()
        self.after_reset()
        self.refresh()

    def after_reset(self) -> None:
        """Hook after a reset (subclasses clear plots)."""

    def _set_speed(self, value: float) -> None:
        self.pacer.speed = float(value)
        self.pacer.restart()

    def _set_stiffness(self, value: float) -> None:
        self.session.spring.stiffness = float(value)

    def _set_show_com(self, on: bool) -> None:
        self.show_com = bool(on)
        self.refresh()

    # -- dragging ------------------------------------------------------------------
    def _grab(self, point: FloatArray) -> None:
        # Only a press on the arm grabs it: a click elsewhere just focuses the view.
        # While a slow step runs, pick on the state drawn (the worker owns the plant).
        radius = self.view.metres_per_pixel() * PICK_RADIUS_PX
        self.session.grab(point, radius, on=self._snapshot)
        self.refresh()

    def _drag(self, point: FloatArray) -> None:
        self.session.drag(point)
        self.refresh()

    def _let_go(self, _point: FloatArray) -> None:
        self.session.release()
        self.refresh()

    # -- drawing -------------------------------------------------------------------
    def fit_view(self, view: ViewBox) -> None:
        """Set the arm view's world window."""
        self.view.set_view_box(view)

    def make_scene(self) -> Scene:
        """The scene to draw now."""
        raise NotImplementedError

    def live_scene(self, hud: list[str], overlay: Overlay | None = None) -> Scene:
        """The live arm with the drag spring and force, the trail, ``overlay`` and a HUD
        of ``hud`` (+ "paused" while paused): what both live windows draw."""
        s = self.session
        if not self.running:
            hud = [*hud, "paused"]
        return Scene.from_skeleton(
            s.skeleton,
            overlay=overlay if overlay is not None else Overlay(),
            show_com=self.show_com,
            tip_force=s.tip_force,
            force_point=s.grip_point,
            drag_anchor=s.spring.anchor,
            trail=s.trail if len(s.trail) > 1 else None,
            hud=hud,
        )

    def refresh_readouts(self) -> None:
        """Update labels / status text."""

    def refresh(self) -> None:
        """Redraw the arm and the readouts. While a slow step runs in the worker thread,
        the last picture is redrawn with the drag spring where the mouse is now."""
        if self.background is not None:
            self._refresh_while_stepping()
            return
        self.view.set_scene(self.make_scene())
        rtf = self.pacer.rtf
        if not self.running:
            self.rtf_label.setText("paused")
        else:
            self.rtf_label.setText("RTF –" if rtf is None else f"RTF {rtf:.2f}×")
        self.refresh_readouts()

    def _refresh_while_stepping(self) -> None:
        if self._first_batch:
            self._show_first_step()
            return
        if self._job is not None:
            if self.clock() - self._batch_started >= JOB_NOTICE_AFTER or self._deferred:
                self._show_first_step()
            return
        self._evolve_hud(f"computing a step (the last took {_duration_text(self.step_cost)})")
        rtf = self.pacer.rtf
        self.rtf_label.setText("RTF –" if rtf is None else f"RTF {rtf:.3g}×")

    def _evolve_hud(self, line: str) -> None:
        """Redraw the last picture with the drag spring where the mouse is now and
        ``line`` as the HUD's last line (the worker owns the plant)."""
        scene = self.view.scene()
        if scene is not None:
            hud = [kept for kept in scene.hud if not kept.startswith(WORKER_LINES)]
            if not self.running:
                hud.append("paused")
            self.view.set_scene(
                attrs.evolve(scene, drag_anchor=self.session.spring.anchor, hud=[*hud, line])
            )

    def _show_first_step(self) -> None:
        """The HUD and the status bar while the first step (or a rebuild) runs in the
        worker: compiling what, or building what."""
        text = self.waiting_text()
        self._evolve_hud(text)
        notice = self.message if self.message.startswith(text) else text
        self.status_label.set_status(self.status_label.status, notice)
        self.rtf_label.setText("paused" if not self.running else "RTF –")

    def showEvent(self, event: object) -> None:  # Qt API name
        """Focus the arm view when the window appears (the keys go to it)."""
        super().showEvent(event)  # type: ignore[arg-type]
        self.view.setFocus()

    def closeEvent(self, event: object) -> None:  # Qt API name
        """Stop the timer when the window closes (a step still running in the worker
        thread is left to finish on its own: the thread does not keep the program)."""
        self.timer.stop()
        super().closeEvent(event)  # type: ignore[arg-type]


def _duration_text(seconds: float) -> str:
    """A step's cost for the HUD: milliseconds below a second (steps just over the
    12 ms budget read "0.01 s" otherwise), seconds above."""
    return f"{seconds * 1000:.0f} ms" if seconds < 1.0 else f"{seconds:.2f} s"
