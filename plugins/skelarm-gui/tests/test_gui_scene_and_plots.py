"""Pure drawing (`skelarm_gui.scene`) and the time-series plot widget."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from PySide6.QtCore import QRectF
from PySide6.QtGui import QColor

from skelarm import ArmModel, Overlay, PathMarker, Skeleton, TargetMarker
from skelarm_gui.plots import ChannelPlot
from skelarm_gui.scene import (
    Scene,
    ViewBox,
    nice_step,
    render_scene,
    screen_to_world,
    world_to_screen,
)

MODEL = ArmModel.from_links([0.5, 0.4], [1.0, 0.8], [0.02, 0.01], base_length=0.1)


def test_world_to_screen_keeps_aspect_puts_y_up_and_inverts_exactly():
    view = ViewBox(-1.0, 1.0, -0.5, 0.5)
    rect = QRectF(10, 20, 400, 400)
    origin, right, up = world_to_screen(view, rect, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert right[0] - origin[0] == pytest.approx(
        origin[1] - up[1]
    )  # same px per metre on both axes
    assert up[1] < origin[1]  # y grows upwards on screen
    assert tuple(origin) == (210.0, 220.0)  # the window's centre sits at the rect's centre
    points = np.array([[0.3, -0.2], [-0.9, 0.45]])
    np.testing.assert_allclose(
        screen_to_world(view, rect, world_to_screen(view, rect, points)), points
    )


def test_fitted_view_holds_every_reachable_point_and_the_overlay():
    overlay = Overlay(
        targets=[TargetMarker((1.5, 0.2), tolerance=0.1)],
        paths=[PathMarker([[0.0, -1.2], [0.2, -1.3]])],
    )
    view = ViewBox.fit(MODEL, overlay)
    reach = MODEL.reach
    assert view.xmin < 0.1 - reach and view.xmax > 1.6 and view.ymin < -1.3 and view.ymax > reach


@pytest.mark.parametrize(("span", "expected"), [(2.0, 0.2), (0.9, 0.1), (7.0, 1.0), (0.03, 0.005)])
def test_grid_step_is_a_round_1_2_5_value(span, expected):
    assert nice_step(span, 10) == pytest.approx(expected)


def _red_pixels(image) -> int:
    red = 0
    for y in range(image.height()):
        for x in range(image.width()):
            c = QColor(image.pixel(x, y))
            red += c.red() - c.green() > 100 and c.red() - c.blue() > 100  # red, not the orange tip
    return red


def test_render_scene_draws_the_arm_and_a_red_force_arrow_only_when_a_force_is_set(qapp):
    skeleton = Skeleton(MODEL, q=[0.4, 0.8])
    view = ViewBox.fit(MODEL)
    plain = render_scene(Scene.from_skeleton(skeleton), view, 240, 200)
    pushed = render_scene(Scene.from_skeleton(skeleton, tip_force=[20.0, 0.0]), view, 240, 200)
    assert (plain.width(), plain.height()) == (240, 200)
    colors = {plain.pixel(x, y) for x in range(0, 240, 3) for y in range(0, 200, 3)}
    assert len(colors) > 20  # background, grid, links, joints: not a blank image
    assert _red_pixels(plain) == 0
    assert _red_pixels(pushed) > 10


def test_plot_series_with_columns_gives_one_legend_entry_per_column(qtbot):
    plot = ChannelPlot()
    qtbot.addWidget(plot)
    t = np.linspace(0.0, 1.0, 11)
    plot.set_series("tau", t, np.c_[t, -2 * t], column_labels=("q1", "q2"), unit="N·m")
    series = plot.series()["tau"]
    assert series.legend_entries() == ["tau q1 [N·m]", "tau q2 [N·m]"]
    lo, hi = plot.y_range()
    assert lo < -2.0 and hi > 1.0  # autoscale holds all data, padded
    assert plot.x_range() == (0.0, 1.0)


def test_plot_append_keeps_a_rolling_window(qtbot):
    plot = ChannelPlot(window=2.0)
    qtbot.addWidget(plot)
    for k in range(101):
        plot.append("err", 0.1 * k, [float(k)], unit="mm")
    t = plot.series()["err"].t
    assert t[-1] == pytest.approx(10.0)
    assert t[0] >= 10.0 - 2.0 - 0.1 - 1e-9  # older samples are dropped
    lo, hi = plot.x_range()
    assert hi == pytest.approx(10.0) and hi - lo == pytest.approx(2.0)


def test_plot_renders_lines_and_cursor(qtbot):
    plot = ChannelPlot(title="torque")
    qtbot.addWidget(plot)
    plot.resize(300, 160)
    t = np.linspace(0.0, 2.0, 200)
    plot.set_series("tau", t, np.sin(3 * t), unit="N·m")
    plot.set_cursor(1.0)
    image = plot.grab().toImage()
    colors = {image.pixel(x, y) for x in range(0, 300, 2) for y in range(0, 160, 2)}
    assert len(colors) > 10
    assert _red_pixels(image) > 3  # the red dashed cursor


def test_rounding_noise_is_drawn_flat_and_tiny_signals_get_distinct_tick_labels(qtbot):
    from skelarm_gui.plots import _fmt, _ticks

    plot = ChannelPlot()
    qtbot.addWidget(plot)
    t = np.linspace(0.0, 1.0, 50)
    plot.set_series("tau", t, 4e-12 * np.sin(20 * t))  # a torque at rest: numerical noise
    lo, hi = plot.y_range()
    assert hi - lo >= 2e-3  # not zoomed into the noise
    # A real but tiny signal (1.7 µm ± 5 nm): the neighbouring tick labels differ.
    ticks = _ticks(1.695e-6, 1.705e-6, 2e-9)
    labels = [_fmt(v, 2e-9) for v in ticks]
    assert len(ticks) >= 4 and len(set(labels)) == len(labels)


@pytest.mark.parametrize("height", [76, 90, 160, 300])
def test_y_tick_labels_never_print_over_each_other(qtbot, height):
    # Seen under Xvfb at 640×420: each of the three live plots was ~60 px tall and
    # still got five labels (0.001 … -0.001) in about 30 px, printed over each other.
    plot = ChannelPlot(title="joint torque")
    qtbot.addWidget(plot)
    plot.resize(190, height)
    t = np.linspace(0.0, 2.0, 200)
    plot.set_series("tau", t, np.column_stack([np.zeros_like(t), np.zeros_like(t)]), ("q1", "q2"))
    plot.grab()  # paint
    rows = sorted(y for y, _ in plot.painted_y_labels)
    assert rows  # the axis is still labelled
    from PySide6.QtGui import QFont, QFontMetricsF

    font = QFont(plot.font())
    font.setPointSizeF(7.5)  # the plot's tick font
    line = QFontMetricsF(font).height()
    gaps = [b - a for a, b in itertools.pairwise(rows)]
    assert all(gap >= 1.5 * line for gap in gaps), (gaps, line)
    if height >= 160:
        assert len(rows) >= 3  # a comfortable plot keeps its usual ticks


def test_large_tick_values_read_as_plain_numbers():
    from skelarm_gui.plots import _fmt

    assert [_fmt(v, 1000.0) for v in (0.0, 1000.0, 2000.0)] == ["0", "1000", "2000"]
    assert _fmt(30000.0, 10000.0) == "30000"
    assert _fmt(-4e6, 2e6) == "-4e+06"  # past a million, the exponent is shorter


@pytest.mark.parametrize("angle", np.linspace(0.0, 2 * np.pi, 16, endpoint=False))
@pytest.mark.parametrize("length", [2.5, 8.0, 40.0])
def test_a_force_label_clears_the_grabbed_point_and_its_arrow(angle, length):
    # Seen under Xvfb in the teach recorder: a short spring pull to the left printed
    # "94.3 N" over the tip it pulled.
    from skelarm_gui.scene import FORCE_LABEL_CLEARANCE, force_label_box

    tip = np.array([300.0, 200.0])
    end = tip + length * np.array([np.cos(angle), -np.sin(angle)])
    box = force_label_box(tip, end, 44.0, 13.0)

    def distance(point: np.ndarray) -> float:  # from the box to a point
        dx = max(box.left() - point[0], 0.0, point[0] - box.right())
        dy = max(box.top() - point[1], 0.0, point[1] - box.bottom())
        return float(np.hypot(dx, dy))

    assert distance(tip) >= FORCE_LABEL_CLEARANCE - 1e-9
    for s in np.linspace(0.0, 1.0, 50):  # no point of the arrow is under the label
        assert distance(tip + s * (end - tip)) > 0.0


def _rows_in_color(image, color: str, rows: range, columns: range) -> set[int]:
    """The pixel rows of ``rows`` × ``columns`` (the data area) where ``color`` is drawn
    (antialiased: at least half its strength over the white background)."""
    want = QColor(color)

    def near(x: int, y: int) -> bool:
        got = QColor(image.pixel(x, y))
        return all(
            abs(a - b) <= (255 - b) // 2
            for a, b in zip(
                (got.red(), got.green(), got.blue()),
                (want.red(), want.green(), want.blue()),
                strict=True,
            )
        )

    return {y for y in rows for x in columns if near(x, y)}


def test_a_settled_live_channel_is_drawn_flat_not_as_its_rounding_noise(qtbot):
    # Seen in the simulator (examples/reach.toml) as the arm settled: the tip error
    # (mm) and joint velocity plots autoscaled to what was left of them, 1e-9 … 1e-8,
    # and drew that at full height as if it were a signal.
    from skelarm.recording import ChannelInfo
    from skelarm_gui.live import LivePlots
    from skelarm_gui.plots import SERIES_COLORS

    plots = LivePlots(["tip_error", "dq"])
    qtbot.addWidget(plots)
    plots.resize(320, 420)
    error = ChannelInfo(unit="mm", label="tip error")
    dq = ChannelInfo(unit="rad/s", label="joint velocity", columns=("q1", "q2"))
    rng = np.random.default_rng(3)
    for k in range(300):  # 5 s at 60 Hz, settled: rounding noise only
        t = k / 60.0
        plots.feed(
            t,
            {
                "tip_error": (np.array([1.3e-9 + 4e-9 * np.exp(-t)]), error),
                "dq": (3e-9 * rng.standard_normal(2), dq),
            },
        )
    for plot, colors in zip(plots.plots, (SERIES_COLORS[:1], SERIES_COLORS[:2]), strict=True):
        lo, hi = plot.y_range()
        assert hi - lo >= 2e-3  # a sensible span for the unit, not 1e-8
        image = plot.grab().toImage()
        ys = [y for y, _ in plot.painted_y_labels]  # the data area: between the
        area = range(int(min(ys)), int(max(ys)))  # top and bottom tick labels, right of them
        columns = range(60, image.width() - 12)
        # Both joint velocities are ~0: the second line covers the first.
        rows = set().union(*(_rows_in_color(image, c, area, columns) for c in colors))
        assert rows and max(rows) - min(rows) <= 2  # a flat line, not a band of noise

    # A real change still fills the plot: an angle moving by 0.05 rad.
    solo = LivePlots(["q"])
    qtbot.addWidget(solo)
    one = ChannelInfo(unit="rad", label="joint angle", columns=("q1",))
    for k in range(300):
        solo.feed(k / 60.0, {"q": (np.array([0.7 + 0.05 * k / 300]), one)})
    lo, hi = solo.plots[0].y_range()
    assert 0.05 < hi - lo < 0.06


def test_minimum_span_follows_the_unit_and_the_magnitude() -> None:
    from skelarm_gui.plots import minimum_span

    assert minimum_span(["rad"], 1.2) == pytest.approx(0.012)  # 1 % of the value
    assert minimum_span(["rad"], 0.0) == pytest.approx(2e-3)  # the unit's floor
    assert minimum_span(["mm"], 0.0) == pytest.approx(2e-2)
    assert minimum_span(["m"], 0.0) == pytest.approx(2e-4)
    assert minimum_span(["N·m", "mm"], 0.0) == pytest.approx(2e-2)  # the widest unit


def _painted_rows(plot: ChannelPlot) -> tuple[list[tuple[float, str]], float]:
    from PySide6.QtGui import QFont, QFontMetricsF

    plot.grab()  # paint
    font = QFont(plot.font())
    font.setPointSizeF(7.5)  # the plot's tick font
    return sorted(plot.painted_y_labels), QFontMetricsF(font).height()


@pytest.mark.parametrize("height", [64, 76, 90, 120, 170, 300, 600])
def test_a_tip_error_of_150_to_900_mm_gets_a_labelled_scale(qtbot, height):
    # Seen in the simulator: a tip error falling from 900 to 150 mm had one y label,
    # "500", and so no scale: the step (500) was the next 1-2-5 one above span / 4.
    plot = ChannelPlot(title="tip error")
    qtbot.addWidget(plot)
    plot.resize(380, height)
    t = np.linspace(0.0, 2.0, 200)
    plot.set_series("tip_error", t, np.linspace(900.0, 150.0, 200), unit="mm")
    rows, line = _painted_rows(plot)
    assert len(rows) >= (3 if height >= 120 else 2), rows
    assert all(b[0] - a[0] >= 1.5 * line for a, b in itertools.pairwise(rows)), rows
    assert len({text for _, text in rows}) == len(rows)  # no two labels read the same
    assert all(0.0 <= y <= height for y, _ in rows)  # on the plot, not clipped off it


@pytest.mark.parametrize("height", [64, 90, 170])
@pytest.mark.parametrize(
    ("lo", "hi"),
    [
        (150.0, 900.0),
        (0.0, 1.0),
        (-3.1, 2.9),
        (0.02, 0.09),
        (1.2, 1.2),  # flat: the unit's minimum span
        (123.0, 987.0),
        (-7e5, 4.4e6),
        (1.6951e-6, 1.7049e-6),
        (48.0, 52.0),
        (0.0, 5.2),
    ],
)
def test_every_span_gets_two_distinct_y_labels_or_more(qtbot, height, lo, hi):
    plot = ChannelPlot(title="q")
    qtbot.addWidget(plot)
    plot.resize(300, height)
    t = np.linspace(0.0, 1.0, 50)
    plot.set_series("q", t, np.linspace(lo, hi, 50), unit="rad")
    rows, line = _painted_rows(plot)
    assert len(rows) >= 2, rows
    assert len({text for _, text in rows}) == len(rows), rows
    assert all(b[0] - a[0] >= 1.5 * line for a, b in itertools.pairwise(rows)), rows


def test_a_column_of_plots_draws_one_time_at_one_x(qtbot):
    # Seen under Xvfb: the y labels "-0.10", "1000" and "0.0001" are of different widths,
    # so the three live plots' data areas started 866, 873 and 885 px from the window's
    # left: a torque peak and the tip speed peak it caused were drawn 19 px apart.
    from skelarm.recording import ChannelInfo
    from skelarm_gui.live import LivePlots

    plots = LivePlots(["tau", "tip_error", "tip_speed"])
    qtbot.addWidget(plots)
    plots.resize(340, 600)
    tau = ChannelInfo(unit="N·m", label="joint torque", columns=("q1", "q2"))
    error = ChannelInfo(unit="mm", label="tip error")
    speed = ChannelInfo(unit="m/s", label="tip speed")
    t = np.arange(400) * 0.002
    plots.feed_frames(
        t,
        {
            "tau": (np.c_[0.1 * np.sin(5 * t), -0.1 * np.cos(5 * t)], tau),
            "tip_error": (1000.0 * np.exp(-t)[:, None], error),
            "tip_speed": (1e-4 * np.sin(t)[:, None], speed),
        },
    )
    plots.set_marker(0.4, "")  # a dashed line at t = 0.4 s in each plot
    with qtbot.waitExposed(plots):
        plots.show()
    marker = QColor("#7a8291").rgb()
    columns = []
    for plot in plots.plots:
        image = plot.grab().toImage()
        middle = image.height() // 2
        rows = range(middle - 15, middle + 15)
        columns.append(
            {x for x in range(image.width()) for y in rows if image.pixel(x, y) == marker}
        )
    labels = [max(len(text) for _, text in plot.painted_y_labels) for plot in plots.plots]
    assert len(set(labels)) > 1  # labels of different widths…
    assert all(len(c) == 1 for c in columns), columns
    assert len(set.union(*columns)) == 1, columns  # …and t = 0.4 s at one x in all three


@pytest.mark.parametrize("width", [160, 190, 250, 380, 600])
@pytest.mark.parametrize("duration", [0.4, 5.0, 10.77, 600.0])
def test_the_time_axis_always_labels_two_times_or_more(qtbot, width, duration):
    # Seen under Xvfb: the player at 640×420 labelled the time axis of its 10.77 s log
    # with "0" alone: the step (10 s) put the next label under the unit "s".
    from PySide6.QtGui import QFont, QFontMetricsF

    plot = ChannelPlot(title="q")
    qtbot.addWidget(plot)
    plot.resize(width, 170)
    t = np.linspace(0.0, duration, 500)
    plot.set_series("q", t, np.sin(t), unit="rad")
    plot.grab()  # paint
    labels = plot.painted_x_labels
    assert len(labels) >= 2, labels
    assert len({text for _, text in labels}) == len(labels)
    font = QFont(plot.font())
    font.setPointSizeF(7.5)
    metrics = QFontMetricsF(font)
    for (xa, a), (xb, b) in itertools.pairwise(labels):  # none printed over the next
        assert xb - xa >= (metrics.horizontalAdvance(a) + metrics.horizontalAdvance(b)) / 2 + 4
