"""Tests of `skelarm.recording`: recording frames, the .sklog.npz format, hostile files."""

from __future__ import annotations

import datetime as dt
import io
import pickle
import tomllib
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from skelarm import recording, saving
from skelarm.model import ArmModel, Skeleton
from skelarm.recording import (
    METADATA_KEY,
    SCHEMA_VERSION,
    ChannelInfo,
    LogFormatError,
    StateLog,
)


def two_link() -> Skeleton:
    model = ArmModel.from_links(
        lengths=[0.3, 0.25],
        masses=[1.2, 0.8],
        inertias=[0.01, 0.005],
        com=[[0.15, 0.0], [0.12, 0.01]],
        limits=[[-2.0, 2.0], [-2.5, 2.5]],
        base_length=0.1,
    )
    return Skeleton(model, q=[0.3, -0.4], dq=[0.1, 0.2])


def small_log(frames: int = 5) -> StateLog:
    """A log whose values are simple functions of the frame index, known independently."""
    log = StateLog(geometry=two_link(), producer="test", extra={"seed": 7})
    log.declare("q", unit="rad", label="joint angles", columns=["q1", "q2"])
    for k in range(frames):
        log.append(time=0.01 * k, q=[k, -k], dq=[0.5 * k, 1.0], tau=[1.0, 2.0])
    return log


