"""Drawing an arm and its task overlay with QPainter — no widgets, no state.

Every window of ``skelarm_gui`` (simulators, player, recorder, inspector, sandbox) and
the offscreen video/screenshot export draw through this module, so an arm looks the
same everywhere:

* `Scene` — one frame to draw: the arm polyline, COM positions, the task `Overlay`
  (targets and paths from the task plugin), an optional tip-force arrow, a trail of
  recent tip positions and HUD text lines;
* `ViewBox` — the world window (metres, y up), fitted to the arm's reach and the
  overlay; `world_to_screen` / `screen_to_world` map between it and a pixel rectangle
  keeping the aspect ratio;
* `paint_scene(painter, rect, scene, view)` draws into any QPainter;
  `render_scene(scene, view, width, height)` returns a QImage (for video export).

Example::

    scene = Scene.from_skeleton(skeleton, overlay=overlay, show_com=True)
    view = ViewBox.fit(skeleton.model, overlay)
    render_scene(scene, view, 800, 600).save("arm.png")
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray
from PySide6.QtCore import QPointF, QRectF, Qt, QTimer
from PySide6.QtGui import (
    QBrush,
    QColor,
    QFont,
    QFontMetricsF,
    QImage,
    QPainter,
    QPainterPath,
    QPen,
    QPolygonF,
)
from PySide6.QtWidgets import QApplication

from skelarm import ArmModel, Overlay, PathMarker, Skeleton, TargetMarker, console
from skelarm_gui.display import release_probe, x_display_problem, xcb_problem

__all__ = [
    "FORCE_LABEL_CLEARANCE",
    "NO_DISPLAY_MESSAGE",
    "TICK_STRIP_BOTTOM",
    "TICK_STRIP_RIGHT",
    "DisplayUnavailable",
    "Palette",
    "Scene",
    "ViewBox",
    "color_of",
    "ensure_application",
    "force_label_box",
    "hud_box",
    "label_area",
    "nice_step",
    "paint_scene",
    "render_scene",
    "require_display",
    "run_until_closed",
    "screen_to_world",
    "tick_labels",
    "world_to_screen",
    "wrapped_degrees",
]

FloatArray = NDArray[np.float64]


def _points(value: ArrayLike | None) -> FloatArray | None:
    return None if value is None else np.asarray(value, dtype=np.float64).reshape(-1, 2)


def _vector(value: ArrayLike | None) -> FloatArray | None:
    return None if value is None else np.asarray(value, dtype=np.float64).reshape(2)


@attrs.frozen
class Palette:
    """Colours and sizes of a drawing (one shared look; tweak a copy with ``attrs.evolve``)."""

    background: str = "#f7f8fa"
    grid_minor: str = "#e4e8ed"
    grid_major: str = "#c8cfd9"
    axis: str = "#9aa3b0"
    tick_text: str = "#6b7480"
    base: str = "#5b6270"
    link: str = "#2f6db5"
    link_outline: str = "#1d4a80"
    joint_fill: str = "#ffffff"
    joint_outline: str = "#1d4a80"
    tip: str = "#e08a00"
    com: str = "#222222"
    force: str = "#d62728"
    trail: str = "#e08a00"
    hud_text: str = "#222222"
    hud_background: str = "#e6ffffff"  # Qt reads 8-digit hex as #AARRGGBB
    link_width_px: float = 11.0
    joint_radius_px: float = 6.5


DEFAULT_PALETTE = Palette()


@attrs.frozen(eq=False)
class Scene:
    """One frame to draw.

    Attributes:
        points: the arm polyline (n+2, 2) in metres: origin, joints 1..n, tip
            (`Skeleton.points`); the segment origin → joint 1 is the fixed base link.
        coms: link centres of mass (n, 2), drawn when ``show_com`` is set.
        show_com: draw the COM markers.
        overlay: the task's targets and paths (`skelarm.Overlay`).
        tip_force: the user's push (2,) in N, drawn as a red arrow from ``force_point``
            (default the tip), or None.
        force_point: where the push acts (m), e.g. the grabbed point of a link; None: the tip.
        force_scale: arrow length per newton (m/N).
        drag_anchor: where the user holds the tip spring (m), drawn as a thin line to
            the tip, or None.
        trail: recent tip positions (K, 2), oldest first, drawn fading, or None.
        hud: text lines drawn in the top-left corner (another corner when that one
            would cover a target or its label; `hud_box`).
        highlight: an extra point to mark (m), e.g. an IK goal under the mouse, or None.
        limits: joint limits (n, 2) in rad, relative to the link before; each joint
            whose range is narrower than a full turn gets a thin arc showing it.
    """

    points: FloatArray = attrs.field(
        converter=lambda v: np.asarray(v, dtype=np.float64).reshape(-1, 2)
    )
    coms: FloatArray | None = attrs.field(default=None, converter=_points)
    show_com: bool = False
    overlay: Overlay = attrs.field(factory=Overlay)
    tip_force: FloatArray | None = attrs.field(default=None, converter=_vector)
    force_point: FloatArray | None = attrs.field(default=None, converter=_vector)
    force_scale: float = 0.01
    drag_anchor: FloatArray | None = attrs.field(default=None, converter=_vector)
    trail: FloatArray | None = attrs.field(default=None, converter=_points)
    hud: Sequence[str] = ()
    highlight: FloatArray | None = attrs.field(default=None, converter=_vector)
    limits: FloatArray | None = attrs.field(default=None, converter=_points)

    @classmethod
    def from_skeleton(cls, skeleton: Skeleton, **fields: object) -> Scene:
        """A scene of ``skeleton`` at its current state (with its joint limits);
        ``fields`` are the other attributes."""
        fields.setdefault("limits", skeleton.model.limits)
        return cls(points=skeleton.points, coms=skeleton.com_positions, **fields)  # type: ignore[arg-type]

    @property
    def tip(self) -> FloatArray:
        """The tip position (2,)."""
        return self.points[-1]


@attrs.frozen
class ViewBox:
    """A world window in metres (y up). `world_to_screen` keeps the aspect ratio, so the
    window actually shown is this one grown along one axis to fit the pixel rectangle."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float

    @property
    def width(self) -> float:
        """Width of the window (m)."""
        return self.xmax - self.xmin

    @property
    def height(self) -> float:
        """Height of the window (m)."""
        return self.ymax - self.ymin

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the window (m)."""
        return (0.5 * (self.xmin + self.xmax), 0.5 * (self.ymin + self.ymax))

    @classmethod
    def around(cls, points: ArrayLike, *, margin: float = 0.08) -> ViewBox:
        """The bounding box of ``points`` (K, 2), grown by ``margin`` of its size on each side."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        lo, hi = p.min(axis=0), p.max(axis=0)
        pad = margin * max(float(np.max(hi - lo)), 1e-3)
        return cls(float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad))

    @classmethod
    def fit(
        cls,
        model: ArmModel | Skeleton,
        overlay: Overlay | None = None,
        *,
        extra_points: ArrayLike | None = None,
        margin: float = 0.08,
    ) -> ViewBox:
        """A window holding every pose of the arm (the disc of its reach around joint 1,
        and the base), every overlay target ring and path, and ``extra_points`` (K, 2)."""
        arm = model.model if isinstance(model, Skeleton) else model
        b = float(arm.base_length)
        reach = arm.reach
        points = [np.array([[b - reach, -reach], [b + reach, reach], [0.0, 0.0]])]
        if overlay is not None:
            for target in overlay.targets:
                r = target.tolerance or 0.0
                x, y = target.pos
                points.append(np.array([[x - r, y - r], [x + r, y + r]]))
            points += [
                np.asarray(path.points).reshape(-1, 2) for path in overlay.paths if len(path.points)
            ]
        if extra_points is not None:
            points.append(np.asarray(extra_points, dtype=np.float64).reshape(-1, 2))
        return cls.around(np.concatenate(points), margin=margin)


