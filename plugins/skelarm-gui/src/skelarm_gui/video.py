"""Headless video export of a run log: ``skelarm-gui play LOG --export out.mp4|out.gif``.

No window is opened: every frame is drawn offscreen with `skelarm_gui.scene.render_scene`
(the player's picture: arm, task overlay, force arrow, trail, HUD) and written with
imageio-ffmpeg (MP4, H.264, the ffmpeg binary ships in the imageio-ffmpeg wheel) or
Pillow (GIF).

Frames (`video_frame_times`): a log spanning D seconds of simulated time played at
``speed`` lasts D / speed seconds of video, so at ``fps`` frames per second it gets

    N = round(D · fps / speed) + 1

frames, evenly spaced in simulated time from the log's first frame time to its last,
both included (so the video ends on the final pose). Their spacing D / (N − 1) is
speed / fps exactly whenever D · fps / speed is a whole number (a 2 s log at 30 fps
and 1× gives 61 frames, one every 1/30 s). A log of a single frame gives N = 1. The
arm pose at a frame time is interpolated between the recorded frames around it
(`LogPlayback.pose_at`).

GIF frame delays are whole centiseconds (the format's unit): the delays are chosen
so that frame k starts at round(100·k / fps) cs, which keeps the total duration
right even when 100 / fps is not whole. Players treat delays under 2 cs as 10 cs,
so GIFs above 50 fps play slowly — use MP4 for those.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TextIO

import attrs
import numpy as np
from numpy.typing import NDArray
from PySide6.QtGui import QImage

from skelarm import StateLog
from skelarm_gui.player_timeline import LogPlayback
from skelarm_gui.scene import ensure_application, render_scene

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_SIZE",
    "MAX_FPS",
    "MAX_SIDE",
    "VIDEO_SUFFIXES",
    "VideoInfo",
    "export_video",
    "gif_delays_ms",
    "image_to_array",
    "render_video_frames",
    "terminal_progress",
    "video_frame_count",
    "video_frame_times",
]

DEFAULT_FPS = 30.0
DEFAULT_SIZE = (800, 640)
MAX_FPS = 120.0
"""Highest ``--fps`` accepted (GIF players cannot show more than 50)."""
MAX_SIDE = 4096
"""Largest frame width or height (px) accepted: 4K video and then some."""
VIDEO_SUFFIXES = (".mp4", ".gif")

ProgressCallback = Callable[[int, int], None]


@attrs.frozen
class VideoInfo:
    """What `export_video` wrote: the file, its frame count, rate and length (s)."""

    path: Path
    frames: int
    fps: float
    seconds: float


def video_frame_count(duration: float, fps: float, speed: float = 1.0) -> int:
    """Frames of a video of ``duration`` s of simulated time: round(duration·fps/speed) + 1."""
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    return round(max(float(duration), 0.0) * fps / speed) + 1


def video_frame_times(
    start: float, end: float, fps: float, speed: float = 1.0
) -> NDArray[np.float64]:
    """The simulated times (s) of the video frames: `video_frame_count` of them, evenly
    spaced from ``start`` to ``end`` inclusive."""
    count = video_frame_count(end - start, fps, speed)
    if count == 1:
        return np.array([float(start)])
    return np.linspace(float(start), float(end), count)


def gif_delays_ms(count: int, fps: float) -> list[int]:
    """Per-frame GIF delays (ms, multiples of 10) so that frame k starts at round(100k/fps) cs."""
    starts = [round(100.0 * k / fps) for k in range(count + 1)]
    return [10 * max(starts[k + 1] - starts[k], 1) for k in range(count)]


def image_to_array(image: QImage) -> NDArray[np.uint8]:
    """An RGB copy (H, W, 3) uint8 of a QImage."""
    rgb = image.convertToFormat(QImage.Format.Format_RGB888)
    width, height, stride = rgb.width(), rgb.height(), rgb.bytesPerLine()
    raw = np.frombuffer(rgb.constBits(), dtype=np.uint8, count=stride * height)
    # Qt pads each line to 4 bytes: drop the padding.
    return raw.reshape(height, stride)[:, : 3 * width].reshape(height, width, 3).copy()


def _time_decimals(spacing: float) -> int:
    # Enough decimals that neighbouring frames never show the same time: GIF writers
    # merge identical consecutive frames, which would change the frame count.
    if spacing <= 0:
        return 3
    return max(3, math.ceil(-math.log10(spacing)) + 1)


def render_video_frames(
    playback: LogPlayback,
    times: NDArray[np.float64],
    *,
    size: tuple[int, int] = DEFAULT_SIZE,
    speed: float = 1.0,
    show_com: bool = False,
) -> Iterator[NDArray[np.uint8]]:
    """The video frames (H, W, 3) uint8 at ``times`` (s), drawn offscreen."""
    ensure_application()
    width, height = size
    spacing = float(np.min(np.diff(times))) if len(times) > 1 else 0.0
    decimals = _time_decimals(spacing)
    for t in times:
        hud = playback.hud_at(float(t), decimals=decimals)
        if speed != 1.0:
            hud.append(f"playback {speed:g}×")
        scene = playback.scene_at(float(t), show_com=show_com, hud=hud)
        yield image_to_array(render_scene(scene, playback.view, width, height))


def terminal_progress(label: str = "export", *, stream: TextIO | None = None) -> ProgressCallback:
    """A progress callback drawing ``label [#####-----]  42/100`` on one terminal line
    (stderr by default; nothing when that is not a terminal, except the final line)."""
    out = stream if stream is not None else sys.stderr
    interactive = bool(getattr(out, "isatty", lambda: False)())

    def show(done: int, total: int) -> None:
        if not interactive and done < total:
            return
        width = 30
        filled = round(width * done / max(total, 1))
        bar = "#" * filled + "-" * (width - filled)
        end = "\n" if done >= total else ""
        print(f"\r{label} [{bar}] {done:>{len(str(total))}}/{total}", end=end, file=out, flush=True)

    return show


def _even(value: int) -> int:
    return int(value) + int(value) % 2


def export_video(
    source: StateLog | LogPlayback,
    path: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
    show_com: bool = False,
    size: tuple[int, int] = DEFAULT_SIZE,
    progress: ProgressCallback | None = None,
) -> VideoInfo:
    """Write the run as a video at ``path`` (``.mp4`` or ``.gif``, chosen by the suffix).

    Args:
        source: the log (or a prepared `LogPlayback`).
        fps: video frames per second.
        speed: simulated seconds per video second (2 plays twice as fast).
        show_com: draw the link centres of mass.
        size: frame width and height in pixels (MP4 rounds both up to even numbers,
            as H.264 needs).
        progress: called as ``progress(done, total)`` after each frame.

    Raises:
        ValueError: an unknown suffix, fps outside (0, `MAX_FPS`], speed <= 0, or a
            side outside 16…`MAX_SIDE` px (before anything is drawn or written).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"--export needs a .mp4 or .gif file name, got {path.name!r}")
    width, height = (int(v) for v in size)
    if not (16 <= width <= MAX_SIDE and 16 <= height <= MAX_SIDE):
        raise ValueError(f"video size must be 16…{MAX_SIDE} pixels a side, got {width}×{height}")
    if not 0 < fps <= MAX_FPS:
        raise ValueError(f"fps must be > 0 and at most {MAX_FPS:g}, got {fps:g}")
    if suffix == ".mp4":
        width, height = _even(width), _even(height)
    playback = source if isinstance(source, LogPlayback) else LogPlayback(source)
    times = video_frame_times(playback.start, playback.end, fps, speed)
    frames = render_video_frames(
        playback, times, size=(width, height), speed=speed, show_com=show_com
    )
    total = len(times)
    if suffix == ".gif":
        _write_gif(path, frames, total, fps, progress)
    else:
        _write_mp4(path, frames, total, fps, progress)
    return VideoInfo(path, total, float(fps), total / float(fps))