# --------------------------------------------------------------------------------------
# Recording and reading
# --------------------------------------------------------------------------------------
def test_channels_keep_per_frame_shapes_and_stack_frames_first() -> None:
    log = StateLog()
    for k in range(3):
        log.record({"s": k, "v": [k, k + 1, k + 2], "p": [1.0, 2.0], "m": np.full((2, 3), k)})
    assert len(log) == 3
    assert log["s"].shape == (3,)
    assert log["v"].shape == (3, 3)
    assert log["p"].shape == (3, 2)
    assert log["m"].shape == (3, 2, 3)
    assert all(log[name].dtype == np.float64 for name in log.channels)
    np.testing.assert_array_equal(log["s"], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(log["v"][2], [2.0, 3.0, 4.0])
    np.testing.assert_array_equal(log["m"][1], np.ones((2, 3)))


def test_many_frames_survive_buffer_growth() -> None:
    log = StateLog()
    for k in range(1000):
        log.append(time=k * 0.5, q=[k, 2 * k])
    np.testing.assert_array_equal(log.time, np.arange(1000) * 0.5)
    np.testing.assert_array_equal(log["q"], np.column_stack([np.arange(1000), 2 * np.arange(1000)]))


def test_a_view_taken_earlier_keeps_its_values_after_more_frames() -> None:
    log = StateLog()
    log.append(x=1.0)
    early = log["x"]
    for k in range(200):
        log.append(x=float(k))
    assert early.tolist() == [1.0]
    assert len(log["x"]) == 201


def test_channel_views_are_read_only() -> None:
    log = small_log()
    with pytest.raises(ValueError, match="read-only"):
        log["q"][0, 0] = 99.0


def test_record_copies_the_values_it_is_given() -> None:
    log = StateLog()
    q = np.array([1.0, 2.0])
    log.append(q=q)
    q[0] = 50.0
    assert log["q"][0].tolist() == [1.0, 2.0]


def test_time_comes_first_then_first_recorded_order() -> None:
    log = StateLog()
    log.record({"tau": 0.0, "q": 1.0, "time": 2.0, "dq": 3.0})
    assert log.channels == ("time", "tau", "q", "dq")


@pytest.mark.parametrize(
    ("frame", "channel"),
    [
        ({"time": 1.0}, "q"),  # missing
        ({"time": 1.0, "q": [1.0, 2.0], "bogus": 3.0}, "bogus"),  # extra
        ({"time": 1.0, "bogus": [1.0, 2.0]}, "bogus"),  # one swapped for another
        ({"time": 1.0, "q": [1.0, 2.0, 3.0]}, "q"),  # wrong shape
        ({"time": 1.0, "q": 5.0}, "q"),  # scalar would broadcast silently
        ({"time": [1.0], "q": [1.0, 2.0]}, "time"),
        ({"time": "noon", "q": [1.0, 2.0]}, "time"),  # not a number
    ],
)
def test_a_bad_frame_names_the_channel_and_records_nothing(
    frame: dict[str, Any], channel: str
) -> None:
    log = StateLog()
    log.append(time=0.0, q=[7.0, 8.0])
    with pytest.raises(ValueError, match=repr(channel)):
        log.record(frame)
    assert len(log) == 1
    assert log["q"].tolist() == [[7.0, 8.0]]
    log.append(time=1.0, q=[9.0, 10.0])  # the log is still usable
    assert log["q"].tolist() == [[7.0, 8.0], [9.0, 10.0]]


def test_first_frame_must_have_channels_with_valid_names() -> None:
    log = StateLog()
    with pytest.raises(ValueError, match="at least one channel"):
        log.record({})
    with pytest.raises(ValueError, match="reserved"):
        log.record({METADATA_KEY: 1.0})
    with pytest.raises(ValueError, match="non-empty"):
        log.record({"": 1.0})
    with pytest.raises(ValueError, match="slash"):
        log.record({"a/b": 1.0})
    with pytest.raises(ValueError, match="control character"):
        log.record({"a\x00": 1.0})
    assert log.channels == ()


def test_unknown_channel_key_error_lists_available_names() -> None:
    log = small_log()
    with pytest.raises(KeyError, match="available: time, q, dq, tau"):
        log.channel("qq")
    with pytest.raises(KeyError, match="time"):
        _ = StateLog().time
    assert "q" in log
    assert "qq" not in log


def test_info_is_declared_metadata_or_empty() -> None:
    log = small_log()
    assert log.info("q") == ChannelInfo("rad", "joint angles", ("q1", "q2"))
    assert log.info("dq") == ChannelInfo()
    with pytest.raises(KeyError):
        log.info("nope")


def test_frame_returns_copies_of_one_row() -> None:
    log = small_log()
    row = log.frame(-1)
    assert set(row) == set(log.channels)
    assert row["q"].tolist() == [4.0, -4.0]
    assert row["time"].shape == ()
    row["q"][0] = 100.0
    assert log["q"][-1, 0] == 4.0
    with pytest.raises(IndexError):
        log.frame(5)


def test_created_at_defaults_to_an_iso_utc_timestamp() -> None:
    stamp = dt.datetime.fromisoformat(StateLog().created_at)
    assert stamp.utcoffset() == dt.timedelta(0)


# --------------------------------------------------------------------------------------
# Copies, comparison, rebuild
# --------------------------------------------------------------------------------------
def test_truncated_keeps_first_frames_as_an_independent_copy() -> None:
    log = small_log(5)
    short = log.truncated(3)
    assert len(short) == 3
    assert short.channels == log.channels
    np.testing.assert_array_equal(short["q"], log["q"][:3])
    assert (short.geometry, short.extra, short.producer, short.created_at) == (
        log.geometry,
        log.extra,
        log.producer,
        log.created_at,
    )
    assert short.info("q") == log.info("q")
    short.append(time=9.0, q=[9.0, 9.0], dq=[9.0, 9.0], tau=[9.0, 9.0])
    assert len(short) == 4
    assert len(log) == 5
    assert log["q"][3].tolist() == [3.0, -3.0]
    assert len(log.truncated(0)) == 0
    with pytest.raises(ValueError):
        log.truncated(6)


def test_from_channels_matches_recording_frame_by_frame() -> None:
    recorded = small_log(4)
    built = StateLog.from_channels(
        {
            "q": [[0, 0], [1, -1], [2, -2], [3, -3]],
            "time": [0.0, 0.01, 0.02, 0.03],
            "dq": [[0.0, 1.0], [0.5, 1.0], [1.0, 1.0], [1.5, 1.0]],
            "tau": np.tile([1.0, 2.0], (4, 1)),
        }
    )
    assert built.channels == recorded.channels
    assert built.channels_equal(recorded)


def test_from_channels_rejects_unequal_frame_counts_and_scalars() -> None:
    with pytest.raises(ValueError, match="unequal frame counts"):
        StateLog.from_channels({"time": [0.0, 1.0], "q": [[0.0, 0.0]]})
    with pytest.raises(ValueError, match="leading frame axis"):
        StateLog.from_channels({"time": 1.0})


def test_channels_equal_is_bitwise() -> None:
    a = StateLog.from_channels({"x": [np.nan, 1.0], "y": [0.0, 2.0]})
    assert a.channels_equal(StateLog.from_channels({"x": [np.nan, 1.0], "y": [0.0, 2.0]}))
    # -0.0 == 0.0 numerically, but not bit for bit.
    assert not a.channels_equal(StateLog.from_channels({"x": [np.nan, 1.0], "y": [-0.0, 2.0]}))
    assert a.channels_equal(StateLog.from_channels({"x": [np.nan, 1.0], "y": [-0.0, 2.0]}), ["x"])
    assert not a.channels_equal(StateLog.from_channels({"x": [np.nan, 1.0]}))
    assert not a.channels_equal(StateLog.from_channels({"x": [np.nan], "y": [0.0]}))
    assert not a.channels_equal(StateLog.from_channels({"x": [np.nan, 1.0]}), ["y"])
    with pytest.raises(KeyError):
        a.channels_equal(a, ["z"])


def test_skeleton_rebuilds_the_embedded_robot() -> None:
    original = two_link()
    log = small_log()
    rebuilt = log.skeleton()
    for field in ("lengths", "masses", "inertias", "com", "limits"):
        np.testing.assert_array_equal(getattr(rebuilt.model, field), getattr(original.model, field))
    assert rebuilt.model.base_length == original.model.base_length
    np.testing.assert_array_equal(rebuilt.q, original.q)
    np.testing.assert_array_equal(rebuilt.dq, original.dq)


def test_skeleton_at_a_frame_is_posed_at_that_frame_without_clamping() -> None:
    log = small_log()
    # Frame 3 has q = (3, -3), outside the ±2 rad limit of joint 1: a log replays as recorded.
    posed = log.skeleton(3)
    assert posed.q.tolist() == [3.0, -3.0]
    assert posed.dq.tolist() == [1.5, 1.0]
    without_dq = StateLog(geometry=two_link())
    without_dq.append(q=[0.1, 0.2])
    assert without_dq.skeleton(0).dq.tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="no embedded geometry"):
        StateLog().skeleton()


