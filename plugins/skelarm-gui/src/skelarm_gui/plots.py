"""A lightweight time-series plot widget drawn with QPainter (QtCharts is not part of
PySide6-Essentials).

`ChannelPlot` shows one or more *series* against time on a shared y axis. A series is
a label, a time vector (K,) and values (K,) or (K, m) — one line per column — with
column names and a unit, which is exactly what a `StateLog` channel holds::

    plot = ChannelPlot(title="joint torque")
    plot.set_series("tau", log.time, log["tau"], column_labels=("q1", "q2"), unit="N·m")
    plot.set_cursor(1.25)                  # the player's time cursor (None hides it)

For live data, `append` adds samples and, with a ``window`` (s), only the last
``window`` seconds are kept and shown (the x range scrolls)::

    plot = ChannelPlot(window=5.0)
    plot.append("error", t, [err_mm], column_labels=("tip",), unit="mm")

The y range follows the visible data (autoscale, padded), but never narrower than
`minimum_span`: a settled signal with rounding noise (a joint angle of 1.2 rad ± 1e-9)
is drawn as the flat line it is, not as noise blown up to full height; x covers
every series (or the rolling window). A legend in the header, next to the title (never
over the data), lists ``label column [unit]``. `set_marker` draws a labelled vertical
line (e.g. the end of the task).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray
from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QFont, QFontMetricsF, QPainter, QPaintEvent, QPen, QPolygonF
from PySide6.QtWidgets import QSizePolicy, QWidget

from skelarm_gui.scene import nice_step

__all__ = [
    "RELATIVE_SPAN",
    "SERIES_COLORS",
    "UNIT_SPANS",
    "ChannelPlot",
    "Series",
    "envelope",
    "minimum_span",
    "y_axis",
]

FloatArray = NDArray[np.float64]

SERIES_COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
)
"""Line colours, in the order columns are drawn (the matplotlib 'tab10' order)."""


UNIT_SPANS: dict[str, float] = {
    "rad": 2e-3,  # 0.11°
    "rad/s": 2e-3,
    "rad/s²": 2e-2,
    "m": 2e-4,  # 0.2 mm
    "mm": 2e-2,  # 20 µm
    "m/s": 2e-4,
    "m/s²": 2e-3,
    "N·m": 2e-3,
    "N": 2e-2,
    "J": 2e-3,
    "s": 2e-3,
}
"""The narrowest y range (in the unit) a plot autoscales to, by unit: variation below
it is not worth the whole height (other units: ``DEFAULT_SPAN``)."""
DEFAULT_SPAN = 2e-3
RELATIVE_SPAN = 0.01
"""…nor narrower than this fraction of the largest magnitude shown (1 % of 20 N·m)."""


def minimum_span(units: Sequence[str], magnitude: float) -> float:
    """The narrowest y range a plot of series in ``units`` whose largest absolute value
    is ``magnitude`` autoscales to: the widest of the units' `UNIT_SPANS` and
    `RELATIVE_SPAN` × ``magnitude``."""
    floor = max((UNIT_SPANS.get(u, DEFAULT_SPAN) for u in units), default=DEFAULT_SPAN)
    return max(floor, RELATIVE_SPAN * abs(magnitude))


def envelope(t: FloatArray, v: FloatArray, buckets: int) -> tuple[FloatArray, FloatArray]:
    """At most ``2 · buckets`` of the samples ``(t, v)`` (K,) to draw in ``buckets``
    pixel columns: of each run of consecutive samples, the lowest and the highest (in
    time order), plus the first and the last sample; all of them when there are few."""
    n = len(t)
    if buckets < 1 or n <= 2 * buckets:
        return t, v
    size = -(-n // buckets)  # samples a bucket
    rows = -(-n // size)
    pad = rows * size - n
    finite = np.isfinite(v)
    low = np.concatenate([np.where(finite, v, np.inf), np.full(pad, np.inf)])
    high = np.concatenate([np.where(finite, v, -np.inf), np.full(pad, -np.inf)])
    base = np.arange(rows) * size
    lows = base + low.reshape(rows, size).argmin(axis=1)
    highs = base + high.reshape(rows, size).argmax(axis=1)
    pairs = np.sort(np.stack([lows, highs], axis=1), axis=1).reshape(-1)
    index = np.unique(np.concatenate([[0], np.minimum(pairs, n - 1), [n - 1]]))
    return t[index], v[index]


@attrs.frozen
class _Axes:
    """Where a plot's parts go (`ChannelPlot._axes`)."""

    header: list[tuple[int, float]]  # (row, x) of each legend entry
    top: float  # the data area's top and height (pixels)
    height: float
    y0: float  # the y range drawn (possibly widened to ticks) and its ticks
    y1: float
    y_ticks: list[float]
    y_step: float
    label_width: float  # the widest y tick label (pixels)


