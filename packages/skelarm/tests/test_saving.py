"""Saving never destroys a user's file: `skelarm.saving` and every command that writes.

Attacks from issue 18 item 7 and issue 14 item 6, each reproduced against the real
commands: ``--save`` onto FIFOs, device files, symlinks and a user's other files;
``export-config`` over a hand-edited scenario; the seed export script's default name
next to the log; ``kill -9`` mid-save and concurrent writers (as subprocesses);
permissions of new and replaced files.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest

from skelarm import Registry, StateLog, saving
from skelarm.saving import (
    CONFIG,
    FIGURE,
    LOG,
    TABLE,
    TEMP_MARKER,
    VIDEO,
    SaveRefusedError,
    free_path,
    save_file,
    save_text,
)
from skelarm.scenario import export_scenario_toml
from skelarm.seedcli import export_config_main
from skelarm.testing import CliResult

Cli = Callable[..., CliResult]


def small_log(frames: int = 3) -> StateLog:
    log = StateLog(producer="test")
    for i in range(frames):
        log.record({"time": 0.1 * i, "q": [float(i), 0.0]})
    return log


# -- special files ---------------------------------------------------------------------------
def test_run_save_onto_a_fifo_is_refused_and_the_fifo_stays(
    skelarm_cli: Cli, plugin_registry: Registry, scenario_file: Path, tmp_path: Path
) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = skelarm_cli("run", scenario_file, "--save", fifo, "--quiet")
    assert result.exit_code == 2
    assert f"cannot save to {fifo}: it is a FIFO (named pipe)" in result.stderr
    assert "choose another path" in result.stderr
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_symlink_to_a_device_is_refused_and_neither_link_nor_device_changes(
    tmp_path: Path,
) -> None:
    link = tmp_path / "out.sklog.npz"
    link.symlink_to("/dev/null")
    with pytest.raises(
        SaveRefusedError, match=r"/dev/null \(the target of the link .*\): it is a device file"
    ):
        small_log().save(link)
    assert link.is_symlink() and os.readlink(link) == "/dev/null"
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_device_node_at_the_path_is_refused(tmp_path: Path) -> None:
    device = tmp_path / "full"
    try:  # a /dev/full clone: the node the issue saw replaced when running as root
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except (PermissionError, OSError):
        device = Path("/dev/full")  # not root: the real one (we cannot replace it anyway)
    with pytest.raises(SaveRefusedError, match="it is a device file"):
        small_log().save(device)
    assert stat.S_ISCHR(os.lstat(device).st_mode)


def test_a_directory_and_a_dangling_link_are_refused(tmp_path: Path) -> None:
    (tmp_path / "dir").mkdir()
    with pytest.raises(SaveRefusedError, match="it is a directory"):
        small_log().save(tmp_path / "dir")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere" / "x.sklog.npz")
    with pytest.raises(SaveRefusedError, match=r"symbolic link to .* which does not exist"):
        small_log().save(dangling)
    assert dangling.is_symlink()


def test_a_symlink_to_a_log_is_followed_and_stays_a_link(tmp_path: Path) -> None:
    real = small_log(2).save(tmp_path / "real.sklog.npz")
    link = tmp_path / "latest.sklog.npz"
    link.symlink_to(real.name)
    written = small_log(5).save(link)
    assert written == real
    assert link.is_symlink()
    assert len(StateLog.load(real)) == 5


# -- only over its own kind -------------------------------------------------------------------
def test_run_save_over_a_users_other_file_is_refused_and_says_what_to_do(
    skelarm_cli: Cli, plugin_registry: Registry, scenario_file: Path, tmp_path: Path
) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    result = skelarm_cli("run", scenario_file, "--save", notes, "--quiet")
    assert result.exit_code == 2
    assert f"refusing to replace {notes}: it exists and is not a skelarm run log" in result.stderr
    assert "choose another path or remove the file first" in result.stderr
    assert notes.read_text() == "my notes\n"
    # The scenario itself is the most precious file of all.
    before = scenario_file.read_bytes()
    assert skelarm_cli("run", scenario_file, "--save", scenario_file).exit_code == 2
    assert scenario_file.read_bytes() == before


def test_a_log_replaces_a_log(tmp_path: Path) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    small_log(4).save(path)
    assert len(StateLog.load(path)) == 4


def test_force_replaces_any_regular_file(tmp_path: Path) -> None:
    other = tmp_path / "other.bin"
    other.write_bytes(b"\x00" * 10)
    small_log().save(other, force=True)
    assert len(StateLog.load(other)) == 3


@pytest.mark.parametrize(
    ("kind", "own", "foreign"),
    [
        (FIGURE, b"\x89PNG\r\n\x1a\n....", b"q,dq\n1,2\n"),
        (FIGURE, b'<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg">', b"<html>"),
        (FIGURE, b"%PDF-1.7\n", b"PK\x03\x04"),
        (VIDEO, b"GIF89a\x01\x00", b"\x89PNG\r\n\x1a\n"),
        (VIDEO, b"\x00\x00\x00\x18ftypmp42", b"hello"),
        (TABLE, b"time,q1,q2\n0.0,1.5,-2e-3\n", b"dear diary, today\nI wrote a letter\n"),
        (TABLE, b"PAR1\x15\x04", b"[skeleton]\nlink = []\n"),
    ],
)
def test_kinds_recognise_their_own_files_only(
    tmp_path: Path, kind: saving.FileKind, own: bytes, foreign: bytes
) -> None:
    mine, theirs = tmp_path / "mine", tmp_path / "theirs"
    mine.write_bytes(own)
    theirs.write_bytes(foreign)
    save_text(mine, "new", kind)
    assert mine.read_text() == "new"
    with pytest.raises(SaveRefusedError, match=f"is not a {kind.name}"):
        save_text(theirs, "new", kind)
    assert theirs.read_bytes() == foreign


def test_a_config_is_never_replaced_without_force(tmp_path: Path) -> None:
    path = tmp_path / "edited.toml"
    path.write_text("# hand edited\n")
    with pytest.raises(SaveRefusedError, match=r"remove the file first \(or pass --force\)"):
        save_text(path, "x = 1\n", CONFIG, force_hint=" (or pass --force)")
    assert path.read_text() == "# hand edited\n"


def test_export_config_refuses_an_existing_file_without_force(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    edited = tmp_path / "edited.toml"
    edited.write_text("# my careful edits\n")
    result = skelarm_cli("export-config", saved_log, "-o", edited)
    assert result.exit_code == 2
    assert "refusing to replace" in result.stderr and "--force" in result.stderr
    assert edited.read_text() == "# my careful edits\n"
    result = skelarm_cli("export-config", saved_log, "-o", edited, "--force")
    assert result.exit_code == 0, result.stderr
    assert "[[skeleton.link]]" in edited.read_text()


def test_the_export_script_never_replaces_the_file_next_to_the_log(
    plugin_registry: Registry, saved_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The seed script's default output is LOG with .toml: the user never named it.
    beside = saved_log.with_name("run.toml")
    beside.write_text("# the scenario I edited by hand\n")
    assert export_config_main([str(saved_log)]) == 0
    err = capsys.readouterr().err
    assert f"{beside} exists; writing {saved_log.with_name('run-1.toml')} instead" in err
    assert beside.read_text() == "# the scenario I edited by hand\n"
    assert "[[skeleton.link]]" in saved_log.with_name("run-1.toml").read_text()
    assert export_config_main([str(saved_log)]) == 0
    assert saved_log.with_name("run-2.toml").exists()
    # A name the user gave is theirs to replace, with --force only.
    assert export_config_main([str(saved_log), "-o", str(beside)]) == 2
    assert export_config_main([str(saved_log), "-o", str(beside), "--force"]) == 0
    assert "[[skeleton.link]]" in beside.read_text()


def test_free_path_keeps_double_suffixes(tmp_path: Path) -> None:
    path = tmp_path / "run.sklog.npz"
    assert free_path(path) == path
    path.write_bytes(b"")
    assert free_path(path) == tmp_path / "run-1.sklog.npz"


# -- permissions ------------------------------------------------------------------------------
def test_a_new_file_gets_the_umask_and_a_replaced_file_keeps_its_mode(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        new = small_log().save(tmp_path / "new.sklog.npz")
    finally:
        os.umask(old)
    assert stat.S_IMODE(new.stat().st_mode) == 0o640
    existing = small_log().save(tmp_path / "shared.sklog.npz")
    existing.chmod(0o644)
    small_log(5).save(existing)
    assert stat.S_IMODE(existing.stat().st_mode) == 0o644
    existing.chmod(0o600)
    small_log(2).save(existing)
    assert stat.S_IMODE(existing.stat().st_mode) == 0o600


def test_exported_configs_get_the_umask_not_0600(saved_log: Path, tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = export_scenario_toml(StateLog.load(saved_log), tmp_path / "e.toml")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


# -- failures leave nothing behind ----------------------------------------------------------
def test_a_failed_write_leaves_no_temporary_and_the_old_file(tmp_path: Path) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    before = path.read_bytes()

    def half_then_fail(stream: IO[bytes]) -> None:
        stream.write(b"PK\x03\x04 partial")
        raise OSError("No space left on device")

    with pytest.raises(OSError, match="No space left"):
        save_file(path, half_then_fail, LOG)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.sklog.npz"]


def test_a_failed_scenario_export_leaves_no_temporary(
    saved_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_rename(src: Any, dst: Any) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(saving.os, "replace", no_rename)
    with pytest.raises(OSError, match="disk gone"):
        export_scenario_toml(StateLog.load(saved_log), tmp_path / "out.toml")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([saved_log.name, "scenario.toml"])


_SLOW_SAVER = textwrap.dedent(
    """
    import sys, time
    from skelarm.saving import LOG, save_file

    def write(stream):
        stream.write(b"x" * 100_000)
        stream.flush()
        print("written", flush=True)
        time.sleep(600)  # killed here

    save_file(sys.argv[1], write, LOG)
    """
)


def test_kill_9_mid_save_leaves_the_old_file_and_the_next_save_cleans_the_temporary(
    tmp_path: Path,
) -> None:
    path = small_log(2).save(tmp_path / "run.sklog.npz")
    before = path.read_bytes()
    saver = subprocess.Popen(
        [sys.executable, "-c", _SLOW_SAVER, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert saver.stdout is not None and saver.stdout.readline() == "written\n"
    finally:
        saver.kill()
        saver.wait()
    temporaries = [p for p in tmp_path.iterdir() if TEMP_MARKER in p.name]
    assert len(temporaries) == 1
    assert temporaries[0].name.startswith(f".run.sklog.npz{TEMP_MARKER}{saver.pid}-")
    assert path.read_bytes() == before
    small_log(7).save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["run.sklog.npz"]
    assert len(StateLog.load(path)) == 7


_WRITER = textwrap.dedent(
    """
    import sys
    from skelarm import StateLog
    n = int(sys.argv[2])
    for round in range(5):
        log = StateLog(producer=f"writer {n}")
        for i in range(50 * (n + 1)):
            log.record({"time": 0.01 * i, "q": [float(n), float(i)]})
        log.save(sys.argv[1])
    """
)


def test_concurrent_writers_leave_one_complete_log_and_no_temporaries(tmp_path: Path) -> None:
    path = tmp_path / "shared.sklog.npz"
    writers = [
        subprocess.Popen([sys.executable, "-c", _WRITER, str(path), str(n)]) for n in range(4)
    ]
    assert [w.wait() for w in writers] == [0, 0, 0, 0]
    log = StateLog.load(path)
    n = int(log.producer.split()[1])
    assert len(log) == 50 * (n + 1)
    assert np.all(log["q"][:, 0] == n)
    assert [p.name for p in tmp_path.iterdir()] == ["shared.sklog.npz"]


# -- export-config writes TOML that reads back ------------------------------------------------
def test_export_config_with_a_newline_in_producer_writes_valid_toml(
    saved_log: Path, tmp_path: Path
) -> None:
    log = StateLog.load(saved_log)
    log.producer = 'evil\n[skeleton]\nlink = "x"'
    path = export_scenario_toml(log, tmp_path / "e.toml")
    document = tomllib.loads(path.read_text())
    assert isinstance(document["skeleton"]["link"], list)


def test_export_config_writes_datetimes_in_the_config(saved_log: Path, tmp_path: Path) -> None:
    import datetime as dt

    log = StateLog.load(saved_log)
    stamp = dt.datetime(2024, 5, 1, 12, 30, tzinfo=dt.UTC)
    log.extra["source_config"]["task"]["note_time"] = stamp
    path = export_scenario_toml(log, tmp_path / "e.toml")
    assert tomllib.loads(path.read_text())["task"]["note_time"] == stamp


# -- export-data and plot replace only their own kind ---------------------------------------
def test_export_data_replaces_a_table_and_refuses_anything_else(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    table = tmp_path / "run.csv"
    assert skelarm_cli("export-data", saved_log, "-o", table).exit_code == 0
    first = table.read_text()
    assert first.startswith("time,")
    assert skelarm_cli("export-data", saved_log, "-o", table).exit_code == 0  # a table over a table
    notes = tmp_path / "notes.csv"
    notes.write_text("dear diary, today I ran a robot\n")
    result = skelarm_cli("export-data", saved_log, "-o", notes)
    assert result.exit_code != 0
    assert "it exists and is not a data table" in result.stderr
    assert notes.read_text() == "dear diary, today I ran a robot\n"


def test_plot_replaces_a_figure_and_refuses_a_log(
    skelarm_cli: Cli, saved_log: Path, tmp_path: Path
) -> None:
    pytest.importorskip("matplotlib")
    figure = tmp_path / "run.png"
    assert skelarm_cli("plot", saved_log, "-o", figure).exit_code == 0
    assert skelarm_cli("plot", saved_log, "-o", figure).exit_code == 0  # a figure over a figure
    not_a_figure = tmp_path / "log.png"
    not_a_figure.write_bytes(saved_log.read_bytes())  # a log that happens to end in .png
    result = skelarm_cli("plot", saved_log, "-o", not_a_figure)
    assert result.exit_code != 0
    assert "it exists and is not a figure" in result.stderr
    assert not_a_figure.read_bytes() == saved_log.read_bytes()