def _transform(view: ViewBox, rect: QRectF) -> tuple[float, float, float, float, float]:
    """(scale px/m, world centre x, y, screen centre x, y)."""
    scale = min(rect.width() / max(view.width, 1e-12), rect.height() / max(view.height, 1e-12))
    cx, cy = view.center
    return scale, cx, cy, rect.center().x(), rect.center().y()


def world_to_screen(view: ViewBox, rect: QRectF, points: ArrayLike) -> FloatArray:
    """Pixel coordinates (..., 2) of world points (..., 2) (m, y up) in ``rect`` (y down)."""
    s, cx, cy, sx, sy = _transform(view, rect)
    p = np.asarray(points, dtype=np.float64)
    out = np.empty_like(p)
    out[..., 0] = sx + s * (p[..., 0] - cx)
    out[..., 1] = sy - s * (p[..., 1] - cy)
    return out


def screen_to_world(view: ViewBox, rect: QRectF, points: ArrayLike) -> FloatArray:
    """World points (..., 2) (m) of pixel coordinates (..., 2) in ``rect`` (inverse of `world_to_screen`)."""
    s, cx, cy, sx, sy = _transform(view, rect)
    p = np.asarray(points, dtype=np.float64)
    out = np.empty_like(p)
    out[..., 0] = cx + (p[..., 0] - sx) / s
    out[..., 1] = cy - (p[..., 1] - sy) / s
    return out


def visible_window(view: ViewBox, rect: QRectF) -> ViewBox:
    """The world window actually shown in ``rect`` (``view`` grown to the rect's aspect)."""
    corners = screen_to_world(
        view, rect, [[rect.left(), rect.bottom()], [rect.right(), rect.top()]]
    )
    return ViewBox(corners[0, 0], corners[1, 0], corners[0, 1], corners[1, 1])


def nice_step(span: float, target_lines: int = 8) -> float:
    """A 1-2-5 × 10^k grid spacing giving about ``target_lines`` lines over ``span``."""
    raw = max(span, 1e-12) / max(target_lines, 1)
    exponent = math.floor(math.log10(raw))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        step = mantissa * 10.0**exponent
        if step >= raw:
            return step
    return 10.0 ** (exponent + 1)  # pragma: no cover - the loop always returns


def wrapped_degrees(angles: ArrayLike) -> FloatArray:
    """Angles (rad) as degrees in (−180, 180], as a user reads them."""
    a = np.asarray(angles, dtype=np.float64)
    d = np.rad2deg(np.arctan2(np.sin(a), np.cos(a)))
    return np.where(d <= -180.0, d + 360.0, d)


def color_of(name: str | None, fallback: str = "purple") -> QColor:
    """A QColor from a config colour (SVG name or #hex); unknown names give ``fallback``."""
    color = QColor(name) if name else QColor()
    return color if color.isValid() else QColor(fallback)


def _qpoints(points: Iterable[Any]) -> list[QPointF]:
    return [QPointF(float(x), float(y)) for x, y in points]


def _tick_label(value: float, step: float) -> str:
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    return f"{value:.{decimals}f}"


