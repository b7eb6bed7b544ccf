"""``skelarm study STUDY.toml``: the command the plugin adds to ``skelarm``."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from skelarm.cli import ProgressBar
from skelarm.compilewatch import compile_notice
from skelarm.config import ConfigError, Problem
from skelarm_study import runs
from skelarm_study.runs import runs_text

if TYPE_CHECKING:
    from skelarm_study.studyfile import Study

__all__ = ["StudyProgress", "configure", "parse_runs", "run", "runs_text"]

EXAMPLES = """\
examples:
  skelarm study examples/studies/reach_gains.toml --dry-run
  skelarm study sweep.toml --dry-run --all | less    # every run of a big study
  skelarm study examples/studies/reach_gains.toml -o results.parquet
  skelarm study examples/studies/reach_gains.toml -o results.csv --workers 2 --plot reach.final_tip_error
  skelarm study sweep.toml -o sweep.parquet --resume        # after Ctrl-C or a kill
  skelarm study sweep.toml -o sweep.parquet --scheduler tcp://10.0.0.5:8786
  skelarm study sweep.toml -o sweep.parquet --save-logs logs/ --log-runs 0,10-19
  skelarm study sweep.toml -o sweep.parquet --single --processes 4

exit status:
  0    every run is ok (the table is written)
  1    some run diverged or failed: its row's status says how (the table is written);
       or the study stopped because a worker process died (finished chunks are kept:
       run the same command with --resume)
  2    a bad study file or option (a --scheduler that cannot be reached too): nothing
       ran (a --plot METRIC of a plugin's metric set that declares no metric names is
       found once the table is written)
  130  interrupted (Ctrl-C): finished chunks are kept; --resume continues

