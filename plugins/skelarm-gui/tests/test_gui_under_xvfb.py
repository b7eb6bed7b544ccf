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

    def settle(self) -> None:
        time.sleep(0.8)  # let the window redraw (what is checked is the picture, not speed)


def tip_pixel(picture: np.ndarray) -> tuple[int, int]:
    """The centre of the tip's orange disc in a window picture (x, y)."""
    mask = np.all(picture == TIP_RGB, axis=2)
    mask[:, picture.shape[1] * 2 // 3 :] = False  # the arm view is on the left
    ys, xs = np.nonzero(mask)
    assert len(xs) > 20, "no tip drawn in the window"
    return int(np.median(xs)), int(np.median(ys))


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
        screen.settle()
        paused = screen.shot(window)
        assert len(np.unique(paused.reshape(-1, 3), axis=0)) > 100  # a real picture

        screen.key("F1")
        screen.settle()
        helped = screen.shot(window)
        assert np.mean(np.any(helped != paused, axis=2)) > 0.02  # the help panel is up
        screen.key("question")  # Shift+/ on a US keyboard: toggles the help off
        screen.settle()
        assert np.array_equal(screen.shot(window), paused)

        # Grab the tip while paused (it stays where the picture shows it), pull it 120 px
        # left and 80 px down, run with the spring pulling, let go, pause.
        x0, y0, _, _ = screen.geometry(window)
        tx, ty = tip_pixel(paused)
        screen.run("xdotool", "mousemove", "--sync", str(x0 + tx), str(y0 + ty), "mousedown", "1")
        for step in range(1, 21):
            screen.run(
                "xdotool", "mousemove", "--sync", str(x0 + tx - 6 * step), str(y0 + ty + 4 * step)
            )
        screen.settle()
        pulling = screen.shot(window)
        assert not np.array_equal(pulling, paused)  # the spring and its force are drawn
        screen.key("space")  # run: the spring pulls the arm
        screen.settle()
        running = screen.shot(window)
        assert not np.array_equal(tip_pixel(running), (tx, ty))  # the tip moved
        time.sleep(1.0)
        screen.run("xdotool", "mouseup", "1")
        time.sleep(1.0)  # ≥ 1 s of simulated time (at --speed 4): a reset keeps it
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
        screen.settle()
        assert screen.geometry(window)[2:] == (640, 420)
        small = screen.shot(window)
        assert len(np.unique(small.reshape(-1, 3), axis=0)) > 100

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