def _paint_grid(painter: QPainter, rect: QRectF, view: ViewBox, palette: Palette) -> None:
    shown = visible_window(view, rect)
    step = nice_step(max(shown.width, shown.height), 16)
    # Major lines at round values: 5 minor steps of 1 or 2 (×10^k), 2 steps of 5.
    mantissa = round(step / 10.0 ** math.floor(math.log10(step) + 1e-9))
    major = step * (2.0 if mantissa == 5 else 5.0)
    font = QFont(painter.font())
    font.setPointSizeF(7.5)
    painter.setFont(font)
    metrics = QFontMetricsF(font)

    def lines(lo: float, hi: float, spacing: float) -> np.ndarray:
        return np.arange(math.ceil(lo / spacing), math.floor(hi / spacing) + 1) * spacing

    for spacing, color in ((step, palette.grid_minor), (major, palette.grid_major)):
        painter.setPen(QPen(QColor(color), 1.0))
        for x in lines(shown.xmin, shown.xmax, spacing):
            sx = world_to_screen(view, rect, [x, 0.0])[0]
            painter.drawLine(QPointF(sx, rect.top()), QPointF(sx, rect.bottom()))
        for y in lines(shown.ymin, shown.ymax, spacing):
            sy = world_to_screen(view, rect, [0.0, y])[1]
            painter.drawLine(QPointF(rect.left(), sy), QPointF(rect.right(), sy))
    # Axes through the origin, then tick labels along the bottom and left edges.
    painter.setPen(QPen(QColor(palette.axis), 1.2))
    ox, oy = world_to_screen(view, rect, [0.0, 0.0])
    if rect.left() <= ox <= rect.right():
        painter.drawLine(QPointF(ox, rect.top()), QPointF(ox, rect.bottom()))
    if rect.top() <= oy <= rect.bottom():
        painter.drawLine(QPointF(rect.left(), oy), QPointF(rect.right(), oy))
    painter.setPen(QColor(palette.tick_text))
    for at, text in tick_labels(rect, view, metrics):
        if text == "m":
            painter.drawText(at, text)
        else:
            _label(painter, at, text, metrics, palette)


TICK_STRIP_RIGHT = 40.0
"""Pixels along the view's right edge that hold the metre grid's y tick labels."""
TICK_STRIP_BOTTOM = 22.0
"""Pixels along the view's bottom edge that hold its x tick labels (and the unit)."""


def tick_labels(
    rect: QRectF, view: ViewBox, metrics: QFontMetricsF | None = None
) -> list[tuple[QPointF, str]]:
    """The metre grid's tick labels: (baseline start, text), the x ones along the bottom
    edge, the y ones along the right edge (the left corners belong to the HUD), and the
    unit "m" in the bottom-right corner; all within `TICK_STRIP_BOTTOM` /
    `TICK_STRIP_RIGHT` of the edges."""
    if metrics is None:
        font = QFont()
        font.setPointSizeF(7.5)
        metrics = QFontMetricsF(font)
    shown = visible_window(view, rect)
    step = nice_step(max(shown.width, shown.height), 16)
    mantissa = round(step / 10.0 ** math.floor(math.log10(step) + 1e-9))
    major = step * (2.0 if mantissa == 5 else 5.0)

    def lines(lo: float, hi: float, spacing: float) -> np.ndarray:
        return np.arange(math.ceil(lo / spacing), math.floor(hi / spacing) + 1) * spacing

    ox = world_to_screen(view, rect, [0.0, 0.0])[0]
    pixels = world_to_screen(view, rect, [step, 0])[0] - ox
    label_step = step if pixels >= 40 else (step * 2.0 if 2 * pixels >= 40 else major)
    out: list[tuple[QPointF, str]] = []
    for x in lines(shown.xmin, shown.xmax, label_step):
        sx = world_to_screen(view, rect, [x, 0.0])[0]
        text = _tick_label(x, label_step)
        w = metrics.horizontalAdvance(text)
        if rect.left() + 2 <= sx - w / 2 and sx + w / 2 <= rect.right() - 30:
            out.append((QPointF(sx - w / 2, rect.bottom() - 4), text))
    for y in lines(shown.ymin, shown.ymax, label_step):
        sy = world_to_screen(view, rect, [0.0, y])[1]
        if rect.top() + metrics.height() <= sy <= rect.bottom() - metrics.height() - 4:
            text = _tick_label(y, label_step)
            x = rect.right() - metrics.horizontalAdvance(text) - 4
            out.append((QPointF(x, sy + metrics.ascent() / 2 - 1), text))
    out.append((QPointF(rect.right() - metrics.horizontalAdvance("m") - 6, rect.bottom() - 4), "m"))
    return out


def label_area(rect: QRectF) -> QRectF:
    """The part of the view ``rect`` that labels drawn over the scene (a force's) stay
    in: all but the strips of the grid's tick labels (`tick_labels`)."""
    return rect.adjusted(0.0, 0.0, -TICK_STRIP_RIGHT, -TICK_STRIP_BOTTOM)


def _label(
    painter: QPainter, at: QPointF, text: str, metrics: QFontMetricsF, palette: Palette
) -> None:
    """A tick label on a patch of background, so no grid line strikes it through."""
    box = QRectF(
        at.x() - 2, at.y() - metrics.ascent(), metrics.horizontalAdvance(text) + 4, metrics.height()
    )
    painter.fillRect(box, QColor(palette.background))
    painter.drawText(at, text)


