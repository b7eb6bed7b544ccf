"""``skelarm study``: dry run, results files, logs that re-run, plots, errors."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from skelarm.testing import RegistryFactory
from skelarm_study import read_table
from skelarm_study.cli import StudyProgress
from skelarm_study.plot import plot_study

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
ISSUE_STUDY = """\
scenario = "reach.toml"
[grid]
"controller.kp" = [100.0, 200.0]
"task.target.pos" = [[0.55, 1.21], [0.5, 1.0]]
"""


@pytest.fixture
def cli(skelarm_registry: RegistryFactory, skelarm_cli: Any) -> Any:
    skelarm_registry("tasks_reaching", "ctrl_classic", "study")
    return skelarm_cli


@pytest.fixture
def example(tmp_path: Path) -> Path:
    """The issue's study file, verbatim, beside a copy of reach.toml shortened to 0.2 s."""
    text = (EXAMPLES / "reach.toml").read_text().replace("duration = 2.0 ", "duration = 0.2 ")
    (tmp_path / "reach.toml").write_text(text)
    (tmp_path / "study.toml").write_text(ISSUE_STUDY)
    return tmp_path / "study.toml"


def test_dry_run_lists_the_four_runs_of_the_example(cli: Any, example: Path) -> None:
    result = cli("study", example, "--dry-run")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].endswith("study.toml: 4 run(s)")
    assert lines[1] == "varied: controller.kp, task.target.pos ([grid])"
    assert "controller.kp" in lines[2] and "task.target.pos" in lines[2]
    assert [line.split()[0] for line in lines[3:]] == ["0", "1", "2", "3"]


def _sweep(example: Path, values: int, repeats: int = 1) -> Path:
    """A study of ``values`` gains × ``repeats`` beside the example's reach."""
    kps = ", ".join(str(100.0 + i) for i in range(values))
    path = example.with_name(f"sweep{values}x{repeats}.toml")
    path.write_text(
        f'scenario = "reach.toml"\nrepeats = {repeats}\n[grid]\n"controller.kp" = [{kps}]\n'
    )
    return path


def test_dry_run_of_a_big_study_lists_its_first_and_last_runs(cli: Any, example: Path) -> None:
    # Up to 50 runs: every one.
    result = cli("study", _sweep(example, 25, repeats=2), "--dry-run")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[1] == "varied: controller.kp ([grid]); each variant 2 times (repeats = 2)"
    assert [line.split()[0] for line in lines[3:]] == [str(run) for run in range(50)]
    # More: the first and last ten, and a line saying what is left out and how to see it.
    big = _sweep(example, 51)
    result = cli("study", big, "--dry-run")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].endswith("sweep51x1.toml: 51 run(s)")
    runs = [line.split()[0] for line in lines[3:-1]]
    assert runs == [*map(str, range(10)), "…", *map(str, range(41, 51))]
    assert lines[-1] == (
        "… 31 of 51 runs not shown (runs 10-40): --dry-run --all lists every run "
        "(pipe it to a pager or a file)"
    )
    # --all: every run; without --dry-run it is a usage error.
    result = cli("study", big, "--dry-run", "--all")
    assert result.exit_code == 0, result.stderr
    assert [line.split()[0] for line in result.stdout.splitlines()[3:]] == [
        str(run) for run in range(51)
    ]
    result = cli("study", big, "--all")
    assert result.exit_code == 2 and "--all needs --dry-run" in result.stderr
    assert result.stdout == ""


def _grid(example: Path, name: str, kps: list[float]) -> Path:
    """A study of the gains ``kps`` x 20 kd x 3 masses beside the example's reach."""
    path = example.with_name(name)
    kds = ", ".join(str(10.0 + i) for i in range(20))
    path.write_text(
        f'scenario = "reach.toml"\n[grid]\n"controller.kp" = {kps}\n'
        f'"controller.kd" = [{kds}]\n"skeleton.link.2.mass" = [0.5, 0.8, 1.2]\n'
    )
    return path


