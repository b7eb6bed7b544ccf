"""The torque step at the end of examples/ellipse.toml is the run's (physics: the
reference stops dead at t = 4 s while the arm moves at 0.6 rad/s, and computed torque
pays Kd·q̇ at once), but the plots must show it as the run has it: the live plots get
every frame at its own time, not one sample a redraw (which drew the 23.4 N·m step of
t = 4.002 s as 16.6 N·m at 4.018 s), and a plot thinned to its pixels keeps each
pixel's extremes (every k-th sample could step over a peak a few samples wide)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtGui import QColor

from skelarm import Registry, load_scenario, run_scenario
from skelarm_gui.live import TICK_MS
from skelarm_gui.plots import SERIES_COLORS, ChannelPlot
from skelarm_gui.simulator import SimulatorWindow

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_live_torque_plot_is_every_frame_of_the_run(qtbot):
    installed = Registry.from_entry_points()
    path = EXAMPLES / "ellipse.toml"
    clock = FakeClock()
    window = SimulatorWindow(
        load_scenario(path, registry=installed), autostart=False, clock=clock, record=False
    )
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    while window.session.time < 4.2:  # the timer's ticks, ~8 steps each at speed 1
        clock.now += TICK_MS / 1000
        window._tick()
        window.settle()
    shown = window.plots.plots[0].series()["tau"]
    # The run itself, headless: its frames up to the last one the window computed.
    run = run_scenario(load_scenario(path, registry=installed), duration=float(shown.t[-1]))
    # Every frame from t = 0 (the 5 s window is not full yet), each at its own time.
    np.testing.assert_array_equal(shown.t, run.time)
    np.testing.assert_array_equal(shown.values, run["tau"])
    peak = int(np.argmin(run["tau"][:, 0]))
    assert run.time[peak] == 4.002 and run["tau"][peak, 0] < -23.0  # the run's step…
    assert shown.values[:, 0].min() == run["tau"][peak, 0]  # …drawn at its height


def _series_pixels(image, color: str, rows: range) -> int:
    target = QColor(color)
    count = 0
    for y in rows:
        for x in range(image.width()):
            pixel = QColor(image.pixel(x, y))
            if (
                abs(pixel.red() - target.red()) < 40
                and abs(pixel.green() - target.green()) < 40
                and abs(pixel.blue() - target.blue()) < 40
            ):
                count += 1
    return count


def test_a_peak_one_sample_wide_is_drawn_among_thousands(qtbot):
    plot = ChannelPlot(title="torque")
    qtbot.addWidget(plot)
    plot.resize(400, 170)
    t = np.arange(5000) * 0.002
    tau = np.zeros(5000)
    tau[2001] = -23.0  # one sample: every 7th of 5000 in ~340 px would step over it
    plot.set_series("tau", t, tau, unit="N·m")
    plot.set_y_limits((-25.0, 5.0))
    image = plot.grab().toImage()
    # The zero line sits a sixth down the plot; -12 N·m and below is the lower half.
    lower = range(int(0.55 * image.height()), int(0.8 * image.height()))
    assert _series_pixels(image, SERIES_COLORS[0], lower) >= 3


def test_the_sandbox_energy_plot_is_every_frame_of_the_run(qtbot, robot_file):
    # It took one sample a redraw (the state after the tick's ~8 steps); the simulator's
    # plots were already fed every frame (LivePlots.feed_frames).
    from skelarm import kinetic_energy, potential_energy
    from skelarm_gui.sandbox import DynamicsSandbox
    from skelarm_gui.session import zero_torque_simulation

    scenario = load_scenario(robot_file)
    clock = FakeClock()
    window = DynamicsSandbox(scenario, autostart=False)
    window.clock = clock
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    for _ in range(40):  # the timer's ticks, ~8 steps each at speed 1
        clock.now += TICK_MS / 1000
        window._tick()
        window.settle()
    shown = window.energy_plot.series()
    steps = window.session.simulation.step_index
    assert steps > 200
    # The same zero-torque run, headless, and the energies of each of its frames.
    sim = scenario.simulator
    plant = zero_torque_simulation(
        scenario.skeleton,
        dt=sim.dt,
        gravity=sim.gravity,
        friction=sim.friction,
        enforce_limits=sim.enforce_limits,
        integrator=sim.integrator,
        limits=sim.limits,
    )
    for _ in range(steps):
        plant.step()
    log = plant.log
    model = scenario.skeleton.model
    pairs = zip(log["q"], log["dq"], strict=True)
    kinetic = np.array([kinetic_energy(model, q, dq) for q, dq in pairs])
    potential = np.array([potential_energy(model, q, sim.gravity) for q in log["q"]])
    for name, expected in (
        ("kinetic", kinetic),
        ("potential", potential),
        ("total", kinetic + potential),
    ):
        np.testing.assert_array_equal(shown[name].t, log.time)  # every frame, its own time
        np.testing.assert_allclose(shown[name].values[:, 0], expected, rtol=1e-12, atol=1e-12)