def _paint_path(painter: QPainter, rect: QRectF, view: ViewBox, path: PathMarker) -> None:
    pts = np.asarray(path.points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return
    pen = QPen(color_of(path.color, "gray"), 2.0)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
    if path.style == "dashed":
        pen.setStyle(Qt.PenStyle.DashLine)
    painter.setPen(pen)
    painter.setBrush(Qt.BrushStyle.NoBrush)
    polygon = QPolygonF(_qpoints(world_to_screen(view, rect, pts)))
    if path.closed:
        painter.drawPolygon(polygon)
    else:
        painter.drawPolyline(polygon)


def _paint_target(
    painter: QPainter, rect: QRectF, view: ViewBox, target: TargetMarker, index: int
) -> None:
    color = color_of(target.color)
    if not target.active:
        color.setAlpha(150)
    center = world_to_screen(view, rect, target.pos)
    c = QPointF(center[0], center[1])
    scale = _transform(view, rect)[0]
    radius = max(scale * (target.tolerance or 0.0), 7.0)
    pen = QPen(color, 2.2 if target.active else 1.6)
    if not target.active:
        pen.setStyle(Qt.PenStyle.DashLine)
    painter.setPen(pen)
    fill = QColor(color)
    fill.setAlpha(40 if target.active else 0)
    painter.setBrush(QBrush(fill))
    painter.drawEllipse(c, radius, radius)
    # A cross-hair marks the exact point inside the tolerance ring.
    arm = min(radius, 6.0)
    painter.setPen(QPen(color, 1.6))
    painter.drawLine(QPointF(c.x() - arm, c.y()), QPointF(c.x() + arm, c.y()))
    painter.drawLine(QPointF(c.x(), c.y() - arm), QPointF(c.x(), c.y() + arm))


def _paint_target_label(
    painter: QPainter,
    rect: QRectF,
    view: ViewBox,
    target: TargetMarker,
    index: int,
    avoid: FloatArray | None = None,
) -> None:
    # Drawn after the arm (see `paint_scene`): a link over the ring must not hide it.
    label = target.label or (str(index + 1) if index >= 0 else None)
    if label:
        color = color_of(target.color)
        if not target.active:
            color.setAlpha(150)
        center = world_to_screen(view, rect, target.pos)
        c = QPointF(center[0], center[1])
        radius = max(_transform(view, rect)[0] * (target.tolerance or 0.0), 7.0)
        font = QFont(painter.font())
        font.setPointSizeF(8.5)
        font.setBold(target.active)
        painter.setFont(font)
        painter.setPen(color.darker(130))
        metrics = QFontMetricsF(font)
        w, h = metrics.horizontalAdvance(label), metrics.ascent()
        # Of the four diagonal spots around the ring, the one farthest from the paths
        # and the arm (``avoid``, pixels): the label never sits on the planned path.
        d = radius * 0.72
        spots = [
            QPointF(c.x() + d + 4, c.y() - d - 3),
            QPointF(c.x() - d - 4 - w, c.y() - d - 3),
            QPointF(c.x() + d + 4, c.y() + d + h + 1),
            QPointF(c.x() - d - 4 - w, c.y() + d + h + 1),
        ]
        best = spots[0]
        if avoid is not None and len(avoid):

            def clearance(p: QPointF) -> float:
                centre = np.array([p.x() + w / 2, p.y() - h / 2])
                return float(np.min(np.hypot(*(avoid - centre).T)))

            best = max(spots, key=clearance)
        painter.drawText(best, label)


def _paint_arm(
    painter: QPainter, rect: QRectF, view: ViewBox, scene: Scene, palette: Palette
) -> None:
    pts = world_to_screen(view, rect, scene.points)
    qp = _qpoints(pts)
    width = palette.link_width_px
    # The base: a hatched ground block under the origin and the fixed base link.
    base_w, base_h = 2.6 * width, 1.2 * width
    origin = qp[0]
    painter.setPen(QPen(QColor(palette.base), 1.5))
    painter.setBrush(QBrush(QColor(palette.base).lighter(175)))
    block = QRectF(origin.x() - base_w / 2, origin.y() + width * 0.35, base_w, base_h)
    painter.drawRoundedRect(block, 2.5, 2.5)
    painter.setBrush(QBrush(QColor(palette.base), Qt.BrushStyle.BDiagPattern))
    painter.drawRect(QRectF(block.left() - 4, block.bottom(), base_w + 8, 0.6 * width))
    painter.setBrush(QBrush(QColor(palette.base)))
    painter.drawEllipse(origin, width * 0.55, width * 0.55)
    if np.hypot(*(pts[1] - pts[0])) > 0.5:
        pen = QPen(QColor(palette.base), width, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap)
        painter.setPen(pen)
        painter.drawLine(qp[0], qp[1])
    # Links: an outline stroke under a lighter fill stroke reads as a solid bar.
    links = QPainterPath(qp[1])
    for p in qp[2:]:
        links.lineTo(p)
    painter.setBrush(Qt.BrushStyle.NoBrush)
    for color, w in ((palette.link_outline, width + 2.5), (palette.link, width)):
        pen = QPen(
            QColor(color),
            w,
            Qt.PenStyle.SolidLine,
            Qt.PenCapStyle.RoundCap,
            Qt.PenJoinStyle.RoundJoin,
        )
        painter.setPen(pen)
        painter.drawPath(links)
    if scene.limits is not None:
        _paint_limits(painter, scene, pts)
    r = palette.joint_radius_px
    painter.setPen(QPen(QColor(palette.joint_outline), 2.0))
    painter.setBrush(QBrush(QColor(palette.joint_fill)))
    for p in qp[1:-1]:
        painter.drawEllipse(p, r, r)
    painter.setBrush(QBrush(QColor(palette.tip)))
    painter.setPen(QPen(QColor(palette.tip).darker(140), 1.8))
    painter.drawEllipse(qp[-1], r * 0.9, r * 0.9)
    if scene.show_com and scene.coms is not None:
        _paint_coms(painter, world_to_screen(view, rect, scene.coms), palette)


def _paint_limits(painter: QPainter, scene: Scene, pts: FloatArray) -> None:
    # Joint i's range as an arc around it, measured from the direction of the link
    # before (the x axis for joint 1); the current link direction sits inside it.
    assert scene.limits is not None
    radius = 20.0
    pen = QPen(QColor("#8a6d3b"), 1.6)
    pen.setCapStyle(Qt.PenCapStyle.FlatCap)
    for i, (lo, hi) in enumerate(scene.limits):
        if hi - lo >= 2 * math.pi - 1e-9 or i + 1 >= len(pts):
            continue
        before = scene.points[i + 1] - scene.points[i]
        base = 0.0 if np.hypot(*before) < 1e-12 else math.atan2(before[1], before[0])
        c = QPointF(*pts[i + 1])
        box = QRectF(c.x() - radius, c.y() - radius, 2 * radius, 2 * radius)
        painter.setPen(pen)
        painter.setBrush(Qt.BrushStyle.NoBrush)
        start = math.degrees(base + lo)
        painter.drawArc(box, round(start * 16), round(math.degrees(hi - lo) * 16))
        for edge in (lo, hi):  # short ticks mark the hard stops
            a = base + edge
            d = np.array([math.cos(a), -math.sin(a)])
            painter.drawLine(
                QPointF(*(pts[i + 1] + d * (radius - 4))), QPointF(*(pts[i + 1] + d * (radius + 4)))
            )


def _paint_coms(painter: QPainter, coms: FloatArray, palette: Palette) -> None:
    # The usual centre-of-mass symbol: a circle with two opposite quadrants filled.
    r = 5.0
    for x, y in coms:
        box = QRectF(x - r, y - r, 2 * r, 2 * r)
        painter.setPen(QPen(QColor(palette.com), 1.2))
        painter.setBrush(QBrush(QColor("white")))
        painter.drawEllipse(box)
        painter.setBrush(QBrush(QColor(palette.com)))
        painter.setPen(Qt.PenStyle.NoPen)
        painter.drawPie(box, 0, 90 * 16)
        painter.drawPie(box, 180 * 16, 90 * 16)


def _paint_trail(
    painter: QPainter, rect: QRectF, view: ViewBox, trail: FloatArray, palette: Palette
) -> None:
    if len(trail) < 2:
        return
    pts = _qpoints(world_to_screen(view, rect, trail))
    base = QColor(palette.trail)
    count = len(pts) - 1
    for i in range(count):
        color = QColor(base)
        color.setAlphaF(0.08 + 0.62 * (i + 1) / count)  # older segments fade out
        painter.setPen(QPen(color, 2.0, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap))
        painter.drawLine(pts[i], pts[i + 1])


def _paint_force(
    painter: QPainter,
    rect: QRectF,
    view: ViewBox,
    scene: Scene,
    palette: Palette,
    avoid: FloatArray | None = None,
) -> QRectF | None:
    """Draw the drag spring and the force arrow; returns where its label went."""
    color = QColor(palette.force)
    at = scene.tip if scene.force_point is None else scene.force_point
    tip = world_to_screen(view, rect, at)
    if scene.drag_anchor is not None:
        anchor = world_to_screen(view, rect, scene.drag_anchor)
        pen = QPen(color, 1.2, Qt.PenStyle.DotLine)
        painter.setPen(pen)
        painter.drawLine(QPointF(*tip), QPointF(*anchor))
        painter.setBrush(Qt.BrushStyle.NoBrush)
        painter.drawEllipse(QPointF(*anchor), 4.0, 4.0)
    force = scene.tip_force
    if force is None:
        return None
    magnitude = float(np.hypot(*force))
    if magnitude < 1e-9:
        return None
    end = world_to_screen(view, rect, at + force * scene.force_scale)
    vec = end - tip
    length = float(np.hypot(*vec))
    if length < 2.0:
        return None
    direction = vec / length
    normal = np.array([-direction[1], direction[0]])
    head = min(12.0, 0.45 * length)
    shaft_end = end - direction * head * 0.8
    painter.setPen(QPen(color, 3.0, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap))
    painter.drawLine(QPointF(*tip), QPointF(*shaft_end))
    painter.setPen(Qt.PenStyle.NoPen)
    painter.setBrush(QBrush(color))
    wing = head * 0.5
    painter.drawPolygon(
        QPolygonF(
            _qpoints(
                [
                    end,
                    end - direction * head + normal * wing,
                    end - direction * head - normal * wing,
                ]
            )
        )
    )
    font = QFont(painter.font())
    font.setPointSizeF(8.5)
    font.setBold(True)
    painter.setFont(font)
    painter.setPen(color.darker(120))
    text = f"{magnitude:.1f} N"
    metrics = QFontMetricsF(font)
    # Inside the view but off the grid's tick labels: an arrow pulled off the view's
    # corner printed "385.3 N" over "2.5" and "m".
    box = force_label_box(
        tip,
        end,
        metrics.horizontalAdvance(text) + 2,
        metrics.height(),
        avoid=avoid,
        bounds=label_area(rect),
    )
    painter.drawText(box, int(Qt.AlignmentFlag.AlignCenter), text)
    return box


FORCE_LABEL_CLEARANCE = 10.0
"""Pixels between the grabbed point and the nearest edge of a force's label."""


LABEL_TURNS = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)
"""Directions (degrees from the arrow's) a force's label tries around the arrow head,
in order, until one is clear of the trail, the paths and the arm."""


