"""Logs as data: `StateLog.to_pandas`, ``skelarm export-data`` and ``skelarm plot``."""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from matplotlib.patches import Circle

from skelarm import Registry, StateLog, load_scenario, run_scenario
from skelarm.logdata import MissingExtraError, table_columns, write_table
from skelarm.plotting import plot_log, save_plot
from skelarm.testing import CliResult

Cli = Callable[..., CliResult]

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def reach_log(plugins: Registry) -> StateLog:
    return run_scenario(load_scenario(REPO / "examples" / "reach.toml"))


def _synthetic() -> StateLog:
    log = StateLog()
    log.declare("q", unit="rad", columns=("q1", "q2"))
    log.declare("tip", unit="m", columns=("x", "y"))
    log.declare("J", unit="m", columns=("a", "b"))
    for k in range(3):
        log.record(
            {
                "time": 0.1 * k,
                "q": [k, -k],
                "tip": [2.0 * k, 3.0 * k],
                "w": [k, k + 0.5, k + 0.25],
                "J": [[k, 1], [2, k]],
                "energy": 1.0 / (k + 3),
            }
        )
    return log


def test_columns_follow_the_naming_rules() -> None:
    names = [name for name, _, _ in table_columns(_synthetic())]
    assert names == [
        "time",
        "q1",
        "q2",
        "tip_x",
        "tip_y",
        "w1",
        "w2",
        "w3",
        "J_1_a",
        "J_1_b",
        "J_2_a",
        "J_2_b",
        "energy",
    ]


def test_two_channels_giving_the_same_column_name_is_an_error() -> None:
    log = StateLog()
    log.record({"time": 0.0, "q": [1.0, 2.0], "q1": 3.0})
    with pytest.raises(ValueError, match=r"channels 'q' and 'q1' both give the column 'q1'"):
        table_columns(log)


def test_to_pandas_has_one_column_per_channel_column_with_units(reach_log: StateLog) -> None:
    df = reach_log.to_pandas()
    assert list(df.columns[:9]) == [
        "time",
        "q1",
        "q2",
        "dq1",
        "dq2",
        "tau1",
        "tau2",
        "tip_x",
        "tip_y",
    ]
    assert len(df) == len(reach_log)
    np.testing.assert_array_equal(df["time"], reach_log.time)
    np.testing.assert_array_equal(df[["q1", "q2"]].to_numpy(), reach_log["q"])
    np.testing.assert_array_equal(df["tip_y"], reach_log["tip"][:, 1])
    assert df.attrs["units"]["tau1"] == reach_log.info("tau").unit
    assert all(dtype == np.float64 for dtype in df.dtypes)


def test_csv_holds_every_number_exactly(tmp_path: Path) -> None:
    log = _synthetic()
    path = write_table(log, tmp_path / "log.csv")
    with path.open(newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0][:4] == ["time", "q1", "q2", "tip_x"]
    values = np.array([[float(v) for v in row] for row in rows[1:]])
    np.testing.assert_array_equal(values[:, rows[0].index("energy")], log["energy"])
    np.testing.assert_array_equal(values[:, rows[0].index("J_2_a")], log["J"][:, 1, 0])