@attrs.define(eq=False)
class Series:
    """One plotted quantity: times (K,), values (K, m), column names and a unit."""

    label: str
    t: FloatArray
    values: FloatArray
    column_labels: tuple[str, ...] = ()
    unit: str = ""

    @property
    def columns(self) -> int:
        """Number of lines (m)."""
        return int(self.values.shape[1])

    def legend_entries(self) -> list[str]:
        """One legend text per column: ``label column [unit]``."""
        unit = f" [{self.unit}]" if self.unit else ""
        if self.columns == 1 and not self.column_labels:
            return [f"{self.label}{unit}"]
        names = list(self.column_labels) + [
            str(i + 1) for i in range(len(self.column_labels), self.columns)
        ]
        return [f"{self.label} {name}{unit}" for name in names[: self.columns]]


def _as_columns(t: FloatArray, values: ArrayLike) -> FloatArray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v.reshape(-1, 1) if len(v) == len(t) else v.reshape(1, -1)
    elif v.ndim > 2:
        v = v.reshape(len(v), -1)
    if len(v) != len(t):
        raise ValueError(f"times have {len(t)} samples, values {len(v)}")
    return v


class ChannelPlot(QWidget):
    """A time-series plot: several series on one y axis, a legend, a time cursor.

    Args:
        title: drawn at the top left (e.g. the channel's label).
        window: with a value (s), only the last ``window`` seconds are kept and shown
            (for `append`-ed live data); None shows everything.
        max_points: `append` keeps at most this many samples per series.
    """

    def __init__(
        self,
        parent: QWidget | None = None,
        *,
        title: str = "",
        window: float | None = None,
        max_points: int = 20000,
    ) -> None:
        super().__init__(parent)
        self._series: dict[str, Series] = {}
        self._title = title
        self._window = window
        self._max_points = int(max_points)
        self._cursor: float | None = None
        self._marker: tuple[float, str] | None = None
        self._y_limits: tuple[float, float] | None = None
        self.painted_y_labels: list[tuple[float, str]] = []
        """(pixel y, text) of each y tick label drawn by the last `paint`."""
        self.painted_x_labels: list[tuple[float, str]] = []
        """(pixel x, text) of each time tick label drawn by the last `paint`."""
        self._column: list[ChannelPlot] = []  # plots whose left edges line up (align_with)
        self._label_width_used = -1.0
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(160, 64)  # three stacked plots fit a 420 px tall window

    # -- data ----------------------------------------------------------------------
    def set_series(
        self,
        label: str,
        t: ArrayLike,
        values: ArrayLike,
        column_labels: Sequence[str] = (),
        unit: str = "",
    ) -> None:
        """Set (or replace) the series ``label``: times (K,) and values (K,) or (K, m)."""
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        self._series[label] = Series(
            label, times.copy(), _as_columns(times, values).copy(), tuple(column_labels), unit
        )
        self.update()

    def append(
        self,
        label: str,
        t: float,
        value: ArrayLike,
        column_labels: Sequence[str] = (),
        unit: str = "",
    ) -> None:
        """Add one sample (a scalar or an (m,) row) at time ``t`` to the series ``label``
        (created on first use); drops samples older than the rolling window."""
        row = np.asarray(value, dtype=np.float64).reshape(1, -1)
        self.extend(label, [float(t)], row, column_labels, unit)

    def extend(
        self,
        label: str,
        t: ArrayLike,
        values: ArrayLike,
        column_labels: Sequence[str] = (),
        unit: str = "",
    ) -> None:
        """Add samples at times ``t`` (K,), values (K,) or (K, m), to the series
        ``label`` (created on first use); drops samples older than the rolling window."""
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        if not len(times):
            return
        rows = _as_columns(times, values)
        series = self._series.get(label)
        if series is None or series.columns != rows.shape[1]:
            series = Series(
                label, np.empty(0), np.empty((0, rows.shape[1])), tuple(column_labels), unit
            )
            self._series[label] = series
        series.t = np.concatenate([series.t, times])
        series.values = np.vstack([series.values, rows])
        keep = len(series.t)
        if self._window is not None:
            newest = float(times[-1])
            keep = min(keep, int(np.count_nonzero(series.t >= newest - self._window)) + 1)
        keep = min(keep, self._max_points)
        if keep < len(series.t):
            series.t, series.values = series.t[-keep:], series.values[-keep:]
        self.update()

    def remove_series(self, label: str) -> None:
        """Drop the series ``label`` (no error when absent)."""
        self._series.pop(label, None)
        self.update()

    def clear(self) -> None:
        """Drop every series (the title, window and cursor stay)."""
        self._series.clear()
        self.update()

    def series(self) -> dict[str, Series]:
        """The plotted series by label (live objects: do not modify)."""
        return dict(self._series)

    # -- appearance ----------------------------------------------------------------
    def set_title(self, title: str) -> None:
        """The text at the top left."""
        self._title = title
        self.update()

    def set_window(self, seconds: float | None) -> None:
        """Rolling window length (s) for live data; None shows the whole series."""
        self._window = seconds
        self.update()

    def set_cursor(self, t: float | None) -> None:
        """Draw a vertical time cursor at ``t`` (s); None hides it."""
        self._cursor = None if t is None else float(t)
        self.update()

    def set_marker(self, t: float | None, label: str = "") -> None:
        """Draw a grey dashed vertical line at ``t`` (s) labelled ``label`` (e.g. "task
        end"); None removes it."""
        self._marker = None if t is None else (float(t), label)
        self.update()

    def set_y_limits(self, limits: tuple[float, float] | None) -> None:
        """Fix the y range; None autoscale (the default)."""
        self._y_limits = limits
        self.update()

    def sizeHint(self) -> QSize:
        """A comfortable default size."""
        return QSize(380, 170)

    # -- ranges --------------------------------------------------------------------
    def x_range(self) -> tuple[float, float]:
        """The time range shown (s)."""
        spans = [(s.t[0], s.t[-1]) for s in self._series.values() if len(s.t)]
        if not spans:
            return (0.0, self._window or 1.0)
        lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
        if self._window is not None:
            lo = max(lo, hi - self._window)
            hi = max(hi, lo + self._window)  # a window that is not full yet still scrolls from lo
        if hi - lo < 1e-9:
            hi = lo + 1.0
        return (float(lo), float(hi))

    def y_range(self) -> tuple[float, float]:
        """The value range shown: the fixed limits, or the visible data padded by 8 %,
        at least `minimum_span` wide (about the data's middle)."""
        if self._y_limits is not None:
            return self._y_limits
        lo_t, hi_t = self.x_range()
        lows, highs, units = [], [], []
        for s in self._series.values():
            mask = (s.t >= lo_t) & (s.t <= hi_t)
            v = s.values[mask]
            v = v[np.isfinite(v)]
            if v.size:
                lows.append(float(v.min()))
                highs.append(float(v.max()))
                units.append(s.unit)
        if not lows:
            return (-1.0, 1.0)
        lo, hi = min(lows), max(highs)
        span = hi - lo
        least = minimum_span(units, max(abs(lo), abs(hi)))
        if span < least:
            # Flat, or rounding noise (a settled joint angle of 1.2 rad ± 1e-9, a torque
            # of ±4e-12 N·m at rest): not worth the whole height, so drawn as flat as it is.
            middle = 0.5 * (lo + hi)
            lo, hi, span = middle - 0.5 * least, middle + 0.5 * least, least
        return (lo - 0.08 * span, hi + 0.08 * span)

    # -- drawing -------------------------------------------------------------------
    def paintEvent(self, event: QPaintEvent) -> None:
        """Draw frame, grid, ticks, lines, cursor and legend."""
        painter = QPainter(self)
        try:
            self.paint(painter, QRectF(self.rect()))
        finally:
            painter.end()

    def align_with(self, plots: Sequence[ChannelPlot]) -> None:
        """Draw the data area's left edge where the widest y labels of ``plots`` (a column
        of plots this one is part of) need it, so one time is at one x in all of them."""
        self._column = list(plots)
        self.update()

    def _tick_font(self, base: QFont) -> QFont:
        font = QFont(base)
        font.setPointSizeF(7.5)
        return font

    def _axes(self, rect: QRectF, font: QFont) -> _Axes:
        """Where the header, the data area and the y ticks go in ``rect`` (tick font
        ``font``)."""
        metrics = QFontMetricsF(font)
        y0, y1 = self.y_range()
        # The legend sits in the header next to the title, never over the data.
        header = self._legend_layout(font, rect, self._legend(), metrics)
        rows = 1 + max((row for row, _ in header), default=0)
        top = rect.top() + rows * metrics.lineSpacing() + 6
        height = rect.bottom() - metrics.height() - 8 - top
        # Only as many y ticks as leave half a line between their labels (a short plot
        # printed five labels over each other), and at least two (a span of 90–960 mm
        # got one label, 500, and no scale at all).
        y0, y1, y_ticks, y_step = y_axis(
            y0, y1, height, 1.6 * metrics.height(), fixed=self._y_limits is not None
        )
        label_width = max(
            (metrics.horizontalAdvance(_fmt(v, y_step)) for v in y_ticks), default=20.0
        )
        return _Axes(header, top, height, y0, y1, y_ticks, y_step, label_width)

    def _column_label_width(self, own: float) -> float:
        """The widest y labels of the plots aligned with this one (`align_with`)."""
        width = own
        for other in self._column:
            if other is not self and other.isVisible():
                font = other._tick_font(other.font())
                width = max(width, other._axes(QRectF(other.rect()), font).label_width)
        for other in self._column:
            if other is not self and other._label_width_used != width:
                other.update()  # it draws with another left edge: redraw it aligned
        return width

    def paint(self, painter: QPainter, rect: QRectF) -> None:
        """Draw the plot into ``rect`` of any painter (also used for offscreen export)."""
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        painter.fillRect(rect, QColor("#ffffff"))
        font = self._tick_font(painter.font())
        painter.setFont(font)
        metrics = QFontMetricsF(font)
        x0, x1 = self.x_range()
        axes = self._axes(rect, font)
        header, top, height = axes.header, axes.top, axes.height
        y0, y1, y_ticks, y_step = axes.y0, axes.y1, axes.y_ticks, axes.y_step
        label_width = self._column_label_width(axes.label_width)
        self._label_width_used = label_width
        plot = QRectF(rect.left() + label_width + 10, top, rect.width() - label_width - 18, height)
        self.painted_y_labels = []
        self.painted_x_labels = []
        if plot.width() < 20 or plot.height() < 20:
            return

        def sx(t: FloatArray | float) -> FloatArray | float:
            return plot.left() + (np.asarray(t) - x0) / (x1 - x0) * plot.width()

        def sy(v: FloatArray | float) -> FloatArray | float:
            return plot.bottom() - (np.asarray(v) - y0) / (y1 - y0) * plot.height()

        grid = QPen(QColor("#eceff3"), 1.0)
        text = QColor("#5f6672")
        for v in y_ticks:
            y = float(sy(v))
            painter.setPen(grid)
            painter.drawLine(QPointF(plot.left(), y), QPointF(plot.right(), y))
            painter.setPen(text)
            label = _fmt(v, y_step)
            self.painted_y_labels.append((y, label))
            painter.drawText(
                QPointF(
                    plot.left() - 5 - metrics.horizontalAdvance(label), y + metrics.ascent() / 2 - 1
                ),
                label,
            )
        # About one time label every 70 px, and at least two clear of the unit "s" (a
        # narrow plot of 10 s labelled only "0": its step, 10, fell under the unit).
        unit_room = metrics.horizontalAdvance(" s") + metrics.horizontalAdvance("88.8") / 2
        room = plot.width() - unit_room
        spacing = metrics.horizontalAdvance(f"-{max(abs(x0), abs(x1)):.2f}") + 8
        _, _, _, x_step = y_axis(
            x0,
            x0 + (x1 - x0) * max(room, 1.0) / plot.width(),
            max(room, 1.0),
            spacing,
            fixed=True,
            most=max(2, int(plot.width() / 70)),
        )
        for tick in _ticks(x0, x1, x_step):
            x = float(sx(tick))
            painter.setPen(grid)
            painter.drawLine(QPointF(x, plot.top()), QPointF(x, plot.bottom()))
            painter.setPen(text)
            label = _fmt(tick, x_step)
            half = metrics.horizontalAdvance(label) / 2
            if x + half < plot.right() - metrics.horizontalAdvance(" s"):  # keep clear of the unit
                painter.drawText(QPointF(x - half, rect.bottom() - 4), label)
                self.painted_x_labels.append((x, label))
        painter.drawText(
            QPointF(plot.right() - metrics.horizontalAdvance("s"), rect.bottom() - 4), "s"
        )
        if y0 < 0 < y1:
            painter.setPen(QPen(QColor("#b9c0ca"), 1.0))
            painter.drawLine(
                QPointF(plot.left(), float(sy(0.0))), QPointF(plot.right(), float(sy(0.0)))
            )
        painter.setPen(QPen(QColor("#c4cad3"), 1.0))
        painter.setBrush(Qt.BrushStyle.NoBrush)
        painter.drawRect(plot)

        painter.save()
        painter.setClipRect(plot.adjusted(-1, -1, 1, 1))
        color_index = 0
        for s in self._series.values():
            for column in range(s.columns):
                color = QColor(SERIES_COLORS[color_index % len(SERIES_COLORS)])
                color_index += 1
                mask = (s.t >= x0 - 1e-12) & (s.t <= x1 + 1e-12)
                if not np.any(mask):
                    continue
                # ~2 points a pixel is plenty: each pixel's lowest and highest sample, so
                # a peak a few samples wide is drawn at its height (every k-th sample
                # could step over it).
                times, values = envelope(s.t[mask], s.values[mask, column], int(plot.width()))
                px = np.asarray(sx(times))
                py = np.asarray(sy(np.clip(values, y0 - 1e6, y1 + 1e6)))
                finite = np.isfinite(py)
                pen = QPen(color, 1.6)
                pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
                painter.setPen(pen)
                painter.drawPolyline(
                    QPolygonF([QPointF(a, b) for a, b in zip(px[finite], py[finite], strict=True)])
                )
        if self._marker is not None and x0 <= self._marker[0] <= x1:
            painter.setPen(QPen(QColor("#7a8291"), 1.2, Qt.PenStyle.DashDotLine))
            x = round(float(sx(self._marker[0]))) + 0.5
            painter.drawLine(QPointF(x, plot.top()), QPointF(x, plot.bottom()))
            painter.setPen(QColor("#5f6672"))
            label = self._marker[1]
            width = metrics.horizontalAdvance(label)
            # Right of the line, or left of it when it would run off the plot.
            lx = x + 3 if x + 3 + width <= plot.right() - 2 else x - 3 - width
            painter.drawText(QPointF(lx, plot.top() + metrics.ascent() + 2), label)
        if self._cursor is not None and x0 <= self._cursor <= x1:
            painter.setPen(QPen(QColor("#d62728"), 1.2, Qt.PenStyle.DashLine))
            x = round(float(sx(self._cursor))) + 0.5  # on a pixel centre: a crisp line
            painter.drawLine(QPointF(x, plot.top()), QPointF(x, plot.bottom()))
        painter.restore()

        painter.setPen(QColor("#222222"))
        title_font = QFont(font)
        title_font.setBold(True)
        painter.setFont(title_font)
        painter.drawText(QPointF(rect.left() + 6, rect.top() + metrics.ascent() + 2), self._title)
        painter.setFont(font)
        line = metrics.lineSpacing()
        for (row, x), (entry, color) in zip(header, self._legend(), strict=True):
            y = rect.top() + 2 + row * line + line / 2
            painter.setPen(QPen(color, 2.2))
            painter.drawLine(QPointF(x, y), QPointF(x + 13, y))
            painter.setPen(QColor("#333333"))
            painter.drawText(QPointF(x + 17, y + metrics.ascent() / 2 - 1), entry)

    def _legend(self) -> list[tuple[str, QColor]]:
        """(text, colour) of every line, in drawing order."""
        entries = [e for s in self._series.values() for e in s.legend_entries()]
        return [
            (text, QColor(SERIES_COLORS[i % len(SERIES_COLORS)])) for i, text in enumerate(entries)
        ]

    def _legend_layout(
        self,
        font: QFont,
        rect: QRectF,
        legend: list[tuple[str, QColor]],
        metrics: QFontMetricsF,
    ) -> list[tuple[int, float]]:
        """(row, x) of each legend entry: right of the title on the first header line,
        wrapping onto more lines (at most 3) when the plot is narrow."""
        title_font = QFont(font)
        title_font.setBold(True)
        title_end = rect.left() + 6 + QFontMetricsF(title_font).horizontalAdvance(self._title)
        row, x = 0, title_end + 14
        out = []
        for text, _ in legend:
            width = metrics.horizontalAdvance(text) + 17
            if x + width > rect.right() - 6 and x > rect.left() + 20 and row < 2:
                row, x = row + 1, rect.left() + 6
            out.append((row, x))
            x += width + 12
        return out