# --------------------------------------------------------------------------------------
# Files: round trip
# --------------------------------------------------------------------------------------
def test_save_load_round_trips_channels_and_metadata(tmp_path: Path) -> None:
    log = small_log()
    log.extra["run"] = {"dt": 0.002, "gravity": [0.0, -9.81], "label": "reach", "on": True}
    path = log.save(tmp_path / "run.sklog.npz")
    assert path == tmp_path / "run.sklog.npz"
    loaded = StateLog.load(path)
    assert loaded.channels == log.channels
    assert len(loaded) == len(log)
    assert loaded.channels_equal(log)
    assert loaded.geometry == two_link().to_dict()
    assert loaded.extra == {
        "seed": 7,
        "run": {"dt": 0.002, "gravity": [0.0, -9.81], "label": "reach", "on": True},
    }
    assert loaded.producer == "test"
    assert loaded.created_at == log.created_at
    assert loaded.schema_version == SCHEMA_VERSION
    assert loaded.info("q") == ChannelInfo("rad", "joint angles", ("q1", "q2"))
    assert loaded.info("tau") == ChannelInfo()
    np.testing.assert_array_equal(loaded.skeleton(2).q, [2.0, -2.0])


def test_a_loaded_log_keeps_recording(tmp_path: Path) -> None:
    loaded = StateLog.load(small_log(3).save(tmp_path / "a.sklog.npz"))
    for k in range(100):
        loaded.append(time=1.0 + k, q=[0.0, 0.0], dq=[0.0, 0.0], tau=[0.0, 0.0])
    assert len(loaded) == 103
    assert loaded["q"][2].tolist() == [2.0, -2.0]


def test_empty_logs_round_trip(tmp_path: Path) -> None:
    no_channels = StateLog.load(StateLog().save(tmp_path / "none.sklog.npz"))
    assert (len(no_channels), no_channels.channels, no_channels.geometry) == (0, (), None)
    no_frames = StateLog.load(small_log().truncated(0).save(tmp_path / "zero.sklog.npz"))
    assert len(no_frames) == 0
    assert no_frames["q"].shape == (0, 2)


