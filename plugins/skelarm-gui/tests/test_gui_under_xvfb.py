"""The simulator as a user gets it, under a real X server (Xvfb): ``skelarm-gui
examples/reach.toml`` launched as a program, driven with real key presses and a real
mouse drag (xdotool), looked at through screenshots of the screen (ImageMagick's
``import``). Issue 15: "the Xvfb-run simulator test".

What it pins: the window appears at its default size and can be made 640×420; it
draws a real picture (not blank); F1 shows the help and ? hides it; Space runs the
paused simulation; a left drag on the tip pulls it (the tip moves on the screen, and
the run's log, kept by Backspace for recovery, has the spring force pointing where
the mouse went); Ctrl+P saves a screenshot of the window; Ctrl+Q closes it (exit 0).

Skipped, saying which, when Xvfb, xdotool or ImageMagick's import is not installed
(``.ci/run`` installs them).

No step waits a fixed time for the program: each one polls the screen until what it
expects is there (`Screen.until`), for up to `PATIENCE` — a loaded machine (it once
failed at load 5, the arm not yet moved 0.8 s after Space, its first step still
running in the worker, and nothing recorded yet when Backspace came) only makes it
slower. The simulated time the reset must find recorded (≥ 1 s) is read off the live
plots: a curve drawn past their *task end* line (t = 2 s).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QImage

from skelarm import StateLog

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
TOOLS = ("Xvfb", "xdotool", "import")
TIP_RGB = (0xE0, 0x8A, 0x00)  # the tip's fill (skelarm_gui.scene.Palette.tip)
CURVE_RGB = (0x1F, 0x77, 0xB4)  # a live plot's first curve (skelarm_gui.plots)
MARKER_RGB = (0x7A, 0x82, 0x91)  # the plots' "task end" line
PATIENCE = 180.0  # s: liveness only (a program that never shows a window); never a speed bound

pytestmark = pytest.mark.skipif(
    any(shutil.which(tool) is None for tool in TOOLS),
    reason="needs "
    + ", ".join(t for t in TOOLS if shutil.which(t) is None)
    + " (apt-get install xvfb xdotool imagemagick) to drive the simulator under a real X server",
)


def wait_for(what: str, check: Callable[[], object]) -> object:
    deadline = time.monotonic() + PATIENCE
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.25)
    pytest.fail(f"gave up waiting for {what}")


@pytest.fixture
def display() -> Iterator[str]:
    """A fresh Xvfb server (1600×1000, 24 bit) on a free display number."""
    read, write = os.pipe()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    if not number:
        server.kill()
        pytest.fail("Xvfb did not start")
    try:
        yield f":{number}"
    finally:
        server.terminate()
        server.wait(30)


class Screen:
    """xdotool and import on one X display."""

    def __init__(self, display: str, folder: Path) -> None:
        self.env = {**os.environ, "DISPLAY": display}
        self.env.pop("QT_QPA_PLATFORM", None)  # the real xcb plugin, not offscreen
        self.env.pop("WAYLAND_DISPLAY", None)
        self.folder = folder
        self.shots = 0

    def run(self, *args: str) -> str:
        done = subprocess.run(args, env=self.env, capture_output=True, text=True, timeout=60)
        return done.stdout.strip()

    def window(self, name: str) -> str | None:
        found = self.run("xdotool", "search", "--onlyvisible", "--name", name).split()
        return found[0] if found else None

    def geometry(self, window: str) -> tuple[int, int, int, int]:
        values = dict(
            line.split("=")
            for line in self.run("xdotool", "getwindowgeometry", "--shell", window).split()
        )
        return int(values["X"]), int(values["Y"]), int(values["WIDTH"]), int(values["HEIGHT"])

    def shot(self, window: str) -> np.ndarray:
        """The window's pixels (H, W, 3) cut from a screenshot of the whole screen."""
        self.shots += 1
        path = self.folder / f"screen-{self.shots}.png"
        self.run("import", "-window", "root", str(path))
        image = QImage(str(path)).convertToFormat(QImage.Format.Format_RGB888)
        full = np.frombuffer(image.constBits(), np.uint8).reshape(
            image.height(), image.bytesPerLine()
        )[:, : 3 * image.width()]
        x, y, w, h = self.geometry(window)
        return full.reshape(image.height(), image.width(), 3)[y : y + h, x : x + w].copy()

    def key(self, *keys: str) -> None:
        self.run("xdotool", "key", "--delay", "60", *keys)

    def until(self, window: str, what: str, check: Callable[[np.ndarray], bool]) -> np.ndarray:
        """The window's picture once ``check(picture)`` holds (polled, up to `PATIENCE`)."""
        found = wait_for(what, lambda: [p for p in [self.shot(window)] if check(p)])
        return found[0]  # type: ignore[index]

    def still(self, window: str, what: str) -> np.ndarray:
        """The window's picture once it is a real one (not blank) and two in a row agree
        (nothing left to redraw)."""
        previous: list[np.ndarray] = []

        def same_twice(picture: np.ndarray) -> bool:
            agree = bool(previous) and np.array_equal(previous[-1], picture)
            previous[:] = [picture]
            return agree and len(np.unique(picture.reshape(-1, 3), axis=0)) > 100

        return self.until(window, what, same_twice)