def force_label_box(
    tip: ArrayLike,
    end: ArrayLike,
    width: float,
    height: float,
    *,
    avoid: ArrayLike | None = None,
    bounds: QRectF | None = None,
) -> QRectF:
    """Where a force arrow from ``tip`` to ``end`` (pixels) puts its ``width`` ×
    ``height`` label: beyond the arrow head, on the side the arrow points, never over
    the arrow nor within `FORCE_LABEL_CLEARANCE` of the grabbed point (a short arrow to
    the left once printed its label over the tip). With ``avoid`` (pixels (K, 2) along
    the trail, the recorded path, the arm), the first place around the head
    (`LABEL_TURNS`) whose box holds none of them; the straight-ahead one when none is.
    With ``bounds`` (the view), only places wholly inside it (an arrow pulled to the
    view's edge printed its label half off it): the first clear one, else the first
    inside, else the straight-ahead one moved inside."""
    tip_, end_ = np.asarray(tip, dtype=np.float64), np.asarray(end, dtype=np.float64)
    vec = end_ - tip_
    length = float(np.hypot(*vec))
    direction = vec / length if length > 0 else np.array([1.0, 0.0])
    ahead = _label_box_towards(end_, direction, length, width, height)
    points = None if avoid is None else np.asarray(avoid, dtype=np.float64).reshape(-1, 2)

    def inside(box: QRectF) -> bool:
        return bounds is None or bounds.contains(box)

    def clear(box: QRectF) -> bool:
        return points is None or not _holds_any(box, points)

    if inside(ahead) and clear(ahead):
        return ahead
    shaft = tip_ + vec * np.linspace(0.0, 1.0, max(2, int(length / 3) + 2))[:, None]
    places = [ahead]
    for turn in LABEL_TURNS[1:]:
        a = math.radians(turn)
        c, s = math.cos(a), math.sin(a)
        d = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])
        box = _label_box_towards(end_, d, length, width, height)
        near = box.adjusted(
            -FORCE_LABEL_CLEARANCE,
            -FORCE_LABEL_CLEARANCE,
            FORCE_LABEL_CLEARANCE,
            FORCE_LABEL_CLEARANCE,
        )
        if near.contains(QPointF(*tip_)) or _holds_any(box, shaft):
            continue
        if inside(box) and clear(box):
            return box
        places.append(box)
    if bounds is None:
        return ahead
    for box in places:
        if inside(box):
            return box
    return _moved_inside(ahead, bounds)


