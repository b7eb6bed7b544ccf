"""`DynamicsSandbox`: the arm with zero joint torque, to feel its dynamics.

Gravity, friction, the integrator and the limit model come from the robot file's
``[simulator]`` table (friction is adjustable live); left-drag pulls the tip with the spring; Space / → / Backspace as in
the simulators. The readout shows kinetic, potential and total energy — with zero
friction and no drag the total stays nearly constant (semi-implicit Euler), with
friction it decays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtWidgets import QFormLayout, QLabel, QVBoxLayout, QWidget

from skelarm import Scenario
from skelarm.recording import ChannelInfo
from skelarm_gui.live import LiveWindow
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.scene import Scene, ViewBox, wrapped_degrees
from skelarm_gui.session import SEPARATOR, FreeMotionSession, fixed

__all__ = ["DynamicsSandbox"]

ENERGY = ChannelInfo(unit="J", label="energy", columns=("kinetic", "potential", "total"))


class DynamicsSandbox(LiveWindow):
    """Zero-torque arm with pause/step/reset, friction control and energy readouts.

    Args:
        scenario: a robot file loaded as a scenario (``[skeleton]``, ``[initial]``,
            optional ``[simulator]``); task and controller are ignored.
        show_com: draw the link centres of mass.
        speed: real-time multiplier.
        autostart: run the timer at once (tests pass False and drive `advance`).
        paused: open paused (Space starts the run).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        show_com: bool = False,
        speed: float = 1.0,
        autostart: bool = True,
        paused: bool = False,
    ) -> None:
        sim = scenario.simulator
        session = FreeMotionSession(
            scenario.skeleton,
            gravity=sim.gravity,
            friction=sim.friction,
            enforce_limits=sim.enforce_limits,
            dt=sim.dt,
            integrator=sim.integrator,
            limits=sim.limits,
        )
        super().__init__(session, speed=speed, autostart=autostart)
        self.session: FreeMotionSession = session
        name = Path(scenario.source).name if scenario.source else "robot"
        self.setWindowTitle(f"skelarm dynamics sandbox — {name}")

        panel = QWidget()
        layout = QVBoxLayout(panel)
        form = QFormLayout()
        # Built like the toolbar boxes: Enter hands the keys back to the arm view, so
        # Space / Backspace reach the shortcuts instead of this box.
        self.friction_box = self._spin(
            0.0,
            100.0,
            float(np.mean(session.friction)),
            0.05,
            " N·m·s/rad",
            "Viscous friction on every joint",
            decimals=3,
        )
        self.friction_box.valueChanged.connect(self.set_friction)
        form.addRow("joint friction", self.friction_box)
        g = session.gravity
        form.addRow("gravity", QLabel(f"({g[0]:.2f}, {g[1]:.2f}) m/s²"))
        self.kinetic_label = QLabel()
        self.potential_label = QLabel()
        self.total_label = QLabel()
        form.addRow("kinetic energy", self.kinetic_label)
        form.addRow("potential energy", self.potential_label)
        form.addRow("total", self.total_label)
        layout.addLayout(form)
        self.energy_plot = ChannelPlot(title="energy", window=10.0)
        # Dashed: without gravity the total is the kinetic energy, and a solid total
        # line hid the kinetic one under it (its legend entry pointed at nothing).
        self.energy_plot.set_dashed("total")
        layout.addWidget(self.energy_plot, 1)
        self.central_splitter(panel)
        self.com_box.setChecked(show_com)
        self.fit_view(ViewBox.fit(scenario.skeleton.model))
        self.resize(1100, 620)
        if paused:
            self.set_running(False)
        self.refresh()

    def set_friction(self, value: float) -> None:
        """Viscous joint friction (N·m·s/rad) on every joint, from now on."""
        if self.when_compiled(lambda: self.set_friction(value), "the friction is set"):
            return
        self.settle()  # a step running in the worker thread owns the plant
        self.session.set_friction(float(value))
        self.refresh()

    def after_steps(self) -> None:
        """Plot the energies of every frame the steps recorded, each at its own time, as
        the simulator's live plots do: one sample a redraw left out the frames between."""
        times, energies = self.session.batch_energies()
        for column, name in enumerate(ENERGY.columns):
            self.energy_plot.extend(name, times, energies[:, column], unit=ENERGY.unit)

    def after_reset(self) -> None:
        """Clear the energy plot."""
        self.energy_plot.clear()

    def make_scene(self) -> Scene:
        """The arm, the drag spring and force, the trail and a HUD with time and energy."""
        s = self.session
        ke, pe = s.energies()
        hud = [f"t = {s.time:7.3f} s", f"KE {fixed(ke, 4):>8} J", f"E  {fixed(ke + pe, 4):>8} J"]
        return self.live_scene(hud)

    def refresh_readouts(self) -> None:
        """Energy labels and the status bar."""
        ke, pe = self.session.energies()
        self.kinetic_label.setText(f"{fixed(ke, 4)} J")
        self.potential_label.setText(f"{fixed(pe, 4)} J")
        self.total_label.setText(f"{fixed(ke + pe, 4)} J")
        sk = self.session.skeleton
        q = ", ".join(f"{v:.1f}" for v in wrapped_degrees(sk.q))
        self.status_label.set_status(
            SEPARATOR.join(
                [
                    f"t = {self.session.time:.3f} s",
                    f"q = ({q}) deg",
                    f"tip ({fixed(sk.tip[0])}, {fixed(sk.tip[1])}) m",
                ]
            ),
            self.message,
        )
