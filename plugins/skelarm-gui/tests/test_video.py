"""Headless video export: the frame-count rule, GIF and MP4 files read back, the CLI."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest
from PySide6.QtWidgets import QApplication

from skelarm import ArmModel, Skeleton, StateLog, load_scenario, run_scenario
from skelarm_gui import player
from skelarm_gui.player_timeline import LogPlayback
from skelarm_gui.video import (
    export_video,
    gif_delays_ms,
    video_frame_count,
    video_frame_times,
)


@pytest.fixture
def reach_log_file(registry, reach_file, tmp_path):
    """0.4 s of the test reach saved as a .sklog.npz."""
    log = run_scenario(load_scenario(reach_file, registry=registry), duration=0.4)
    return log.save(tmp_path / "reach.sklog.npz")


def resting_log(seconds: float = 0.5, dt: float = 0.01) -> StateLog:
    """An arm that never moves: consecutive video frames differ only by the time shown."""
    frames = round(seconds / dt) + 1
    q = np.tile([0.3, 0.9], (frames, 1))
    model = ArmModel.from_links([0.5, 0.4], [1.0, 0.8], [0.02, 0.01])
    return StateLog.from_channels(
        {"time": np.arange(frames) * dt, "q": q}, geometry=Skeleton(model).to_dict()
    )


@pytest.mark.parametrize(
    ("duration", "fps", "speed", "frames"),
    [
        (2.0, 30, 1.0, 61),
        (2.0, 30, 2.0, 31),
        (1.0, 25, 0.5, 51),
        (0.4, 20, 1.0, 9),
        (0.0, 30, 1.0, 1),
    ],
)
def test_frame_count_is_duration_times_fps_over_speed_plus_one(duration, fps, speed, frames):
    assert video_frame_count(duration, fps, speed) == frames


def test_frame_times_run_evenly_from_the_first_to_the_last_logged_time():
    times = video_frame_times(0.5, 2.5, 30, 1.0)
    assert len(times) == 61
    assert times[0] == 0.5 and times[-1] == 2.5
    np.testing.assert_allclose(np.diff(times), 1 / 30)


def test_gif_delays_are_whole_centiseconds_adding_up_to_the_video_length():
    delays = gif_delays_ms(30, 30.0)
    assert all(d % 10 == 0 for d in delays)
    assert set(delays) <= {30, 40}
    assert sum(delays) == 1000


def test_gif_export_has_the_expected_frames_and_size(qapp, reach_log_file, tmp_path):
    out = tmp_path / "reach.gif"
    info = export_video(StateLog.load(reach_log_file), out, fps=20, size=(320, 240))
    frames = iio.imread(out, index=None)
    assert info.frames == 9  # round(0.4 s · 20 fps) + 1
    assert frames.shape[:3] == (9, 240, 320)
    assert np.any(frames[0] != frames[-1])  # the arm moved


def test_mp4_export_has_the_expected_frames_and_size(qapp, reach_log_file, tmp_path):
    out = tmp_path / "reach.mp4"
    info = export_video(StateLog.load(reach_log_file), out, fps=20, speed=2.0, size=(321, 240))
    frames = list(iio.imiter(out, plugin="FFMPEG"))
    assert info.frames == 5  # round(0.4 s · 20 fps / 2×) + 1
    assert len(frames) == 5
    assert frames[0].shape == (240, 322, 3)  # H.264 needs an even width


def test_a_still_arm_still_gets_one_gif_frame_per_video_frame(qapp, tmp_path):
    # GIF writers merge identical consecutive frames; the time readout keeps them apart.
    out = tmp_path / "still.gif"
    export_video(resting_log(0.5), out, fps=40, size=(200, 160))
    assert iio.imread(out, index=None).shape[0] == 21


def test_export_progress_reports_every_frame(qapp, tmp_path):
    calls: list[tuple[int, int]] = []
    export_video(
        resting_log(0.2),
        tmp_path / "p.gif",
        fps=10,
        size=(64, 48),
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls == [(k, 3) for k in range(1, 4)]


def test_video_frames_show_the_logged_pose_at_their_time(qapp, reach_log_file):
    log = StateLog.load(reach_log_file)
    playback = LogPlayback(log)
    np.testing.assert_array_equal(playback.scene_at(0.2).points, log.skeleton(100).points)


def test_cli_export_writes_the_file_without_opening_a_window(
    qapp, reach_log_file, tmp_path, capsys
):
    out = tmp_path / "cli.gif"
    code = player.main(
        [str(reach_log_file), "--export", str(out), "--fps", "10", "--size", "160x120"]
    )
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    assert iio.imread(out, index=None).shape[:3] == (5, 120, 160)
    assert not [w for w in QApplication.topLevelWidgets() if w.isVisible()]


def test_cli_rejects_an_unknown_video_suffix(reach_log_file, tmp_path, capsys):
    assert player.main([str(reach_log_file), "--export", str(tmp_path / "x.avi")]) == 2
    assert ".mp4 or .gif" in capsys.readouterr().err


def test_cli_reports_a_file_that_is_not_a_log_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.sklog.npz"
    bad.write_text("not a log", encoding="utf-8")
    assert player.main([str(bad), "--export", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert "bad.sklog.npz" in err and "Traceback" not in err
    assert not (tmp_path / "x.gif").exists()


def test_cli_export_into_a_missing_folder_fails_before_rendering(
    reach_log_file, tmp_path, capsys, monkeypatch
):
    rendered = []
    monkeypatch.setattr(player, "export_video", lambda *a, **k: rendered.append(a))
    out = tmp_path / "no_such_folder" / "x.gif"
    assert player.main([str(reach_log_file), "--export", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no_such_folder" in err and "does not exist" in err and "Traceback" not in err
    assert rendered == []


def test_gif_frames_are_streamed_to_the_file_not_held(qapp, tmp_path, monkeypatch):
    # Every frame must reach the file before the next one is drawn: count the frames
    # alive at once by watching the file grow while the frames are produced.
    import skelarm_gui.video as video

    out = tmp_path / "stream.gif"
    tmp = out.with_name(f".{out.name}.tmp")
    sizes: list[int] = []
    drawn: list[np.ndarray] = []
    render = video.render_video_frames

    def watched(*args, **kwargs):
        for frame in render(*args, **kwargs):
            sizes.append(tmp.stat().st_size if tmp.exists() else 0)
            drawn.append(frame)
            yield frame

    monkeypatch.setattr(video, "render_video_frames", watched)
    info = export_video(resting_log(1.0), out, fps=20, size=(64, 48))
    assert info.frames == 21
    assert sizes[2] < sizes[5] < sizes[-1]  # written as they came, not at the end
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 21 and frames.shape[1:3] == (48, 64)
    # The changed rectangles, laid over the frames before, give back every picture.
    decoded = frames[..., :3].astype(int)
    error = np.abs(decoded - np.array(drawn, dtype=int))
    assert error.max() <= 16  # palette rounding only: a misplaced rectangle would be ~100


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--fps", "100000", "--fps must be at most 120"),
        ("--fps", "0", "must be > 0"),
        ("--size", "100000x100000", "--size must be 16..4096"),
        ("--size", "8x8", "--size must be 16..4096"),
    ],
)
def test_absurd_fps_or_size_is_refused_before_anything_is_drawn(
    qapp, reach_log_file, tmp_path, capsys, flag, value, message
):
    out = tmp_path / "x.gif"
    with pytest.raises(SystemExit) as exit_info:
        player.main([str(reach_log_file), "--export", str(out), flag, value])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="fps must be > 0 and at most"):
        export_video(resting_log(), out, fps=1e6)
    with pytest.raises(ValueError, match="16…4096 pixels a side"):
        export_video(resting_log(), out, size=(50000, 50000))