def tip_pixel(picture: np.ndarray) -> tuple[int, int]:
    """The centre of the tip's orange disc in a window picture (x, y)."""
    mask = np.all(picture == TIP_RGB, axis=2)
    mask[:, picture.shape[1] * 2 // 3 :] = False  # the arm view is on the left
    ys, xs = np.nonzero(mask)
    assert len(xs) > 20, "no tip drawn in the window"
    return int(np.median(xs)), int(np.median(ys))


def plotted(picture: np.ndarray) -> np.ndarray:
    """Where the live plots (the window's right third) draw their first curve."""
    right = picture[:, picture.shape[1] * 2 // 3 :].astype(int)
    return np.abs(right - CURVE_RGB).sum(axis=2) < 60


def plotted_past_the_task_end(picture: np.ndarray) -> bool:
    """Whether the live plots show the run past its task end (t = 2 s of examples/
    reach.toml): a curve right of the dashed *task end* line within its height, or
    that line scrolled out of the plots' last 5 s."""
    curve = plotted(picture)
    if curve.sum() < 50:
        return False  # nothing plotted yet
    marker = np.all(picture[:, picture.shape[1] * 2 // 3 :] == MARKER_RGB, axis=2)
    counts = marker.sum(axis=0)
    if counts.max() < 20:
        return True
    column = int(np.argmax(counts))
    rows = np.flatnonzero(marker[:, column])
    return bool(curve[rows.min() : rows.max() + 1, column + 3 :].sum() > 10)


def test_the_simulator_under_a_real_x_server(display, tmp_path):
    screen = Screen(display, tmp_path)
    cache = tmp_path / "cache"
    app = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "skelarm_gui.cli",
            str(EXAMPLES / "reach.toml"),
            "--paused",
            "--speed",
            "4",
        ],
        cwd=tmp_path,
        env={**screen.env, "XDG_CACHE_HOME": str(cache)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        window = str(wait_for("the simulator window", lambda: screen.window("skelarm —")))
        assert screen.geometry(window)[2:] == (1180, 680)  # its default size
        screen.run("xdotool", "windowfocus", "--sync", window)
        paused = screen.still(window, "a real picture of the paused run")
        assert plotted(paused).sum() < 50  # nothing plotted before the first step

        screen.key("F1")
        # The help panel is up: a good part of the window changed.
        screen.until(
            window, "the help panel", lambda p: np.mean(np.any(p != paused, axis=2)) > 0.02
        )
        screen.key("question")  # Shift+/ on a US keyboard: toggles the help off
        screen.until(window, "the help panel gone", lambda p: np.array_equal(p, paused))

        # Grab the tip while paused (it stays where the picture shows it), pull it 120 px
        # left and 80 px down, run with the spring pulling, let go, pause.
        x0, y0, _, _ = screen.geometry(window)
        tx, ty = tip_pixel(paused)
        screen.run("xdotool", "mousemove", "--sync", str(x0 + tx), str(y0 + ty), "mousedown", "1")
        for step in range(1, 21):
            screen.run(
                "xdotool", "mousemove", "--sync", str(x0 + tx - 6 * step), str(y0 + ty + 4 * step)
            )
        # The spring and its force are drawn.
        screen.until(window, "the drag spring", lambda p: not np.array_equal(p, paused))
        screen.key("space")  # run: the spring pulls the arm (from its first step on)
        screen.until(
            window,
            "the run under way with the tip pulled",
            lambda p: plotted(p).sum() >= 50 and tip_pixel(p) != (tx, ty),
        )
        screen.run("xdotool", "mouseup", "1")
        # ≥ 1 s of simulated time recorded, so that a reset keeps it.
        screen.until(window, "the run past its task end (t > 2 s)", plotted_past_the_task_end)
        screen.key("space")  # pause
        screen.key("ctrl+p")
        wait_for("the Ctrl+P screenshot", lambda: list(tmp_path.glob("skelarm-*.png")))
        saved = QImage(str(next(tmp_path.glob("skelarm-*.png"))))
        assert (saved.width(), saved.height()) == (1180, 680)

        screen.key("BackSpace")  # reset: the unsaved recording is kept for recovery
        logs = wait_for(
            "the recording kept by the reset",
            lambda: list((cache / "skelarm-gui" / "recovered").glob("*.sklog.npz")),
        )
        log = StateLog.load(logs[0])
        force = log["f_ext"]
        pulled = np.hypot(force[:, 0], force[:, 1]) > 1.0
        assert pulled.any(), "the drag applied no force at the tip"
        # The spring pulled where the mouse went: left and down on the screen.
        mean = force[pulled].mean(axis=0)
        assert mean[0] < 0 and mean[1] < 0
        assert log.extra["run"]["interactive"]["tip_force_applied"] is True

        # The smallest size the issue asks for: every control still there, a real picture.
        screen.run("xdotool", "windowsize", "--sync", window, "640", "420")
        assert screen.geometry(window)[2:] == (640, 420)
        small = screen.still(window, "a real picture at 640×420")
        assert small.shape[:2] == (420, 640)

        screen.key("ctrl+q")
        assert app.wait(PATIENCE) == 0
    finally:
        if app.poll() is None:
            app.kill()
        _out, err = app.communicate()
    assert "Reinstalling" not in err, err


PROBE_THEN_QT = """
from skelarm_gui import display
from skelarm_gui.scene import ensure_application, require_display
require_display()
assert len(display._HELD) == 1, "the display check's connection must stay open"
app = ensure_application()
assert app.platformName() == "xcb" and not display._HELD
print("connected")
"""


def test_the_display_check_keeps_its_connection_until_qt_has_its_own(display):
    # Seen under Xvfb on a loaded machine: the check's connection, closed just before
    # Qt opened its own, made Qt's fail in about half the starts ("could not connect to
    # display", then Qt's abort asking to reinstall: exit 134).
    env = {**os.environ, "DISPLAY": display}
    env.pop("QT_QPA_PLATFORM", None)
    env.pop("WAYLAND_DISPLAY", None)
    for _ in range(3):
        done = subprocess.run(
            [sys.executable, "-c", PROBE_THEN_QT], env=env, capture_output=True, text=True
        )
        assert done.returncode == 0 and done.stdout.strip() == "connected", done.stderr


def test_a_new_window_takes_the_keys_without_a_click(display, tmp_path):
    # Seen under Xvfb (no window manager, as with xvfb-run): the window appeared but
    # nothing gave it the keyboard, so every key pressed over it was dropped until it
    # was clicked. No `xdotool windowfocus` here: the window asks for the focus itself.
    screen = Screen(display, tmp_path)
    app = subprocess.Popen(
        [sys.executable, "-m", "skelarm_gui.cli", str(EXAMPLES / "reach.toml"), "--paused"],
        cwd=tmp_path,
        env={**screen.env, "XDG_CACHE_HOME": str(tmp_path / "cache")},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        window = str(wait_for("the window", lambda: screen.window("skelarm —")))
        screen.still(window, "a real picture of the window")
        screen.key("ctrl+q")
        assert app.wait(PATIENCE) == 0
    finally:
        if app.poll() is None:
            app.kill()
        app.communicate()


def test_the_keys_come_back_after_a_dialog_without_a_click(display, tmp_path):
    # Seen under Xvfb (no window manager): after the Export… dialog, or the question
    # Ctrl+Q asks about an unsaved recording, was cancelled, the X focus stayed on the
    # dialog's gone window: Space, F1, every key did nothing until the window was clicked.
    screen = Screen(display, tmp_path)
    app = subprocess.Popen(
        [sys.executable, "-m", "skelarm_gui.cli", str(EXAMPLES / "reach.toml"), "--speed", "4"],
        cwd=tmp_path,
        env={**screen.env, "XDG_CACHE_HOME": str(tmp_path / "cache")},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        window = str(wait_for("the simulator window", lambda: screen.window("skelarm —")))
        # ≥ 1 s recorded (past the task end at t = 2 s), so that Ctrl+Q asks.
        screen.until(window, "the run past its task end (t > 2 s)", plotted_past_the_task_end)
        screen.key("space")  # pause: the pictures below hold still
        screen.key("ctrl+q")
        wait_for("the unsaved-recording question", lambda: screen.window("Unsaved recording"))
        screen.key("Escape")  # Cancel: the window stays
        wait_for("the question gone", lambda: screen.window("Unsaved recording") is None)
        before = screen.still(window, "the paused window after the question")
        screen.key("F1")  # no click, no `xdotool windowfocus`: the window has the keys
        screen.until(
            window, "the help panel", lambda p: np.mean(np.any(p != before, axis=2)) > 0.02
        )
        screen.key("Escape")  # the help goes
        screen.key("BackSpace")  # reset: the recording is kept for recovery, none unsaved
        wait_for(
            "the recording kept by the reset",
            lambda: list((tmp_path / "cache" / "skelarm-gui" / "recovered").glob("*.sklog.npz")),
        )
        screen.key("ctrl+q")  # nothing to ask about now: it closes
        assert app.wait(PATIENCE) == 0
    finally:
        if app.poll() is None:
            app.kill()
        app.communicate()