The study file format and every option: docs/studies.md.
"""


DRY_RUN_ALL = 50
"""``--dry-run`` lists every run of a study of at most this many runs …"""
DRY_RUN_ENDS = 10
"""… and of a bigger one the first and the last this many (``--all``: every run)."""
DRY_RUN_CHECK_ALL = 1000
"""``--dry-run`` builds (and so checks) every run of a study of at most this many runs;
of a bigger one, one run per distinct value of each varied key (`Study.probe_runs`)."""


def parse_runs(text: str) -> frozenset[int]:
    """``"0,3,10-19"`` → those run numbers (`skelarm_study.runs.parse_runs`, as an
    argparse type: a bad list is a usage error)."""
    try:
        return runs.parse_runs(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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
        "--dry-run",
        action="store_true",
        help=f"check the runs (every run of a study of at most {DRY_RUN_CHECK_ALL:,}; "
        "of a bigger one, one run per distinct value of each varied key), list them "
        f"(their varied values) and stop; more than {DRY_RUN_ALL} runs: the first and "
        f"last {DRY_RUN_ENDS}",
    )
    parser.add_argument(
        "--all", action="store_true", help="with --dry-run: list every run, however many"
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


class StudyProgress(ProgressBar):
    """The study's progress on a terminal: ``[######........] 120/400 runs  30%  ETA 12 s``
    (the kernel's `skelarm.cli.ProgressBar` counting runs). Its ETA is timed from the
    first chunk reported: not the check before, not the rows a ``--resume`` read back."""

    def __init__(self, stream: TextIO, **options: Any) -> None:
        super().__init__(stream, unit="runs", **options)


def _plot_path(args: argparse.Namespace) -> Path:
    if args.plot_file is not None:
        return Path(args.plot_file)
    stem = args.output.with_suffix("") if args.output is not None else Path(args.study.stem)
    return stem.with_name(f"{stem.name}.{args.plot}.png")


def _check_options(args: argparse.Namespace) -> None:
    """Options that cannot work together: refused before anything is built or runs."""
    if args.log_runs is not None and args.save_logs is None:
        raise ConfigError("--log-runs needs --save-logs DIR")
    if args.all and not args.dry_run:
        raise ConfigError("--all needs --dry-run: it lists every run instead of the first and last")
    if args.resume and args.output is None:
        raise ConfigError(
            "--resume needs -o RESULTS: the output whose finished chunks it continues"
        )
    if args.plot is not None:
        from skelarm_study.plot import check_plot_available

        try:
            check_plot_available()
        except ImportError as exc:
            raise ConfigError(f"--plot: {exc}") from None


def _resume_command(args: argparse.Namespace) -> str:
    """The command that continues this study: the same options, with ``--resume``."""
    words = ["skelarm", "study", str(args.study), "-o", str(args.output)]
    for flag, value in (
        ("--workers", args.workers),
        ("--scheduler", args.scheduler),
        ("--processes", args.processes),
        ("--chunk-size", args.chunk_size),
        ("--save-logs", args.save_logs),
        ("--log-runs", None if args.log_runs is None else runs_text(args.log_runs)),
        ("--plot", args.plot),
        ("--plot-file", args.plot_file),
    ):
        if value is not None:
            words += [flag, str(value)]
    words += [flag for flag, on in (("--single", args.single), ("-q", args.quiet)) if on]
    return shlex.join([*words, "--resume"])


def _stopped(args: argparse.Namespace, why: str) -> None:
    """Say why the study stopped and how it continues (or that nothing was kept)."""
    if args.output is not None:
        print(
            f"{why}: finished chunks are kept; continue with `{_resume_command(args)}`",
            file=sys.stderr,
        )
    else:
        print(f"{why}: nothing is kept (with -o, finished chunks are)", file=sys.stderr)


def _worker_lost(exc: BaseException) -> bool:
    """Whether ``exc`` says a worker process died (killed, out of memory) mid-study."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(exc, BrokenProcessPool):
        return True
    distributed = sys.modules.get("distributed")
    killed = getattr(distributed, "KilledWorker", None)
    return isinstance(killed, type) and isinstance(exc, killed)


def _dry_run_check(study: Study) -> int:
    """Build the runs ``--dry-run`` checks, as a real run builds them (references made
    ahead in batches): every run of a study of at most `DRY_RUN_CHECK_ALL` runs, else
    `Study.probe_runs`. Returns how many were checked; a `ConfigError` as a real run's
    (the runs it names are those checked, and a last line says so when not all were)."""
    from skelarm.plugins import get_registry
    from skelarm_study.engine import collector_paused
    from skelarm_study.references import prebuild_references, study_registry
    from skelarm_study.studyfile import RunMemo

    total = len(study)
    runs: Sequence[int] = range(total) if total <= DRY_RUN_CHECK_ALL else study.probe_runs()
    registry = study_registry(get_registry())
    memo = RunMemo()
    try:
        with collector_paused():
            prebuild_references(study, runs, registry, memo)
            study.check(registry=registry, memo=memo, runs=runs)
    except ConfigError as exc:
        if len(runs) == total:
            raise
        note = (
            f"(--dry-run checked {_checked_text(len(runs), total)}; other runs may have "
            "these problems too)"
        )
        raise ConfigError([*exc.problems, Problem((), note)], exc.source, more=exc.more) from None
    return len(runs)


def _checked_text(checked: int, total: int) -> str:
    return (
        f"{checked:,} of {total:,} runs: each distinct value of each varied key once, "
        "not every combination"
    )


def _dry_run(study: Study, every: bool, checked: int | None = None) -> None:
    """Print ``--dry-run``'s listing: the count, the varied keys, how many runs were
    checked when not all (``checked``), the runs (all of them, or the first and last
    few of a big study with a line saying what is left out)."""
    import pandas as pd

    from skelarm_study.studyfile import study_rows_preview

    total = len(study)
    print(f"{study.source}: {total:,} run(s)")
    blocks: dict[str, list[str]] = {}
    for key in study.keys:
        blocks.setdefault(study.origins[key], []).append(key)
    varied = [f"{', '.join(keys)} ([{block}])" for block, keys in blocks.items()]
    if study.repeats > 1:
        varied.append(f"each variant {study.repeats} times (repeats = {study.repeats})")
    print(f"varied: {'; '.join(varied) or 'nothing (every run is the base scenario)'}")
    if checked is not None and checked < total:
        print(
            f"checked {_checked_text(checked, total)} (a real run checks every run "
            "before it runs any)"
        )
    shown: Sequence[int]
    if every or total <= DRY_RUN_ALL:
        shown = range(total)
    else:
        shown = [*range(DRY_RUN_ENDS), *range(total - DRY_RUN_ENDS, total)]
    preview = pd.DataFrame.from_records(study_rows_preview(study, runs=shown))
    with pd.option_context("display.max_rows", None, "display.width", 200):
        lines = preview.to_string(index=False).splitlines()
    if len(shown) == total:
        print("\n".join(lines))
        return
    hidden = total - len(shown)
    print("\n".join([*lines[: DRY_RUN_ENDS + 1], "…", *lines[DRY_RUN_ENDS + 1 :]]))
    print(
        f"… {hidden:,} of {total:,} runs not shown (runs {DRY_RUN_ENDS}-"
        f"{total - DRY_RUN_ENDS - 1}): --dry-run --all lists every run (pipe it to a "
        "pager or a file)"
    )


def run(args: argparse.Namespace) -> int:
    """Run ``skelarm study``; returns the exit code (0 ok, 1 some run failed, 2 bad input)."""
    import pandas as pd

    from skelarm_study.execute import run_study
    from skelarm_study.studyfile import load_study

    _check_options(args)
    study = load_study(args.study)
    if args.plot is not None:
        from skelarm.plugins import get_registry
        from skelarm_study.plot import check_plot

        check_plot(study, args.plot, get_registry())
    if args.dry_run:
        _dry_run(study, every=args.all, checked=_dry_run_check(study))
        return 0
    bar = None if args.quiet else StudyProgress(sys.stderr)
    # A study's first after an install or upgrade compiles its batched loop for up to a
    # minute before any run is done: the bar says so meanwhile.
    watch = compile_notice(bar.note) if bar is not None and bar.enabled else nullcontext()
    try:
        with watch:
            table = run_study(
                study,
                output=args.output,
                resume=args.resume,
                workers=args.workers,
                scheduler=args.scheduler,
                chunk_size=args.chunk_size,
                save_logs=args.save_logs,
                log_runs=args.log_runs,
                batched=False if args.single else None,
                processes=args.processes,
                progress=bar,
            )
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        if args.output is not None:
            _stopped(args, "interrupted")
        raise
    except ConnectionError as exc:
        if args.scheduler is None:
            raise
        raise ConfigError(f"--scheduler {args.scheduler}: {exc}") from None
    except Exception as exc:
        if not _worker_lost(exc):
            raise
        if bar is not None:
            bar.close()
        _stopped(args, f"skelarm study: a worker process died ({type(exc).__name__}: {exc})")
        return 1
    if bar is not None:
        bar.close()
    failed = int((table["status"] != "ok").sum())
    if args.plot is not None:
        from skelarm.plugins import get_registry
        from skelarm_study.plot import plot_study

        if args.plot not in table.columns:
            written = f"; the table is written to {args.output}" if args.output else ""
            raise ConfigError(
                f"--plot {args.plot}: the results have no such column{written}; "
                f"its columns: {', '.join(map(str, table.columns))}"
            )
        plot_study(table, args.plot, _plot_path(args), study=study, registry=get_registry())
    if not args.quiet:
        if args.output is None:
            with pd.option_context("display.max_rows", None, "display.width", 200):
                print(table.to_string(index=False))
        where = f" -> {args.output}" if args.output is not None else ""
        print(f"{len(table)} run(s): {len(table) - failed} ok, {failed} not ok{where}")
        if args.plot is not None:
            print(f"plot of {args.plot} -> {_plot_path(args)}")
    return 1 if failed else 0