def _moved_inside(box: QRectF, bounds: QRectF) -> QRectF:
    """``box`` shifted (not resized) to lie inside ``bounds`` as far as it fits."""
    dx = max(bounds.left() - box.left(), 0.0) + min(bounds.right() - box.right(), 0.0)
    dy = max(bounds.top() - box.top(), 0.0) + min(bounds.bottom() - box.bottom(), 0.0)
    return box.translated(dx, dy)


def _label_box_towards(
    end: FloatArray, direction: FloatArray, length: float, width: float, height: float
) -> QRectF:
    # The box's centre is as far along ``direction`` as the box reaches back (its
    # support in −direction), plus a gap: its nearest edge clears the head and the tip.
    reach = abs(direction[0]) * width / 2 + abs(direction[1]) * height / 2
    gap = max(6.0, FORCE_LABEL_CLEARANCE - length)
    cx, cy = end + direction * (gap + reach)
    return QRectF(cx - width / 2, cy - height / 2, width, height)


def _holds_any(box: QRectF, points: FloatArray, margin: float = 2.0) -> bool:
    """Whether any of ``points`` (pixels) lies in ``box`` grown by ``margin``."""
    if len(points) == 0:
        return False
    x, y = points[:, 0], points[:, 1]
    return bool(
        np.any(
            (x >= box.left() - margin)
            & (x <= box.right() + margin)
            & (y >= box.top() - margin)
            & (y <= box.bottom() + margin)
        )
    )


def _paint_highlight(painter: QPainter, rect: QRectF, view: ViewBox, point: FloatArray) -> None:
    x, y = world_to_screen(view, rect, point)
    pen = QPen(QColor("#d62728"), 1.5)
    painter.setPen(pen)
    painter.setBrush(Qt.BrushStyle.NoBrush)
    painter.drawEllipse(QPointF(x, y), 8.0, 8.0)
    painter.drawLine(QPointF(x - 12, y), QPointF(x + 12, y))
    painter.drawLine(QPointF(x, y - 12), QPointF(x, y + 12))


def _hud_font() -> QFont:
    font = QFont("DejaVu Sans Mono")
    font.setStyleHint(QFont.StyleHint.Monospace)
    font.setPointSizeF(8.5)
    return font


def _target_areas(rect: QRectF, view: ViewBox, scene: Scene) -> list[QRectF]:
    """Pixel squares around each target that its ring and its label may occupy."""
    scale = _transform(view, rect)[0]
    metrics = QFontMetricsF(QFont())
    areas = []
    for i, target in enumerate(scene.overlay.targets):
        x, y = world_to_screen(view, rect, target.pos)
        label = target.label or str(i + 1)
        reach = max(scale * (target.tolerance or 0.0), 7.0) + metrics.horizontalAdvance(label) + 8
        areas.append(QRectF(x - reach, y - reach, 2 * reach, 2 * reach))
    return areas