def test_parquet_keeps_float64_columns_and_units(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    log = _synthetic()
    table = pq.read_table(write_table(log, tmp_path / "log.parquet"))
    assert table.column_names[:3] == ["time", "q1", "q2"]
    np.testing.assert_array_equal(table.column("w3").to_numpy(), log["w"][:, 2])
    assert table.schema.field("tip_x").metadata == {b"unit": b"m"}


def test_an_unknown_table_suffix_names_the_formats(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"use \.csv or \.parquet"):
        write_table(_synthetic(), tmp_path / "log.xlsx")
    assert not (tmp_path / "log.xlsx").exists()


def test_missing_pandas_says_which_extra_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # makes `import pandas` fail
    with pytest.raises(MissingExtraError, match=r'pip install "skelarm\[data\]"'):
        _synthetic().to_pandas()


def test_export_data_writes_the_table(
    reach_log: StateLog, tmp_path: Path, skelarm_cli: Cli
) -> None:
    reach_log.save(tmp_path / "reach.sklog.npz")
    result = skelarm_cli("export-data", tmp_path / "reach.sklog.npz", "-o", tmp_path / "r.csv")
    assert result.exit_code == 0, result.stderr
    assert result.stdout.strip() == f"wrote {tmp_path / 'r.csv'} (1001 rows, 13 columns)"
    header = (tmp_path / "r.csv").read_text().splitlines()[0]
    assert header.startswith("time,q1,q2,dq1,dq2,tau1,tau2,tip_x,tip_y")


def test_export_data_of_a_file_that_is_no_log_is_a_clear_error(
    tmp_path: Path, skelarm_cli: Cli
) -> None:
    (tmp_path / "notes.sklog.npz").write_text("hello")
    result = skelarm_cli("export-data", tmp_path / "notes.sklog.npz", "-o", tmp_path / "r.csv")
    assert result.exit_code == 2
    assert "notes.sklog.npz" in result.stderr
    assert not (tmp_path / "r.csv").exists()


def test_plot_draws_the_target_ring_at_its_tolerance_and_the_chosen_channels(
    reach_log: StateLog, plugins: Registry
) -> None:
    figure = plot_log(reach_log, ["q", "tau", "tip"], registry=plugins)
    path_ax = next(ax for ax in figure.axes if ax.get_title() == "tip path")
    rings = [p for p in path_ax.patches if isinstance(p, Circle)]
    target = reach_log.extra["source_config"]["task"]["target"]
    assert [ring.radius for ring in rings] == [target["tolerance"]]
    np.testing.assert_allclose(rings[0].center, target["pos"])
    tip_line = next(line for line in path_ax.lines if line.get_label() == "tip path")
    np.testing.assert_array_equal(tip_line.get_xydata(), reach_log["tip"])
    labels = [ax.get_ylabel() for ax in figure.axes if ax.get_ylabel() and ax is not path_ax]
    assert labels == ["joint angle (rad)", "joint torque (N·m)", "tip position (m)"]
    tau_ax = next(ax for ax in figure.axes if ax.get_ylabel() == "joint torque (N·m)")
    assert [line.get_label() for line in tau_ax.lines] == ["tau1", "tau2"]
    np.testing.assert_array_equal(tau_ax.lines[1].get_ydata(), reach_log["tau"][:, 1])


def test_plot_of_a_periodic_curve_draws_the_curve(plugins: Registry) -> None:
    log = run_scenario(load_scenario(REPO / "examples" / "ellipse.toml"), duration=0.2)
    figure = plot_log(log, registry=plugins)
    path_ax = next(ax for ax in figure.axes if ax.get_title() == "tip path")
    assert "ellipse" in [line.get_label() for line in path_ax.lines]


def test_plot_rejects_an_unknown_channel_listing_the_real_ones(reach_log: StateLog) -> None:
    with pytest.raises(ValueError, match=r"cannot plot 'speed'.*available: q, dq, tau, tip"):
        plot_log(reach_log, ["speed"])


def test_plot_command_writes_a_png(reach_log: StateLog, tmp_path: Path, skelarm_cli: Cli) -> None:
    reach_log.save(tmp_path / "reach.sklog.npz")
    out = tmp_path / "reach.png"
    result = skelarm_cli("plot", tmp_path / "reach.sklog.npz", "-o", out, "--channels", "q,tau")
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = skelarm_cli("plot", tmp_path / "reach.sklog.npz", "-o", tmp_path / "reach.jpg")
    assert bad.exit_code == 2 and "use .png, .svg, .pdf" in bad.stderr


def test_save_plot_writes_svg(reach_log: StateLog, tmp_path: Path) -> None:
    path = save_plot(plot_log(reach_log, ["q"]), tmp_path / "reach.svg")
    assert b"<svg" in path.read_bytes()[:400]