channel_arrays = st.integers(0, 6).flatmap(
    lambda frames: st.dictionaries(
        st.text(
            st.characters(codec="utf-8", exclude_characters="/\\"), min_size=1, max_size=8
        ).filter(lambda name: name != METADATA_KEY and name.isprintable()),
        hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=3).flatmap(
            lambda shape: hnp.arrays(np.float64, (frames, *shape))  # any float64, NaN/inf too
        ),
        max_size=4,
    )
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(channels=channel_arrays)
def test_any_float64_channels_round_trip_bit_for_bit(
    tmp_path: Path, channels: dict[str, np.ndarray]
) -> None:
    log = StateLog.from_channels(channels)
    loaded = StateLog.load(log.save(tmp_path / "h.sklog.npz"))
    assert set(loaded.channels) == set(channels)
    for name, array in channels.items():
        assert loaded[name].shape == array.shape
        assert loaded[name].tobytes() == np.ascontiguousarray(array).tobytes()


toml_scalars = (
    st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False)
    | st.booleans()
    | st.text(max_size=10)
)
toml_data = st.recursive(
    toml_scalars,
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text(min_size=1, max_size=6), inner, max_size=3)
    ),
    max_leaves=12,
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(extra=st.dictionaries(st.text(min_size=1, max_size=6), toml_data, max_size=4))
def test_any_toml_extra_round_trips(tmp_path: Path, extra: dict[str, Any]) -> None:
    log = StateLog(extra=extra)
    assert StateLog.load(log.save(tmp_path / "e.sklog.npz")).extra == extra


def test_extra_numpy_values_become_plain_data_and_none_entries_are_dropped(
    tmp_path: Path,
) -> None:
    log = StateLog(
        extra={
            "gain": np.float64(2.5),
            "count": np.int32(3),
            "flag": np.bool_(True),
            "gains": np.array([[1.0, 2.0], [3.0, 4.0]]),
            "pair": (1, 2.0),
            "missing": None,
            "nested": {"plugin_version": None, "path": Path("a/b.toml"), "nan": float("nan")},
        }
    )
    loaded = StateLog.load(log.save(tmp_path / "x.sklog.npz")).extra
    nan = loaded["nested"].pop("nan")
    assert np.isnan(nan)
    assert loaded == {
        "gain": 2.5,
        "count": 3,
        "flag": True,
        "gains": [[1.0, 2.0], [3.0, 4.0]],
        "pair": [1, 2.0],
        "nested": {"path": str(Path("a/b.toml"))},
    }
    assert type(loaded["gain"]) is float
    assert type(loaded["count"]) is int


@pytest.mark.parametrize(
    ("extra", "error", "where"),
    [
        ({"a": [1, None]}, ValueError, r"extra\.a\[1\]"),
        ({"a": {"b": object()}}, TypeError, r"extra\.a\.b"),
        ({"a": {1: 2}}, TypeError, "keys must be strings"),
        ({"a": np.array(["x"])}, TypeError, "dtype"),
    ],
)
def test_unstorable_extra_fails_before_touching_the_disk(
    tmp_path: Path, extra: dict[str, Any], error: type[Exception], where: str
) -> None:
    with pytest.raises(error, match=where):
        StateLog(extra=extra).save(tmp_path / "bad.sklog.npz")
    assert list(tmp_path.iterdir()) == []


def test_save_writes_exactly_the_given_path(tmp_path: Path) -> None:
    path = small_log().save(str(tmp_path / "run.log"))
    assert path == tmp_path / "run.log"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.log"]
    assert StateLog.load(path).channels_equal(small_log())


def test_a_log_is_readable_with_plain_numpy_as_documented(tmp_path: Path) -> None:
    path = small_log().save(tmp_path / "run.sklog.npz")
    with np.load(path, allow_pickle=False) as npz:
        meta = tomllib.loads(npz[METADATA_KEY].tobytes().decode("utf-8"))
        q = npz["q"]
    assert meta["schema_version"] == 1
    assert meta["frames"] == 5
    assert [c["name"] for c in meta["channel"]] == ["time", "q", "dq", "tau"]
    assert meta["channel"][1] == {
        "name": "q",
        "unit": "rad",
        "label": "joint angles",
        "columns": ["q1", "q2"],
        "shape": [2],
    }
    assert meta["extra"] == {"seed": 7}
    assert q.dtype == np.float64
    assert q.tolist() == [[k, -k] for k in range(5)]