def _smaller_step(step: float) -> float:
    """The 1-2-5 × 10^k step below ``step`` (itself a 1-2-5 step)."""
    exponent = math.floor(math.log10(step) + 1e-9)
    mantissa = step / 10.0**exponent
    if mantissa > 4.5:
        return 2.0 * 10.0**exponent
    if mantissa > 1.5:
        return 1.0 * 10.0**exponent
    return 5.0 * 10.0 ** (exponent - 1)


def y_axis(
    lo: float, hi: float, pixels: float, spacing: float, *, fixed: bool = False, most: int = 4
) -> tuple[float, float, list[float], float]:
    """How to draw the y range ``lo``…``hi`` over ``pixels`` with tick labels at least
    ``spacing`` pixels apart: (lo, hi, ticks, step), the range possibly widened, and
    the step the labels are formatted for.

    At most ``most`` + 1 ticks (fewer when they would not be ``spacing`` apart; the time
    axis passes its own ``most``, and ``fixed``), and at least 3
    when that many fit, else 2: a 1-2-5 step smaller than the usual one when that gives
    too few ticks in the range (90–960 got only 500). When no step does (a plot a few
    labels tall), an autoscaled range (not ``fixed``) is widened to ticks of a step
    (only its two ends labelled when the middle ones would not fit)."""
    span = hi - lo
    if not (math.isfinite(lo) and math.isfinite(hi) and span > 0 and pixels > 0):
        step = nice_step(abs(span) if math.isfinite(span) and span else 1.0, 1)
        return lo, hi, (_ticks(lo, hi, step) if math.isfinite(span) else []), step
    fit = int(pixels / max(spacing, 1e-9)) + 1  # labels that fit ``spacing`` apart
    want = min(3, fit)
    step = nice_step(span, max(1, min(most, fit - 1)))
    while len(_ticks(lo, hi, step)) < want:
        smaller = _smaller_step(step)
        if smaller / span * pixels < spacing:
            break  # their labels would print over each other
        step = smaller
    ticks = _ticks(lo, hi, step)
    if len(ticks) >= min(2, fit) or fixed or fit < 2:
        return lo, hi, ticks, step
    # No step has two ticks in this range whose labels fit: widen it to ticks of one.
    step = _smaller_step(nice_step(span, 1))
    bottom, top = math.floor(lo / step) * step, math.ceil(hi / step) * step
    intervals = max(1, round((top - bottom) / step))
    if pixels / intervals >= spacing:
        return bottom, top, [bottom + k * step for k in range(intervals + 1)], step
    return bottom, top, [bottom, top], step


def _ticks(lo: float, hi: float, step: float) -> list[float]:
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    return [k * step for k in range(first, last + 1)]


def _fmt(value: float, step: float) -> str:
    if abs(value) < step * 1e-6:
        value = 0.0
    if step >= 1000 and abs(value) < 1e6:
        return f"{value:.0f}"  # "2000" reads better than "2e+03"
    if step >= 1000 or step < 1e-3:
        # Enough significant digits that neighbouring ticks read differently.
        digits = max(2, math.ceil(math.log10(max(abs(value), step) / step - 1e-9)) + 1)
        return f"{value:.{digits}g}"
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    return f"{value:.{decimals}f}"