def test_a_dry_run_of_a_big_study_checks_each_value_not_each_combination(
    cli: Any, example: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import skelarm_study.studyfile

    built: list[str] = []
    build = skelarm_study.studyfile.scenario_from_config

    def counted(config: Any, **kw: Any) -> Any:
        built.append(kw.get("source") or "")
        return build(config, **kw)

    monkeypatch.setattr(skelarm_study.studyfile, "scenario_from_config", counted)
    big = _grid(example, "big.toml", [100.0 + i for i in range(20)])  # 1,200 runs
    result = cli("study", big, "--dry-run")
    assert result.exit_code == 0, result.stderr
    # 20 gains, 20 kd, 3 masses: run 0 has the first of each, 19 + 19 + 2 runs more
    # (run 0 is built twice: once to see whether its controller asks for a reference).
    assert len(set(built)) == 41 and len(built) == 42
    lines = result.stdout.splitlines()
    assert lines[0].endswith("big.toml: 1,200 run(s)")
    assert lines[2] == (
        "checked 41 of 1,200 runs: each distinct value of each varied key once, not every "
        "combination (a real run checks every run before it runs any)"
    )
    # A bad value is still refused by file and key, and the error says what was checked.
    bad = _grid(example, "bad.toml", [100.0 + i for i in range(6)] + [-5.0] + [200.0] * 13)
    built.clear()
    result = cli("study", bad, "--dry-run")
    assert result.exit_code == 2 and result.stdout == ""
    errors = result.stderr.splitlines()
    assert errors[0].startswith(f'{bad}: [grid]."controller.kp" = -5.0 (run 360): ')
    assert errors[-1] == (
        f"{bad}: (--dry-run checked 29 of 1,200 runs: each distinct value of each varied "
        "key once, not every combination; other runs may have these problems too)"
    )
    # A study of at most 1,000 runs is checked whole, and says nothing of it.
    built.clear()
    small = _grid(example, "small.toml", [100.0 + i for i in range(16)])  # 960 runs
    result = cli("study", small, "--dry-run")
    assert result.exit_code == 0, result.stderr
    assert len(set(built)) == 960
    assert not result.stdout.splitlines()[2].startswith("checked")


def test_study_writes_the_table_and_logs_that_rerun(
    cli: Any, example: Path, tmp_path: Path
) -> None:
    output = tmp_path / "results.parquet"
    logs = tmp_path / "logs"
    result = cli("study", example, "-o", output, "--save-logs", logs, "--log-runs", "1-2")
    assert result.exit_code == 0, result.stderr
    assert "4 run(s): 4 ok, 0 not ok" in result.stdout
    table = read_table(output)
    assert list(table["run"]) == [0, 1, 2, 3] and set(table["status"]) == {"ok"}
    assert "reach.final_tip_error" in table.columns
    assert sorted(p.name for p in logs.iterdir()) == [
        "run-000001.sklog.npz",
        "run-000002.sklog.npz",
    ]
    check = cli("rerun", logs / "run-000001.sklog.npz", "--check", "--quiet")
    assert check.exit_code == 0, check.stdout + check.stderr


def test_csv_output_and_a_heatmap(cli: Any, example: Path, tmp_path: Path) -> None:
    output = tmp_path / "results.csv"
    result = cli("study", example, "-o", output, "--plot", "reach.final_tip_error", "-q")
    assert result.exit_code == 0, result.stderr
    picture = tmp_path / "results.reach.final_tip_error.png"
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(pd.read_csv(output)) == 4


def test_a_one_dimensional_sweep_is_a_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.image

    table = pd.DataFrame(
        {
            "run": [0, 1, 2],
            "controller.kp": [1.0, 2.0, 3.0],
            "status": ["ok", "ok", "diverged"],
            "m": [0.5, 0.25, 9.0],
        }
    )
    path = plot_study(table, "m", tmp_path / "line.png")
    assert matplotlib.image.imread(path).shape[2] in (3, 4)
    # A filtered table (index 0, 2) plots its own rows: both points, not one and a gap.
    import matplotlib.axes

    drawn: list[Any] = []
    plot = matplotlib.axes.Axes.plot

    def spy(self: Any, x: Any, y: Any, **kw: Any) -> Any:
        drawn.append(list(y))
        return plot(self, x, y, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "plot", spy)
    plot_study(table.iloc[[0, 2]].assign(status="ok"), "m", tmp_path / "sub.png")
    assert drawn == [[0.5, 9.0]]
    with pytest.raises(ValueError, match="no column 'nope'"):
        plot_study(table, "nope", tmp_path / "x.png")


def test_bad_study_is_exit_2_naming_file_and_key(cli: Any, tmp_path: Path) -> None:
    shutil.copy(EXAMPLES / "reach.toml", tmp_path / "reach.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "reach.toml"\n[grid]\n"controller.kp" = [100.0, -5.0]\n')
    result = cli("study", bad, "--dry-run")
    assert result.exit_code == 2
    assert f'{bad}: [grid]."controller.kp" = -5.0 (run 1)' in result.stderr


def test_progress_is_reported_per_chunk_and_drawn_only_on_a_terminal(
    cli: Any, example: Path, tmp_path: Path
) -> None:
    import io

    from skelarm.cli import ProgressBar
    from skelarm_study import load_study, run_study

    calls: list[tuple[int, int]] = []
    run_study(load_study(example), chunk_size=1, progress=lambda *a: calls.append(a))
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    # Interrupted after two chunks, then resumed: the finished runs count from the start.
    output = tmp_path / "resumed.parquet"

    def interrupt(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(load_study(example), chunk_size=1, output=output, progress=interrupt)
    calls.clear()
    progress = lambda *a: calls.append(a)  # noqa: E731
    run_study(load_study(example), chunk_size=1, output=output, resume=True, progress=progress)
    assert calls == [(2, 4), (3, 4), (4, 4)]
    # A terminal's bar is redrawn as chunks finish (percent and ETA) ...
    stream = io.StringIO()
    bar = ProgressBar(stream, delay=0.0, enabled=True)
    run_study(load_study(example), chunk_size=2, progress=bar)
    bar.close()
    assert "50%" in stream.getvalue() and "100%" in stream.getvalue()
    assert "ETA" in stream.getvalue()
    # ... and a command whose stderr is not a terminal stays quiet there.
    result = cli("study", example, "-o", tmp_path / "quiet.parquet", "--chunk-size", "1")
    assert result.exit_code == 0 and result.stderr == ""


def test_processes_takes_a_count_and_not_beside_a_cluster(cli: Any, example: Path) -> None:
    result = cli("study", example, "--processes", "-1")
    assert result.exit_code == 2 and "expected a whole number >= 0, got '-1'" in result.stderr
    result = cli("study", example, "--processes", "1", "--workers", "2")
    assert result.exit_code == 2 and "not allowed with argument" in result.stderr


def test_help_says_what_each_exit_code_means(cli: Any) -> None:
    result = cli("study", "--help")
    assert result.exit_code == 0
    text = result.stdout
    assert "exit status:" in text
    for code in ("0 ", "1 ", "2 ", "130"):
        assert f"\n  {code}" in text


def test_resume_without_output_and_log_runs_without_logs_are_refused(
    cli: Any, example: Path
) -> None:
    result = cli("study", example, "--resume")
    assert result.exit_code == 2
    assert "--resume needs -o RESULTS" in result.stderr and result.stdout == ""
    result = cli("study", example, "--log-runs", "1", "--dry-run")
    assert result.exit_code == 2 and "--log-runs needs --save-logs DIR" in result.stderr


def test_a_plot_that_cannot_be_drawn_is_refused_before_the_study_runs(
    cli: Any, example: Path, tmp_path: Path
) -> None:
    output = tmp_path / "r.parquet"
    # A misspelt metric set: no run is made for it.
    result = cli("study", example, "-o", output, "--plot", "raech.final_tip_error")
    assert result.exit_code == 2 and not output.exists()
    assert "--plot raech.final_tip_error: no such column" in result.stderr
    assert "reach.…" in result.stderr
    # Three varied keys: neither a line nor a heatmap.
    three = example.with_name("three.toml")
    three.write_text(example.read_text() + '"controller.kd" = [30.0]\n')
    result = cli("study", three, "-o", output, "--plot", "reach.final_tip_error")
    assert result.exit_code == 2 and not output.exists()
    assert "this study varies 3 key(s)" in result.stderr
    # A misspelt metric of a set that declares its metrics: refused before any run,
    # naming the close one and listing the set's metrics with their units.
    result = cli("study", example, "-o", output, "--plot", "reach.final_tip_eror")
    assert result.exit_code == 2 and not output.exists() and result.stdout == ""
    assert (
        f"{example}: --plot reach.final_tip_eror: the metric set 'reach' has no metric "
        "'final_tip_eror' (did you mean reach.final_tip_error?); its metrics: "
        "reach.final_tip_error (m), reach.tolerance (m), reach.reached, "
        "reach.time_to_reach (s), "
    ) in result.stderr
    # A metric's name without its set: the sets that declare it are named.
    result = cli("study", example, "-o", output, "--plot", "final_tip_error")
    assert result.exit_code == 2 and not output.exists()
    assert "no such column (did you mean reach.final_tip_error?)" in result.stderr
    # A set that is not computed for the study's task type gives no column either.
    result = cli("study", example, "-o", output, "--plot", "tracking.rms_tip_error")
    assert result.exit_code == 2 and not output.exists(), result.stderr


def test_a_plot_of_an_undeclared_metric_is_checked_once_the_table_is_written(
    skelarm_registry: RegistryFactory, skelarm_cli: Any, example: Path, tmp_path: Path
) -> None:
    import skelarm
    from skelarm import MetricSpec

    class Undeclared:
        """A third-party metric set that declares no metric names (as before they could)."""

        @skelarm.hookimpl
        def skelarm_metrics(self) -> list[MetricSpec]:
            return [
                MetricSpec("effort", lambda log, task: {"peak_tau": float(abs(log["tau"]).max())})
            ]

    skelarm_registry("tasks_reaching", "ctrl_classic", "study", Undeclared())
    output = tmp_path / "r.parquet"
    # Its metrics are known once computed: the table is kept, the exit code is still a
    # usage error's, not a failed run's.
    result = skelarm_cli("study", example, "-o", output, "--plot", "effort.peak_taw", "-q")
    assert result.exit_code == 2 and output.exists()
    assert "the results have no such column; the table is written to" in result.stderr
    # Its right name plots.
    other = tmp_path / "s.parquet"
    result = skelarm_cli("study", example, "-o", other, "--plot", "effort.peak_tau", "-q")
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "s.effort.peak_tau.png").exists()


def test_plot_axes_carry_the_units_a_metric_set_declares(
    skelarm_registry: RegistryFactory, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib.axes
    import matplotlib.figure

    import skelarm
    from skelarm import MetricSpec
    from skelarm_study.plot import unit_of

    class Undeclared:
        @skelarm.hookimpl
        def skelarm_metrics(self) -> list[MetricSpec]:
            return [MetricSpec("effort", lambda log, task: {"peak_tau": 0.0})]

    registry = skelarm_registry("tasks_reaching", "ctrl_reaching", Undeclared())
    assert unit_of("reach.final_tip_error", registry) == "m"
    assert unit_of("reach.peak_tip_speed", registry) == "m/s"
    assert unit_of("human_likeness.peak_initial_acceleration", registry) == "m/s²"
    assert unit_of("reach.reached", registry) == ""  # a boolean: no unit
    assert unit_of("effort.peak_tau", registry) == ""  # declares none
    assert unit_of("simulator.dt", registry) == "s"
    labels: list[str] = []
    set_ylabel = matplotlib.axes.Axes.set_ylabel
    colorbar = matplotlib.figure.Figure.colorbar
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "set_ylabel",
        lambda self, text, **kw: labels.append(text) or set_ylabel(self, text, **kw),
    )
    monkeypatch.setattr(
        matplotlib.figure.Figure,
        "colorbar",
        lambda self, image, **kw: labels.append(kw["label"]) or colorbar(self, image, **kw),
    )
    line = pd.DataFrame(
        {
            "run": [0, 1],
            "controller.kp": [1.0, 2.0],
            "status": ["ok", "ok"],
            "reach.time_to_reach": [0.5, 0.4],
        }
    )
    plot_study(line, "reach.time_to_reach", tmp_path / "line.png")  # the default registry
    grid = pd.DataFrame(
        {
            "run": [0, 1],
            "controller.kp": [1.0, 2.0],
            "simulator.dt": [0.001, 0.002],
            "status": ["ok", "ok"],
            "human_likeness.peak_speed": [0.3, 0.2],
            "effort.peak_tau": [1.0, 2.0],
        }
    )
    plot_study(grid, "human_likeness.peak_speed", tmp_path / "grid.png", registry=registry)
    plot_study(grid, "effort.peak_tau", tmp_path / "effort.png", registry=registry)
    # (the colour bar sets its axis' label too)
    assert set(labels) == {
        "reach.time_to_reach (s)",
        "controller.kp",
        "human_likeness.peak_speed (m/s)",
        "effort.peak_tau",
    }


def test_study_progress_counts_runs_and_times_only_the_runs_done_here() -> None:
    import io

    now = [0.0]
    stream = io.StringIO()
    bar = StudyProgress(stream, delay=1.0, enabled=True, clock=lambda: now[0])
    now[0] = 5.0  # checking took 5 s; a resume read 2 of 10 runs back
    bar(2, 10)
    assert "2/10 runs" in stream.getvalue() and "ETA" not in stream.getvalue()
    now[0] = 7.0  # 2 runs in 2 s here: 6 left, 6 s
    bar(4, 10)
    assert stream.getvalue().endswith("4/10 runs  40%  ETA   6.0 s")
    bar.close()
    assert stream.getvalue().endswith("\n")
    quiet = io.StringIO()
    early = StudyProgress(quiet, delay=1.0, enabled=True, clock=lambda: 0.5)
    early(1, 2)  # a study done within the delay draws nothing
    early.close()
    assert quiet.getvalue() == ""


def _study_command(study: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "skelarm.cli", "study", str(study), *args]


def _plugins_env() -> dict[str, str]:
    return {**os.environ, "SKELARM_LOAD_PLUGINS": "tasks_reaching,ctrl_classic,study"}


def test_the_bar_is_drawn_on_a_terminal_and_not_into_a_pipe(
    cli: Any, example: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import functools
    import pty

    from skelarm.cli import main
    from skelarm_study import cli as study_cli

    # No 1 s delay (a study of this size may take less): what is tested is the device.
    monkeypatch.setattr(study_cli, "StudyProgress", functools.partial(StudyProgress, delay=0.0))
    command = ["study", str(example), "--chunk-size", "1"]
    leader, follower = pty.openpty()
    with os.fdopen(follower, "w") as terminal:
        monkeypatch.setattr(sys, "stderr", terminal)
        assert main([*command, "-o", str(tmp_path / "a.parquet")]) == 0
    drawn = _drain(leader)
    assert "4/4 runs 100%" in drawn and "ETA" in drawn, drawn
    reading, writing = os.pipe()
    with os.fdopen(writing, "w") as pipe:
        monkeypatch.setattr(sys, "stderr", pipe)
        assert main([*command, "-o", str(tmp_path / "b.parquet")]) == 0
    assert _drain(reading) == ""


def _drain(fd: int) -> str:
    """What was written to a pty's or pipe's other end, its writer closed."""
    data = b""
    while True:
        try:
            piece = os.read(fd, 65536)
        except OSError:  # a pty whose follower is closed
            break
        if not piece:
            break
        data += piece
    os.close(fd)
    return data.decode()


def _cmdline(pid: str) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # gone already
        return b""


def test_a_killed_worker_process_stops_the_study_saying_how_to_resume(tmp_path: Path) -> None:
    import signal
    import time

    text = (EXAMPLES / "reach.toml").read_text()
    (tmp_path / "reach.toml").write_text(text)
    study = tmp_path / "s.toml"
    kps = ", ".join(str(100.0 + i) for i in range(40))
    study.write_text(f'scenario = "reach.toml"\n[grid]\n"controller.kp" = [{kps}]\n')
    output = tmp_path / "r.parquet"
    command = _study_command(
        study, "-o", str(output), "--single", "--processes", "2", "--chunk-size", "2", "-q"
    )
    process = subprocess.Popen(command, stderr=subprocess.PIPE, env=_plugins_env())
    parts = output.with_name(output.name + ".parts")
    children = Path(f"/proc/{process.pid}/task/{process.pid}/children")
    while process.poll() is None:
        workers = [
            pid
            for pid in (children.read_text().split() if children.exists() else [])
            if b"spawn_main" in _cmdline(pid)  # a pool worker, not the resource tracker
        ]
        if workers and len(list(parts.glob("part-*"))) >= 1:
            os.kill(int(workers[-1]), signal.SIGKILL)
            break
        time.sleep(0.01)
    _, stderr = process.communicate()
    assert process.returncode == 1, "the study finished before a worker could be killed"
    message = stderr.decode()
    assert "skelarm study: a worker process died" in message
    assert "--processes 2 --chunk-size 2 --single -q --resume`" in message
    assert "Traceback" not in message
    assert not output.exists()
    resumed = subprocess.run([*command, "--resume"], env=_plugins_env(), check=False)
    assert resumed.returncode == 0
    assert list(read_table(output)["run"]) == list(range(40))


def test_axes_carry_units_and_cells_tell_their_values_apart(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib.axes
    import matplotlib.figure

    labels: list[str] = []
    texts: list[str] = []
    for name in ("set_xlabel", "set_ylabel"):
        real = getattr(matplotlib.axes.Axes, name)

        def spy(self: Any, label: str, *a: Any, _real: Any = real, **kw: Any) -> Any:
            labels.append(label)
            return _real(self, label, *a, **kw)

        monkeypatch.setattr(matplotlib.axes.Axes, name, spy)
    real_text = matplotlib.axes.Axes.text

    def text_spy(self: Any, x: Any, y: Any, s: str, *a: Any, **kw: Any) -> Any:
        texts.append(s)
        return real_text(self, x, y, s, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "text", text_spy)
    bars: list[str] = []
    real_colorbar = matplotlib.figure.Figure.colorbar

    def colorbar_spy(self: Any, *a: Any, label: str = "", **kw: Any) -> Any:
        bars.append(label)
        return real_colorbar(self, *a, label=label, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "colorbar", colorbar_spy)
    grid = pd.DataFrame(
        {
            "run": [0, 1, 2, 3],
            "skeleton.link.2.mass": [0.8, 0.8, 1.2, 1.2],
            "simulator.dt": [0.001, 0.002, 0.001, 0.002],
            "status": ["ok"] * 4,
            "reach.time_to_reach": [1.576, 1.578, 1.58, 1.5761],
        }
    )
    plot_study(grid, "reach.time_to_reach", tmp_path / "grid.png")
    assert labels[:2] == ["simulator.dt (s)", "skeleton.link.2.mass (kg)"]  # then the colorbar's
    assert bars == ["reach.time_to_reach"]  # a plugin's metric: no unit known
    assert sorted(texts) == ["1.576", "1.5761", "1.578", "1.58"]
    labels.clear()
    line = grid.iloc[:2].drop(columns="skeleton.link.2.mass").assign(**{"final.tip_x": [0.1, 0.2]})
    plot_study(line, "final.tip_x", tmp_path / "line.png")
    assert labels == ["simulator.dt (s)", "final.tip_x (m)"]


def test_a_scheduler_that_cannot_be_reached_is_a_bad_option(cli: Any, example: Path) -> None:
    import socket

    import dask

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        result = cli("study", example, "--scheduler", f"tcp://127.0.0.1:{port}", "-q")
    assert result.exit_code == 2
    assert f"--scheduler tcp://127.0.0.1:{port}: cannot reach the Dask scheduler" in result.stderr


def test_run_numbers_are_written_one_way_everywhere_and_read_back() -> None:
    import argparse
    import shlex

    from skelarm_study import cli as study_cli
    from skelarm_study.runs import parse_runs, runs_text

    assert runs_text([5, 0, 1, 2]) == "0-2, 5"
    assert runs_text([7, 8]) == "7, 8" and runs_text([3]) == "3" and runs_text([]) == ""
    assert runs_text(range(0, 40, 2), limit=3) == "0, 2, 4, …"
    for numbers in ({0, 1, 2, 5}, {3}, {0, 3, *range(10, 20)}, {7, 8}):
        assert parse_runs(runs_text(numbers)) == numbers
    with pytest.raises(ValueError, match="expected run numbers such as 0,3,10-19"):
        parse_runs("3-1")
    # The command that resumes a study gives its --log-runs the same way (quoted for
    # the shell), and reading that command back gives the same runs.
    parser = argparse.ArgumentParser()
    study_cli.configure(parser)
    given = ["s.toml", "-o", "r.parquet", "--save-logs", "logs", "--log-runs", "19,0,3,10-18"]
    command = study_cli._resume_command(parser.parse_args(given))
    assert "--log-runs '0, 3, 10-19'" in command
    again = parser.parse_args(shlex.split(command)[2:])
    assert again.log_runs == frozenset({0, 3, *range(10, 20)}) and again.resume


def test_a_heatmaps_cells_share_one_notation_and_tell_values_apart() -> None:
    import numpy as np

    from skelarm_study.plot import _cell_format

    def labels(values: list[float]) -> list[str]:
        spec = _cell_format(np.array(values))
        return [format(v, spec) for v in values]

    # The final tip errors of the issue's four-run study: %g alone printed 8.3e-05
    # beside 0.000137.
    tip_errors = [3.44e-05, 5.55e-05, 8.302e-05, 0.000137]
    assert labels(tip_errors) == ["3.44e-05", "5.55e-05", "8.30e-05", "1.37e-04"]
    assert labels([0.5, 0.25, 1.75]) == ["0.5", "0.25", "1.75"]
    # Values that three digits do not tell apart get more, in the same notation.
    assert labels([1.0001, 1.0002, float("nan")])[:2] == ["1.0001", "1.0002"]
    assert labels([1.00001e-5, 1.00002e-5]) == ["1.00001e-05", "1.00002e-05"]
