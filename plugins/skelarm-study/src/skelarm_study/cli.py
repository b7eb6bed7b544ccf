"""``skelarm study STUDY.toml``: the command the plugin adds to ``skelarm``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skelarm.config import ConfigError

__all__ = ["configure", "parse_runs", "run"]

EXAMPLES = """\
examples:
  skelarm study examples/studies/reach_gains.toml --dry-run
  skelarm study examples/studies/reach_gains.toml -o results.parquet
  skelarm study examples/studies/reach_gains.toml -o results.csv --workers 2 --plot reach.final_tip_error
  skelarm study sweep.toml -o sweep.parquet --resume        # after Ctrl-C or a kill
  skelarm study sweep.toml -o sweep.parquet --scheduler tcp://10.0.0.5:8786
  skelarm study sweep.toml -o sweep.parquet --save-logs logs/ --log-runs 0,10-19
  skelarm study sweep.toml -o sweep.parquet --single --processes 4

The study file format and every option: docs/studies.md.
"""


def parse_runs(text: str) -> frozenset[int]:
    """``"0,3,10-19"`` → those run numbers."""
    runs: set[int] = set()
    try:
        for part in text.split(","):
            first, _, last = part.strip().partition("-")
            lo = int(first)
            hi = int(last) if last else lo
            if lo < 0 or hi < lo:
                raise ValueError
            runs.update(range(lo, hi + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected run numbers such as 0,3,10-19, got {text!r}"
        ) from None
    return frozenset(runs)


def _whole(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = least - 1
    if value < least:
        raise argparse.ArgumentTypeError(f"expected a whole number >= {least}, got {text!r}")
    return value


def _positive(text: str) -> int:
    return _whole(text, 1)


def _count(text: str) -> int:
    return _whole(text, 0)


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``skelarm study``."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    parser.add_argument("study", metavar="STUDY", type=Path, help="a study TOML file")
    parser.add_argument(
        "--dry-run", action="store_true", help="list the runs (their varied values) and stop"
    )
    parser.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="RESULTS",
        help="write the table here (.parquet or .csv); finished chunks are kept beside it",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted study with the same -o, running only what is missing",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=_positive, metavar="N", help="run on a local Dask cluster of N processes"
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask cluster, e.g. tcp://HOST:8786 (see docs/studies.md)",
    )
    where.add_argument(
        "--processes",
        type=_count,
        metavar="N",
        help="run the single (not batched) runs in N local processes; 0: all in this one "
        "(default: as many as the cores when the runs are long enough to be worth it)",
    )
    parser.add_argument(
        "--chunk-size", type=_positive, metavar="N", help="runs per chunk of work (default 256)"
    )
    parser.add_argument(
        "--save-logs", type=Path, metavar="DIR", help="keep each finished run's .sklog.npz here"
    )
    parser.add_argument(
        "--log-runs",
        type=parse_runs,
        metavar="RUNS",
        help="with --save-logs: only these runs, e.g. 0,3,10-19",
    )
    parser.add_argument(
        "--single",
        action="store_true",
        help="run every run singly with run_scenario (no batched loop)",
    )
    parser.add_argument(
        "--plot",
        metavar="METRIC",
        help="draw this column over a 1-D sweep (line) or a 2-D grid (heatmap) to PNG",
    )
    parser.add_argument(
        "--plot-file", type=Path, metavar="PNG", help="where --plot writes (default: beside -o)"
    )
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing on success")


def _plot_path(args: argparse.Namespace) -> Path:
    if args.plot_file is not None:
        return Path(args.plot_file)
    stem = args.output.with_suffix("") if args.output is not None else Path(args.study.stem)
    return stem.with_name(f"{stem.name}.{args.plot}.png")


def run(args: argparse.Namespace) -> int:
    """Run ``skelarm study``; returns the exit code (0 ok, 1 some run failed, 2 bad input)."""
    import pandas as pd

    from skelarm.cli import ProgressBar
    from skelarm_study.execute import run_study
    from skelarm_study.studyfile import load_study, study_rows_preview

    study = load_study(args.study)
    if args.dry_run:
        study.check()
        preview = pd.DataFrame.from_records(study_rows_preview(study))
        print(f"{study.source}: {len(study)} run(s)")
        with pd.option_context("display.max_rows", None, "display.width", 200):
            print(preview.to_string(index=False))
        return 0
    if args.log_runs is not None and args.save_logs is None:
        raise ConfigError("--log-runs needs --save-logs DIR")
    if args.plot is not None:
        from skelarm_study.plot import check_plot_available

        check_plot_available()
    bar = None if args.quiet else ProgressBar(sys.stderr)
    try:
        table = run_study(
            study,
            output=args.output,
            resume=args.resume,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            save_logs=args.save_logs,
            log_runs=args.log_runs,
            batched=not args.single,
            processes=args.processes,
            progress=bar,
        )
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        if args.output is not None:
            print(
                f"interrupted: finished chunks are kept; continue with "
                f"`skelarm study {args.study} -o {args.output} --resume`",
                file=sys.stderr,
            )
        raise
    if bar is not None:
        bar.close()
    failed = int((table["status"] != "ok").sum())
    if args.plot is not None:
        from skelarm_study.plot import plot_study

        plot_study(table, args.plot, _plot_path(args), study=study)
    if not args.quiet:
        if args.output is None:
            with pd.option_context("display.max_rows", None, "display.width", 200):
                print(table.to_string(index=False))
        where = f" -> {args.output}" if args.output is not None else ""
        print(f"{len(table)} run(s): {len(table) - failed} ok, {failed} not ok{where}")
        if args.plot is not None:
            print(f"plot of {args.plot} -> {_plot_path(args)}")
    return 1 if failed else 0