def _reporting(
    frames: Iterator[NDArray[np.uint8]], total: int, progress: ProgressCallback | None
) -> Iterator[NDArray[np.uint8]]:
    """``frames``, calling ``progress(done, total)`` once each has been used."""
    for done, frame in enumerate(frames, start=1):
        yield frame
        if progress is not None:
            progress(done, total)


def _write_mp4(
    path: Path,
    frames: Iterator[NDArray[np.uint8]],
    total: int,
    fps: float,
    progress: ProgressCallback | None,
) -> None:
    import imageio.v2 as imageio

    writer = imageio.get_writer(
        str(path),
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",  # plays everywhere (browsers, QuickTime)
        macro_block_size=2,  # sizes are made even; no rescaling to multiples of 16
        quality=8,
        ffmpeg_log_level="error",
    )
    try:
        for frame in _reporting(frames, total, progress):
            writer.append_data(frame)
    finally:
        writer.close()


def _write_gif(
    path: Path,
    frames: Iterator[NDArray[np.uint8]],
    total: int,
    fps: float,
    progress: ProgressCallback | None,
) -> None:
    from PIL import GifImagePlugin, Image

    # Streamed: each frame is encoded and written as it comes, so memory holds one
    # frame and the previous one whatever the length (Pillow's save_all keeps every
    # frame). Like Pillow's optimiser, a frame stores only the rectangle that changed
    # since the previous one (disposal 1 keeps the rest); each rectangle gets its own
    # palette (fast octree, no dithering: flat colours stay flat).
    delays = gif_delays_ms(total, fps)
    tmp = path.with_name(f".{path.name}.tmp")
    previous: NDArray[np.uint8] | None = None
    try:
        with tmp.open("wb") as out:
            for k, frame in enumerate(_reporting(frames, total, progress)):
                if previous is None:
                    x0, y0, crop = 0, 0, frame
                    head = _quantized(Image.fromarray(frame))
                    header, _ = GifImagePlugin.getheader(head, info={"loop": 0})
                    for chunk in header:
                        out.write(chunk)
                else:
                    x0, y0, crop = _changed(previous, frame)
                image = _quantized(Image.fromarray(np.ascontiguousarray(crop)))
                for chunk in GifImagePlugin.getdata(
                    image,
                    offset=(x0, y0),
                    duration=delays[k],
                    disposal=1,
                    include_color_table=True,
                ):
                    out.write(chunk)
                previous = frame
            out.write(b";")  # the GIF trailer
        tmp.replace(path)  # a half-written GIF never replaces a good one
    finally:
        tmp.unlink(missing_ok=True)


def _quantized(image: Any) -> Any:
    from PIL import Image

    return image.quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def _changed(
    previous: NDArray[np.uint8], frame: NDArray[np.uint8]
) -> tuple[int, int, NDArray[np.uint8]]:
    """(x, y, crop): the smallest rectangle of ``frame`` that differs from ``previous``
    (one pixel when nothing changed: a GIF frame cannot be empty)."""
    diff = np.any(previous != frame, axis=2)
    rows, cols = np.flatnonzero(diff.any(axis=1)), np.flatnonzero(diff.any(axis=0))
    if rows.size == 0:
        return 0, 0, frame[:1, :1]
    top, bottom, left, right = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    return int(left), int(top), frame[top:bottom, left:right]