def hud_box(rect: QRectF, view: ViewBox, scene: Scene) -> QRectF | None:
    """Where the HUD goes: the top-left corner, unless that covers a target or its label;
    then the first free corner of bottom-left, top-right, bottom-right (clear of the tick
    labels), else the corner covering the least. Only the targets count (not the moving
    arm), so the HUD does not wander during a run. None without HUD lines."""
    if not scene.hud:
        return None
    metrics = QFontMetricsF(_hud_font())
    width = max(metrics.horizontalAdvance(line) for line in scene.hud) + 14
    height = metrics.lineSpacing() * len(scene.hud) + 10
    left, top = rect.left() + 8, rect.top() + 8
    right = rect.right() - TICK_STRIP_RIGHT - width  # the y tick labels are on the right edge
    bottom = rect.bottom() - TICK_STRIP_BOTTOM - height  # the x tick labels along the bottom
    corners = [
        QRectF(x, y, width, height)
        for x, y in ((left, top), (left, bottom), (right, top), (right, bottom))
        if x >= rect.left() and y >= rect.top()
    ] or [QRectF(left, top, width, height)]
    areas = _target_areas(rect, view, scene)

    def covered(box: QRectF) -> float:
        return sum(
            (box & area).width() * (box & area).height() for area in areas if box.intersects(area)
        )

    for box in corners:
        if covered(box) == 0.0:
            return box
    return min(corners, key=covered)


def _paint_hud(
    painter: QPainter, box: QRectF | None, lines: Sequence[str], palette: Palette
) -> None:
    if box is None or not lines:
        return
    painter.setFont(_hud_font())
    metrics = QFontMetricsF(painter.font())
    painter.setPen(QPen(QColor(palette.grid_major), 1.0))
    painter.setBrush(QBrush(QColor(palette.hud_background)))
    painter.drawRoundedRect(box, 5, 5)
    painter.setPen(QColor(palette.hud_text))
    y = box.top() + 5 + metrics.ascent()
    for line in lines:
        painter.drawText(QPointF(box.left() + 7, y), line)
        y += metrics.lineSpacing()


def _avoid_points(rect: QRectF, view: ViewBox, scene: Scene, *, trail: bool = False) -> FloatArray:
    """Pixels along the overlay paths and the arm (and with ``trail``, the trail),
    sampled every few pixels."""
    polylines = [np.asarray(p.points, dtype=np.float64).reshape(-1, 2) for p in scene.overlay.paths]
    polylines.append(scene.points)
    if trail and scene.trail is not None:
        polylines.append(scene.trail)
    out = []
    for line in polylines:
        if len(line) == 0:
            continue
        px = world_to_screen(view, rect, line)
        out.append(px[:1])
        for a, b in itertools.pairwise(px):
            count = max(1, int(np.hypot(*(b - a)) / 4))
            out.append(a + (b - a) * np.linspace(0, 1, count + 1)[1:, None])
    return np.concatenate(out) if out else np.empty((0, 2))


def paint_scene(
    painter: QPainter, rect: QRectF, scene: Scene, view: ViewBox, palette: Palette = DEFAULT_PALETTE
) -> dict[str, QRectF]:
    """Draw ``scene`` into ``rect`` of ``painter``: background, metre grid, overlay paths
    and targets, trail, base, links, joints, COMs, force arrow, target labels (over the
    arm, so it never hides them) and HUD (in that order). Returns where labels went
    (``"force"``: the force's, when one is drawn)."""
    painter.save()
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    painter.setRenderHint(QPainter.RenderHint.TextAntialiasing, True)
    painter.setClipRect(rect)
    painter.fillRect(rect, QColor(palette.background))
    _paint_grid(painter, rect, view, palette)
    for path in scene.overlay.paths:
        _paint_path(painter, rect, view, path)
    targets = list(scene.overlay.targets)
    # Inactive targets first, so the active ring is never hidden under a dashed one.
    order = sorted(range(len(targets)), key=lambda i: targets[i].active)
    for i in order:
        _paint_target(painter, rect, view, targets[i], i if len(targets) > 1 else -1)
    if scene.trail is not None:
        _paint_trail(painter, rect, view, scene.trail, palette)
    _paint_arm(painter, rect, view, scene, palette)
    # The force's label keeps off the trail (the recorder's recorded path is an overlay
    # path), the paths and the arm, as it keeps off the grabbed point.
    painted: dict[str, QRectF] = {}
    if scene.tip_force is not None:
        clear = _avoid_points(rect, view, scene, trail=True)
        box = _paint_force(painter, rect, view, scene, palette, clear)
        if box is not None:
            painted["force"] = box
    else:
        _paint_force(painter, rect, view, scene, palette)
    avoid = _avoid_points(rect, view, scene)
    for i in order:
        _paint_target_label(painter, rect, view, targets[i], i if len(targets) > 1 else -1, avoid)
    if scene.highlight is not None:
        _paint_highlight(painter, rect, view, scene.highlight)
    _paint_hud(painter, hud_box(rect, view, scene), list(scene.hud), palette)
    painter.restore()
    return painted


