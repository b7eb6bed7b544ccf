"""``skelarm study``: dry run, results files, logs that re-run, plots, errors."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from skelarm.testing import RegistryFactory
from skelarm_study import read_table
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
    assert "controller.kp" in lines[1] and "task.target.pos" in lines[1]
    assert len(lines) == 6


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