# --------------------------------------------------------------------------------------
# Atomic save
# --------------------------------------------------------------------------------------
def test_a_crash_mid_save_leaves_the_old_file_and_no_temp_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    before = path.read_bytes()
    real_write_array = np.lib.format.write_array
    calls = []

    def write_then_crash(*args: Any, **kwargs: Any) -> None:
        calls.append(1)
        if len(calls) == 3:  # two members are already in the new archive
            raise KeyboardInterrupt
        real_write_array(*args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", write_then_crash)
    with pytest.raises(KeyboardInterrupt):
        small_log(5).save(path)
    assert len(calls) == 3
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.sklog.npz"]
    assert len(StateLog.load(path)) == 2


def test_a_crash_at_the_rename_leaves_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    before = path.read_bytes()

    def no_rename(src: Any, dst: Any) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(saving.os, "replace", no_rename)
    with pytest.raises(OSError, match="disk gone"):
        small_log(5).save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.sklog.npz"]


def test_saving_over_an_existing_log_replaces_it(tmp_path: Path) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    small_log(5).save(path)
    assert len(StateLog.load(path)) == 5


# --------------------------------------------------------------------------------------
# Hostile and corrupt files
# --------------------------------------------------------------------------------------
def valid_metadata(**changes: Any) -> dict[str, Any]:
    """The metadata of a 3-frame log with channels ``time`` () and ``q`` (2,)."""
    meta: dict[str, Any] = {
        "schema_version": 1,
        "producer": "hand-written",
        "created_at": "2024-01-01T00:00:00+00:00",
        "frames": 3,
        "channel": [
            {"name": "time", "unit": "s", "label": "", "columns": [], "shape": []},
            {"name": "q", "unit": "rad", "label": "", "columns": [], "shape": [2]},
        ],
        "extra": {},
    }
    meta.update(changes)
    return {key: value for key, value in meta.items() if value is not None}


def metadata_bytes(meta: dict[str, Any]) -> np.ndarray:
    return np.frombuffer(tomli_w.dumps(meta).encode("utf-8"), dtype=np.uint8)


def write_npz(path: Path, members: dict[str, Any], *, allow_pickle: bool = False) -> Path:
    """Write an archive member by member (np.savez would refuse some hostile names)."""
    with zipfile.ZipFile(path, "w") as archive:
        for name, value in members.items():
            buffer = io.BytesIO()
            np.save(buffer, value, allow_pickle=allow_pickle)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    return path


def good_members() -> dict[str, Any]:
    return {
        "time": np.array([0.0, 0.1, 0.2]),
        "q": np.zeros((3, 2)),
        METADATA_KEY: metadata_bytes(valid_metadata()),
    }


def test_the_hand_built_archive_of_the_hostile_tests_is_itself_valid(tmp_path: Path) -> None:
    log = StateLog.load(write_npz(tmp_path / "ok.sklog.npz", good_members()))
    assert log.channels == ("time", "q")
    assert log.info("time").unit == "s"
    assert log.producer == "hand-written"


def expect_log_error(path: Path, *fragments: str) -> LogFormatError:
    with pytest.raises(LogFormatError) as caught:
        StateLog.load(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: "), message
    for fragment in fragments:
        assert fragment in message, message
    return caught.value


def test_missing_file(tmp_path: Path) -> None:
    expect_log_error(tmp_path / "absent.sklog.npz", "cannot read")


def test_a_directory(tmp_path: Path) -> None:
    expect_log_error(tmp_path, "cannot read")


@pytest.mark.parametrize(
    "content",
    [b"", b"hello, this is not a log", b"PK\x03\x04garbage", bytes(range(256)) * 4],
    ids=["empty", "text", "zip-magic-then-garbage", "binary"],
)
def test_garbage_bytes(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "junk.sklog.npz"
    path.write_bytes(content)
    expect_log_error(path, "not a skelarm log")


@pytest.mark.parametrize("keep", [0.05, 0.3, 0.6, 0.95, 0.999])
def test_truncated_file(tmp_path: Path, keep: float) -> None:
    path = small_log(50).save(tmp_path / "run.sklog.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    expect_log_error(path, "not a skelarm log")


def test_flipped_byte_inside_channel_data_is_caught_by_the_checksum(tmp_path: Path) -> None:
    log = StateLog.from_channels({"x": np.linspace(1.0, 2.0, 64)})
    path = log.save(tmp_path / "run.sklog.npz")
    data = bytearray(path.read_bytes())
    at = data.index(log["x"].tobytes()) + 100
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    expect_log_error(path, "'x'", "unreadable")


def test_a_single_npy_file(tmp_path: Path) -> None:
    path = tmp_path / "array.sklog.npz"
    with path.open("wb") as stream:
        np.save(stream, np.zeros(3))
    expect_log_error(path, "single .npy")


def test_a_plain_npz_without_metadata(tmp_path: Path) -> None:
    path = tmp_path / "plain.sklog.npz"
    np.savez(path, time=np.zeros(3))
    expect_log_error(path, "no metadata")


class _Trap:
    """Unpickling this creates the file ``sentinel``: proof that code ran."""

    def __init__(self, sentinel: Path) -> None:
        self.sentinel = sentinel

    def __reduce__(self) -> Any:
        return (Path.touch, (self.sentinel,))


def test_a_pickle_file_is_refused_without_running_it(tmp_path: Path) -> None:
    sentinel = tmp_path / "pwned"
    path = tmp_path / "evil.sklog.npz"
    path.write_bytes(pickle.dumps(_Trap(sentinel)))
    expect_log_error(path, "not a skelarm log")
    assert not sentinel.exists()


def test_an_object_array_channel_is_refused_without_running_it(tmp_path: Path) -> None:
    sentinel = tmp_path / "pwned"
    members = good_members()
    members["q"] = np.array([_Trap(sentinel)] * 3, dtype=object)
    path = write_npz(tmp_path / "evil.sklog.npz", members, allow_pickle=True)
    expect_log_error(path, "'q'", "unreadable")
    assert not sentinel.exists()


def test_an_object_array_saved_by_np_savez_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "obj.sklog.npz"
    members: dict[str, Any] = {
        "time": np.array([0.0, 0.1, 0.2]),
        "q": np.array([{"a": 1}] * 3, dtype=object),
        METADATA_KEY: metadata_bytes(valid_metadata()),
    }
    np.savez(path, **members)
    expect_log_error(path, "'q'")


@pytest.mark.parametrize(
    ("metadata", "fragment"),
    [
        (np.frombuffer(b"schema_version = = 1", dtype=np.uint8), "not valid TOML"),
        (np.frombuffer(b"\xff\xfe\x00", dtype=np.uint8), "not valid TOML"),
        (np.array([1.0, 2.0]), "uint8"),
        (metadata_bytes(valid_metadata(schema_version=None)), "schema_version"),
        (metadata_bytes(valid_metadata(schema_version=0)), "schema_version"),
        (metadata_bytes(valid_metadata(schema_version="1")), "schema_version"),
        (metadata_bytes(valid_metadata(producer=None)), "'producer'"),
        (metadata_bytes(valid_metadata(created_at=None)), "'created_at'"),
        (metadata_bytes(valid_metadata(frames=None)), "'frames'"),
        (metadata_bytes(valid_metadata(frames="3")), "'frames'"),
        (metadata_bytes(valid_metadata(channel="time")), "'channel'"),
        (metadata_bytes(valid_metadata(extra=[1])), "'extra'"),
        (metadata_bytes(valid_metadata(geometry={"links": [{"length": 1.0}]})), "'geometry'"),
        (
            metadata_bytes(valid_metadata(channel=[{"name": "time", "shape": "()"}])),
            "'shape'",
        ),
        (
            metadata_bytes(valid_metadata(channel=[{"name": "time", "shape": [], "unit": 1}])),
            "unit/label",
        ),
        (metadata_bytes(valid_metadata(channel=[{"shape": []}])), "channel[0]"),
    ],
    ids=[
        "bad-toml",
        "bad-utf8",
        "not-bytes",
        "no-version",
        "version-0",
        "version-str",
        "no-producer",
        "no-created-at",
        "no-frames",
        "frames-str",
        "channel-not-tables",
        "extra-not-table",
        "geometry-incomplete",
        "shape-not-list",
        "unit-not-str",
        "channel-without-name",
    ],
)
def test_bad_metadata(tmp_path: Path, metadata: np.ndarray, fragment: str) -> None:
    members = good_members()
    members[METADATA_KEY] = metadata
    expect_log_error(write_npz(tmp_path / "m.sklog.npz", members), "not a skelarm log", fragment)


def test_a_log_from_a_newer_schema(tmp_path: Path) -> None:
    members = good_members()
    members[METADATA_KEY] = metadata_bytes(valid_metadata(schema_version=99))
    path = write_npz(tmp_path / "future.sklog.npz", members)
    error = expect_log_error(path)
    assert str(error) == (
        f"{path}: written by a newer skelarm (schema 99; this version reads up to 1)"
    )


@pytest.mark.parametrize(
    ("name", "value", "fragments"),
    [
        ("q", np.zeros((3, 2), dtype=np.int64), ("'q'", "dtype int64")),
        ("q", np.zeros((3, 2), dtype=np.complex128), ("'q'", "dtype complex128")),
        ("q", np.zeros((3, 2), dtype=np.longdouble), ("'q'", "dtype")),
        ("q", np.zeros((4, 2)), ("'q'", "4 frames", "unequal")),
        ("time", np.float64(1.0), ("'time'", "no frames")),
        ("q", np.zeros((3, 3)), ("'q'", "per-frame shape")),
    ],
)
def test_bad_channel_arrays(
    tmp_path: Path, name: str, value: np.ndarray, fragments: tuple[str, ...]
) -> None:
    members = good_members()
    members[name] = value
    expect_log_error(write_npz(tmp_path / "c.sklog.npz", members), *fragments)


def test_a_channel_named_in_the_metadata_but_absent(tmp_path: Path) -> None:
    members = good_members()
    del members["q"]
    expect_log_error(write_npz(tmp_path / "c.sklog.npz", members), "'q'", "has no array")


def test_narrow_float_channels_widen_exactly(tmp_path: Path) -> None:
    members = good_members()
    members["q"] = np.array([[0.1, 0.2]] * 3, dtype=np.float32)
    loaded = StateLog.load(write_npz(tmp_path / "f32.sklog.npz", members))
    assert loaded["q"].dtype == np.float64
    np.testing.assert_array_equal(loaded["q"], members["q"].astype(np.float64))


def test_archive_members_not_in_the_metadata_are_never_read(tmp_path: Path) -> None:
    sentinel = tmp_path / "pwned"
    members = good_members()
    members["stowaway"] = np.array([_Trap(sentinel)], dtype=object)
    loaded = StateLog.load(write_npz(tmp_path / "s.sklog.npz", members, allow_pickle=True))
    assert loaded.channels == ("time", "q")
    assert not sentinel.exists()


# --------------------------------------------------------------------------------------
# Schema migrations
# --------------------------------------------------------------------------------------
def test_older_schemas_are_upgraded_through_the_migration_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Pretend the current schema is 2, where channel ``angle`` was renamed ``q``."""
    members = good_members()
    members["angle"] = members.pop("q")
    meta = valid_metadata()
    meta["channel"][1]["name"] = "angle"
    members[METADATA_KEY] = metadata_bytes(meta)
    path = write_npz(tmp_path / "v1.sklog.npz", members)

    def rename_angle(meta: dict[str, Any], arrays: Any) -> tuple[dict[str, Any], Any]:
        for entry in meta["channel"]:
            if entry["name"] == "angle":
                entry["name"] = "q"
        renamed = {("q" if key == "angle" else key): key for key in arrays}
        return {**meta, "schema_version": 2}, {new: arrays[old] for new, old in renamed.items()}

    monkeypatch.setattr(recording, "SCHEMA_VERSION", 2)
    monkeypatch.setitem(recording.MIGRATIONS, 1, rename_angle)
    loaded = StateLog.load(path)
    assert loaded.channels == ("time", "q")
    assert loaded["q"].shape == (3, 2)