NO_DISPLAY_MESSAGE = """\
skelarm-gui: no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set).
The windows need a graphical session: run it on the desktop, or over SSH with `ssh -X`.
Without a display:
  skelarm run SCENARIO.toml                      # simulate and print the metrics
  skelarm-gui SCENARIO.toml --save run.sklog.npz # the same run, saved as a log
  skelarm-gui play run.sklog.npz --export run.mp4  # a video of a log (.mp4 or .gif)
  QT_QPA_PLATFORM=offscreen skelarm-gui ...      # the window drawn off screen"""


class DisplayUnavailable(RuntimeError):
    """No display to open a window on; the message says how to run headless."""


def require_display() -> None:
    """Raise `DisplayUnavailable` when a window could not be shown, where Qt would abort
    with a misleading "reinstall the application" message: on Linux without
    ``DISPLAY`` / ``WAYLAND_DISPLAY`` (and no ``QT_QPA_PLATFORM`` chosen), or when
    Qt's X11 plugin lacks system libraries (the message names the packages), or the X
    display set does not answer (`skelarm_gui.display`)."""
    if QApplication.instance() is not None:
        return
    if not os.environ.get("QT_QPA_PLATFORM") and (
        sys.platform.startswith("linux")
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    ):
        raise DisplayUnavailable(NO_DISPLAY_MESSAGE)
    problem = xcb_problem() or x_display_problem()
    if problem is not None:
        raise DisplayUnavailable(problem)


def ensure_application() -> QApplication:
    """The running Qt application, or a new `QApplication` (text rendering needs one,
    even offscreen; a widgets application so windows can be opened afterwards)."""
    app = QApplication.instance()
    if app is None:
        app = QApplication([])
        release_probe()  # the display check's connection, kept until Qt had its own
    return app  # type: ignore[return-value]


def run_until_closed(app: QApplication, prog: str) -> int:
    """``app.exec()``'s exit code, where a Ctrl-C in the terminal closes the windows as
    their close buttons do (asking first about a recording not yet exported) and then
    returns 130 with ``prog: interrupted`` on stderr.

    Without it Python raises KeyboardInterrupt inside whichever Qt slot runs next: a
    traceback, and the window stays open. A close that the user cancels in the dialog
    cancels the interrupt too. A Ctrl-C while a window asks (a second Ctrl-C, or one
    after Ctrl+Q opened the question) means "quit now": each window keeps its unsaved
    recording for recovery (`ViewerWindow.abandon_unsaved`, the path is printed) and
    closes without an answer.

    A SIGTERM or SIGHUP (``kill``, the terminal closed, the session ending) quits the
    same way at once, without asking: the unsaved recordings are kept for recovery
    (they were lost with the process), then ``prog: terminated`` and 128 + the signal.
    """
    interrupted = False
    closing = False
    ended_by: int | None = None

    def close_all() -> None:
        nonlocal interrupted, closing
        asking = any(getattr(w, "asking_to_close", False) for w in app.topLevelWidgets())
        if closing or asking:  # inside a window's "unsaved recording?" question
            force_close()
            return
        closing = True
        try:
            app.closeAllWindows()  # each window's closeEvent may ask, and may be refused
        finally:
            closing = False
        interrupted = not any(w.isVisible() for w in app.topLevelWidgets())

    def force_close() -> None:
        nonlocal interrupted
        interrupted = True
        for widget in app.topLevelWidgets():
            abandon = getattr(widget, "abandon_unsaved", None)
            if callable(abandon) and widget.isVisible():
                kept = abandon()
                if kept is not None:
                    print(f"{prog}: the unsaved recording is kept in {kept}", file=sys.stderr)
        app.closeAllWindows()  # closes the open dialog: the close it interrupted goes on

    def on_sigint(signum: int, frame: Any) -> None:
        QTimer.singleShot(0, close_all)  # in the event loop, not inside whatever ran

    def on_terminate(signum: int, frame: Any) -> None:
        nonlocal ended_by
        ended_by = signum
        QTimer.singleShot(0, force_close)  # no question: nobody may be there to answer

    # Python runs a signal handler only between bytecodes: while Qt waits for events
    # in C++, this timer hands control back often enough for Ctrl-C to act at once.
    wake = QTimer()
    wake.timeout.connect(lambda: None)
    wake.start(100)
    handlers: dict[int, Callable[[int, Any], None]] = {signal.SIGINT: on_sigint}
    for name in ("SIGTERM", "SIGHUP"):  # SIGHUP: not on Windows
        if hasattr(signal, name):
            handlers[getattr(signal, name)] = on_terminate
    previous: dict[int, Any] = {}
    try:
        for signum, handler in handlers.items():
            previous[signum] = signal.signal(signum, handler)
    except ValueError:  # not the main thread: the signals stay as they were
        pass
    try:
        code = int(app.exec())
    finally:
        wake.stop()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if ended_by is not None:
        print(f"{prog}: terminated ({signal.Signals(ended_by).name})", file=sys.stderr)
        return 128 + int(ended_by)
    return console.interrupted(prog) if interrupted else code


def render_scene(
    scene: Scene, view: ViewBox, width: int, height: int, palette: Palette = DEFAULT_PALETTE
) -> QImage:
    """``scene`` drawn offscreen into a ``width`` × ``height`` RGB image (video frames, screenshots)."""
    ensure_application()
    image = QImage(int(width), int(height), QImage.Format.Format_RGB32)
    image.fill(QColor(palette.background))
    painter = QPainter(image)
    try:
        paint_scene(painter, QRectF(0, 0, width, height), scene, view, palette)
    finally:
        painter.end()
    return image
