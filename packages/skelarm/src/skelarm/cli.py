"""The ``skelarm`` command: run, re-run, export, validate, inspect; plugins add more.

::

    skelarm run examples/reach.toml --save reach.sklog.npz
    skelarm rerun reach.sklog.npz --check
    skelarm export-config reach.sklog.npz -o edited.toml
    skelarm validate examples/*.toml
    skelarm plugins --json
    skelarm info reach.sklog.npz

Exit codes: 0 success; 1 the run failed (diverged, a re-run differs from its
recording, plugin code raised, a plugin command failed); 2 bad usage or bad input
(unknown option, malformed scenario, unreadable log, a refused save); 130 interrupted
(Ctrl-C; with ``--save`` the frames simulated so far are saved).

Every command works on the default plugin registry (`skelarm.get_registry`), so the
installed plugins — narrowed by ``SKELARM_LOAD_PLUGINS`` / ``SKELARM_DISABLE_PLUGINS``
— decide which task types, controllers, metrics and extra subcommands exist.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import textwrap
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from skelarm.about import version_text
from skelarm.config import ConfigError, format_path
from skelarm.datacommands import COMMANDS as DATA_COMMANDS
from skelarm.datacommands import add_commands as add_data_commands
from skelarm.faults import PluginError
from skelarm.plugins import RUNTIME_PROVIDER, PluginInfo, Registry, get_registry
from skelarm.recording import LogFormatError, StateLog
from skelarm.saving import SaveRefusedError
from skelarm.scenario import (
    export_scenario_toml,
    load_scenario,
    rerun_differences,
    rerun_log,
    rerun_standard,
    run_metrics,
    run_scenario,
    task_from_log,
)
from skelarm.seedcli import add_scenario_arguments, scenario_from_args
from skelarm.simulate import RunInterrupted, SimulationError
from skelarm.task import Task

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_RUN_FAILED",
    "EXIT_USAGE",
    "ProgressBar",
    "build_parser",
    "main",
    "run_arguments",
]

EXIT_OK = 0
EXIT_RUN_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
_INTERRUPTED = "130 interrupted (Ctrl-C)"

BUILTIN_COMMANDS = ("run", "rerun", "export-config", "validate", "plugins", "info", *DATA_COMMANDS)

Handler = Callable[[argparse.Namespace, Registry], int]


class _InputError(Exception):
    """Bad input found by the CLI itself (exit 2); the message is shown as is."""


# --------------------------------------------------------------------------------------
# Arguments: SCENARIO and the override flags come from `skelarm.seedcli` (shared with the
# seed scripts in tools/); ``run`` adds ``--dt``.
# --------------------------------------------------------------------------------------
def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def run_arguments(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments for `run_scenario` given by ``skelarm run``'s own flags (``--dt``);
    the other overrides are merged into the scenario config by `scenario_from_args`."""
    arguments: dict[str, Any] = {"dt": args.dt} if args.dt is not None else {}
    if getattr(args, "python_loop", False):
        if getattr(args, "loop", None) not in (None, "python"):
            raise _InputError(f"--python-loop contradicts --loop {args.loop}")
        arguments["loop"] = "python"
    elif getattr(args, "loop", None) is not None:
        arguments["loop"] = args.loop
    return arguments


# --------------------------------------------------------------------------------------
# Progress bar
# --------------------------------------------------------------------------------------
class ProgressBar:
    """A one-line text progress bar (percent and ETA) for `run_scenario`'s ``progress``.

    Nothing is drawn unless the stream is a terminal and the work has already taken
    ``delay`` seconds, so short runs and redirected output stay clean. ``unit`` (e.g.
    ``"runs"``) adds the count, ``12/40 runs``. The ETA is the time per unit of what was
    done since the first report (so neither set-up before it nor work a caller reports
    as done at the start, such as a resumed study's finished runs, skews it), shown
    once something is done. `note` adds a line's worth of news after the bar (a
    long compile, `skelarm.compilewatch.compile_notice`), drawn at once.
    """

    def __init__(
        self,
        stream: TextIO,
        *,
        delay: float = 1.0,
        width: int = 30,
        enabled: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
        unit: str | None = None,
    ) -> None:
        self.stream = stream
        self.delay = delay
        self.width = width
        self.enabled = _is_tty(stream) if enabled is None else enabled
        self.clock = clock
        self.unit = unit
        self.start = clock()
        self.drawn = False
        self._first: tuple[float, int] | None = None
        self._last = ""
        self._state: tuple[int, int] | None = None  # the last report
        self._note: str | None = None
        self._lock = threading.Lock()  # a note comes from a thread of its own

    def __call__(self, done: int, total: int) -> None:
        """Report that ``done`` of ``total`` are finished."""
        now = self.clock()
        if self._first is None:
            self._first = (now, done)
        self._state = (done, total)
        if not self.enabled or now - self.start < self.delay:
            return
        self._draw(now)

    def note(self, text: str | None) -> None:
        """Show ``text`` after the bar until the next note (None: no note)."""
        self._note = text
        if self.enabled:
            self._draw(self.clock())

    def _draw(self, now: float) -> None:
        line = ""
        if self._state is not None:
            done, total = self._state
            fraction = 1.0 if total <= 0 else min(1.0, done / total)
            filled = round(self.width * fraction)
            count = "" if self.unit is None else f" {done}/{total} {self.unit}"
            line = f"[{'#' * filled}{'.' * (self.width - filled)}]{count} {100 * fraction:3.0f}%"
            assert self._first is not None
            since, before = self._first
            if done > before:
                line += f"  ETA {(now - since) / (done - before) * (total - done):5.1f} s"
        if self._note is not None:
            line += ("  " if line else "") + self._note
        with self._lock:
            if line != self._last:
                # Blanks over the rest of a longer line drawn before (the ETA and a note
                # come and go); a line blanked out is no line.
                blank = " " * max(0, len(self._last) - len(line))
                self.stream.write("\r" + line + blank + ("" if line else "\r"))
                self.stream.flush()
                self._last = line
                self.drawn = bool(line)

    def close(self) -> None:
        """End the bar's line (if one was drawn)."""
        with self._lock:
            if self.drawn:
                self.stream.write("\n")
                self.stream.flush()
                self.drawn = False


def _is_tty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


@contextlib.contextmanager
def _progress(enabled: bool) -> Iterator[ProgressBar | None]:
    """A progress bar on stderr (None when not ``enabled``) that also tells of a long
    compile (`skelarm.compilewatch.compile_notice`)."""
    if not enabled:
        yield None
        return
    from skelarm.compilewatch import compile_notice

    bar = ProgressBar(sys.stderr)
    try:
        with compile_notice(bar.note) if bar.enabled else contextlib.nullcontext():
            yield bar
    finally:
        bar.close()


# --------------------------------------------------------------------------------------
# Output helpers
# --------------------------------------------------------------------------------------
def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return str(value)


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, default=_json_default, allow_nan=True))


def _error(message: str) -> None:
    print(message, file=sys.stderr)


def _fmt_vec(values: Any, digits: int = 4) -> str:
    return "(" + ", ".join(f"{float(v):.{digits}f}" for v in np.ravel(values)) + ")"


def _fmt_value(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return str(value).lower() if isinstance(value, bool) else "—"
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}"
    return str(value)


def _rows(rows: Sequence[tuple[str, str]], indent: str = "") -> None:
    width = max((len(key) for key, _ in rows), default=0)
    for key, value in rows:
        print(f"{indent}{key.ljust(width)}  {value}")


def _metrics_rows(
    metrics: Mapping[str, Mapping[str, Any]], registry: Registry | None = None
) -> list[tuple[str, str]]:
    """``(SET.NAME, value)`` rows; a number of a set that declares its metrics' units
    (`skelarm.specs.MetricSpec.metrics`) carries its unit (``3.43871e-05 m``)."""
    rows = []
    for group, values in metrics.items():
        declared = registry.declared_metrics(group) if registry is not None else None
        for name, value in values.items():
            text = _fmt_value(value)
            unit = declared.get(name, "") if declared is not None else ""
            if unit and isinstance(value, int | float | np.number) and not isinstance(value, bool):
                text += f" {unit}"
            rows.append((f"{group}.{name}", text))
    return rows


def _safe_metrics(
    log: StateLog, registry: Registry
) -> tuple[dict[str, dict[str, Any]], str | None]:
    """Metrics of ``log``, or why there are none (a failing metric plugin must not fail the run)."""
    try:
        return run_metrics(log, registry=registry), None
    except ConfigError as exc:
        return {}, str(exc)
    except Exception as exc:
        return {}, f"a metric plugin failed: {type(exc).__name__}: {exc}"


def _plugin_note(registry: Registry) -> None:
    failed = registry.errors
    if failed:
        names = ", ".join(info.name for info in failed)
        _error(f"note: {len(failed)} plugin(s) failed to load ({names}); see `skelarm plugins`")


# --------------------------------------------------------------------------------------
# run / rerun
# --------------------------------------------------------------------------------------
def _run_summary(
    log: StateLog, task: Task | None, wall_time: float, registry: Registry
) -> dict[str, Any]:
    run = log.extra.get("run", {})
    config = log.extra.get("source_config", {})
    task_table = config.get("task", {}) if isinstance(config, Mapping) else {}
    geometry = log.geometry or {}
    links = geometry.get("links", [])
    target = task.target.tolist() if task is not None and task.target is not None else None
    times = log.time
    metrics, why = _safe_metrics(log, registry)
    return {
        "scenario": run.get("scenario_file"),
        "arm": {"num_joints": len(links), "lengths": [link["length"] for link in links]},
        "task": {"type": run.get("task_type") or task_table.get("type"), "target": target},
        "controller": run.get("controller_type") or run.get("programmatic_controller"),
        "frames": len(log),
        "steps": run.get("steps"),
        "dt": run.get("dt"),
        "simulated_time": float(times[-1] - times[0]) if len(log) else 0.0,
        "wall_time": wall_time,
        "final_tip": log["tip"][-1].tolist() if len(log) and "tip" in log else None,
        "metrics": metrics,
        "metrics_unavailable": why,
    }


def _print_summary(summary: Mapping[str, Any], registry: Registry | None = None) -> None:
    arm = summary["arm"]
    lengths = ", ".join(f"{v:.3f}" for v in arm["lengths"])
    task = summary["task"]
    task_text = str(task["type"])
    if task["target"] is not None:
        task_text += f", target {_fmt_vec(task['target'], 3)} m"
    sim_time, wall = summary["simulated_time"], summary["wall_time"]
    speed = f" ({sim_time / wall:.1f}× real time)" if wall > 0 else ""
    frames = f"{summary['frames']}"
    if summary.get("dt"):
        frames += f" ({summary['steps']} steps of {1000 * summary['dt']:.3g} ms)"
    rows = [
        ("scenario", str(summary["scenario"])),
        ("arm", f"{arm['num_joints']} joints (link lengths {lengths} m)"),
        ("task", task_text),
        ("controller", str(summary["controller"])),
        ("frames", frames),
        ("simulated", f"{sim_time:.3f} s"),
        ("wall time", f"{wall:.3f} s{speed}"),
    ]
    if summary["final_tip"] is not None:
        rows.append(("final tip", f"{_fmt_vec(summary['final_tip'])} m"))
    _rows(rows)
    _print_metrics(summary, registry)


def _print_metrics(report: Mapping[str, Any], registry: Registry | None = None) -> None:
    """The ``metrics`` block of a run summary or a log description (with the units
    the metric sets in ``registry`` declare)."""
    metric_rows = _metrics_rows(report["metrics"], registry)
    if metric_rows:
        print("metrics")
        _rows(metric_rows, indent="  ")
    elif report["metrics_unavailable"]:
        print(f"metrics: unavailable ({report['metrics_unavailable']})")


def _save(log: StateLog, path: Path) -> None:
    try:
        log.save(path)
    except SaveRefusedError as exc:
        raise _InputError(str(exc)) from exc
    except (OSError, TypeError, ValueError) as exc:
        raise _InputError(f"cannot save the log to {path}: {exc}") from exc


def _report_divergence(exc: SimulationError, save: Path | None) -> int:
    _error(f"run failed: {exc}")
    if save is not None and exc.log is not None and len(exc.log):
        _save(exc.log, save)
        _error(f"saved the {len(exc.log)} frames recorded before the failure to {save}")
    elif save is not None:
        # Failed before the first frame: an empty log would only replace the one there.
        _error(f"nothing was recorded, so {save} was not written")
    return EXIT_RUN_FAILED


def _report_interrupt(exc: RunInterrupted, save: Path | None) -> int:
    if save is not None and len(exc.log):
        _save(exc.log, save)
        _error(f"interrupted; saved the {len(exc.log)} frames simulated so far to {save}")
    else:
        _error("interrupted")
    return EXIT_INTERRUPTED


def _finish_run(
    log: StateLog,
    task: Task | None,
    wall_time: float,
    args: argparse.Namespace,
    registry: Registry,
    label: str | None = None,
) -> dict[str, Any]:
    if args.save is not None:
        _save(log, args.save)
    summary = _run_summary(log, task, wall_time, registry)
    if label is not None:
        summary["scenario"] = label
    summary["saved"] = str(args.save) if args.save is not None else None
    if args.json:
        return summary
    if not args.quiet:
        _print_summary(summary, registry)
        if args.save is not None:
            print(f"saved       {args.save}")
    return summary


def _cmd_run(args: argparse.Namespace, registry: Registry) -> int:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenario = scenario_from_args(args, registry=registry)
    for warning in caught:
        _error(f"warning: {warning.message}")
    start = time.perf_counter()
    try:
        with _progress(not args.quiet) as bar:
            log = run_scenario(scenario, progress=bar, **run_arguments(args))
    except SimulationError as exc:
        return _report_divergence(exc, args.save)
    except RunInterrupted as exc:
        return _report_interrupt(exc, args.save)
    summary = _finish_run(log, scenario.task, time.perf_counter() - start, args, registry)
    if args.json:
        _print_json(summary)
    return EXIT_OK


def _load_log(path: Path) -> StateLog:
    try:
        return StateLog.load(path)
    except LogFormatError as exc:
        raise _InputError(str(exc)) from None


def _cmd_rerun(args: argparse.Namespace, registry: Registry) -> int:
    recorded = _load_log(args.log)
    start = time.perf_counter()
    try:
        with _progress(not args.quiet) as bar:
            log = rerun_log(recorded, registry=registry, progress=bar)
    except SimulationError as exc:
        return _report_divergence(exc, args.save)
    except RunInterrupted as exc:
        return _report_interrupt(exc, args.save)
    task = task_from_log(recorded, registry=registry)
    label = f"{args.log} (embedded config)"
    summary = _finish_run(log, task, time.perf_counter() - start, args, registry, label)
    code = EXIT_OK
    if args.check:
        differences = rerun_differences(recorded, log, registry=registry)
        summary["check"] = {"identical": not differences, "differences": differences}
        exact, skipped = rerun_standard(recorded, registry=registry)
        if not args.json:
            if differences:
                print(f"re-run DIFFERS from the recording {args.log}:")
                for line in differences:
                    print(f"  {line}")
            elif not args.quiet:
                standard = "bit for bit" if exact else "within tolerance"
                note = f" (skipping volatile channels {', '.join(skipped)})" if skipped else ""
                print(f"re-run matches the recording {standard}{note}")
        code = EXIT_RUN_FAILED if differences else EXIT_OK
    if args.json:
        _print_json(summary)
    return code


# --------------------------------------------------------------------------------------
# export-config / validate
# --------------------------------------------------------------------------------------
def _cmd_export_config(args: argparse.Namespace, registry: Registry) -> int:
    log = _load_log(args.log)
    try:
        path = export_scenario_toml(log, args.output, force=args.force)
    except SaveRefusedError as exc:
        raise _InputError(str(exc)) from exc
    except (OSError, ValueError) as exc:
        raise _InputError(f"cannot write {args.output}: {exc}") from exc
    print(f"wrote {path}")
    return EXIT_OK


def _validate_file(path: Path, registry: Registry) -> dict[str, Any]:
    """One file's validation result, as `validate --json` reports it."""
    result: dict[str, Any] = {"file": str(path), "ok": True, "problems": [], "warnings": []}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            scenario = load_scenario(path, registry=registry)
    except ConfigError as exc:
        exc = exc.with_source(exc.source or str(path))
        result["ok"] = False
        result["problems"] = [
            {"path": format_path(p.path) if p.path else "", "message": p.message}
            for p in exc.problems
        ]
        result["more_problems"] = exc.more
        result["text"] = str(exc)
        return result
    result["task"] = scenario.task.type if scenario.task is not None else None
    result["controller"] = scenario.controller_type
    result["warnings"] = [str(warning.message) for warning in caught]
    return result


def _cmd_validate(args: argparse.Namespace, registry: Registry) -> int:
    results = [_validate_file(path, registry) for path in args.files]
    bad = sum(not result["ok"] for result in results)
    if args.json:
        _print_json({"valid": not bad, "files": results})
        return EXIT_USAGE if bad else EXIT_OK
    for result in results:
        path = result["file"]
        if not result["ok"]:
            print(result["text"])
            continue
        parts = []
        if result["task"] is not None:
            parts.append(f"task {result['task']}")
        if result["controller"] is not None:
            parts.append(f"controller {result['controller']}")
        detail = f" ({', '.join(parts)})" if parts else " (robot only)"
        print(f"{path}: ok{detail}")
        for warning in result["warnings"]:
            print(f"{path}: warning: {warning}")
    if len(args.files) > 1:
        print(
            f"{bad} of {len(args.files)} files have problems"
            if bad
            else f"all {len(args.files)} files are valid"
        )
    if bad:
        _plugin_note(registry)
    return EXIT_USAGE if bad else EXIT_OK


# --------------------------------------------------------------------------------------
# plugins
# --------------------------------------------------------------------------------------
def _runtime_info(registry: Registry) -> PluginInfo | None:
    provides: dict[str, list[str]] = {}
    for (kind, name), provider in registry.providers.items():
        if provider == RUNTIME_PROVIDER:
            provides.setdefault(kind, []).append(name)
    if not provides:
        return None
    return PluginInfo(RUNTIME_PROVIDER, provides={k: tuple(v) for k, v in provides.items()})


def _plugin_infos(registry: Registry) -> list[PluginInfo]:
    infos = list(registry.plugins)
    runtime = _runtime_info(registry)
    return infos + ([runtime] if runtime is not None else [])


def _marked(registry: Registry, kind: str, names: Sequence[str]) -> list[str]:
    """``names``, each one another plugin also provides marked as unusable."""
    return [
        f"{name} (AMBIGUOUS: unusable)" if (kind, name) in registry.conflicts else name
        for name in names
    ]


def _cmd_plugins(args: argparse.Namespace, registry: Registry) -> int:
    infos = _plugin_infos(registry)
    if args.json:
        _print_json([info.to_dict() for info in infos])
        return EXIT_OK
    if not infos:
        hint = ""
        if os.environ.get("SKELARM_LOAD_PLUGINS") is not None:
            hint = " (SKELARM_LOAD_PLUGINS is set and selects none)"
        print(
            f"no skelarm plugins loaded{hint}; `pip install skelarm[all]` installs the built-in ones"
        )
        return EXIT_OK
    table = [("PLUGIN", "DISTRIBUTION", "VERSION", "PROVIDES")]
    for info in infos:
        if info.error:
            provides = f"FAILED: {info.error}"
        else:
            provides = "; ".join(
                f"{kind}: {', '.join(_marked(registry, kind, names))}"
                for kind, names in info.provides.items()
            )
        table.append(
            (info.name, info.distribution or "—", info.version or "—", provides or "(nothing)")
        )
    widths = [max(len(row[i]) for row in table) for i in range(3)]
    for row in table:
        print("  ".join(cell.ljust(widths[i]) for i, cell in enumerate(row[:3])) + "  " + row[3])
    failed = registry.errors
    if failed:
        print(
            f"\n{len(failed)} plugin(s) failed to load and were skipped "
            "(SKELARM_STRICT_PLUGINS=1 raises instead; SKELARM_DISABLE_PLUGINS=name hides one)"
        )
    return EXIT_OK


# --------------------------------------------------------------------------------------
# info
# --------------------------------------------------------------------------------------
def _log_info(log: StateLog, path: Path, registry: Registry) -> dict[str, Any]:
    times = log.time if "time" in log else np.zeros(0)
    geometry = log.geometry or {}
    links = geometry.get("links", [])
    config = log.extra.get("source_config", {})
    config = config if isinstance(config, Mapping) else {}
    info: dict[str, Any] = {
        "file": str(path),
        "producer": log.producer,
        "created_at": log.created_at,
        "schema_version": log.schema_version,
        "frames": len(log),
        "duration": float(times[-1] - times[0]) if len(times) else 0.0,
        "channels": [
            {
                "name": name,
                "unit": log.info(name).unit,
                "label": log.info(name).label,
                "columns": list(log.info(name).columns),
                "shape": list(log[name].shape),
            }
            for name in log.channels
        ],
        "arm": {
            "num_joints": len(links),
            "base_length": geometry.get("base_length"),
            "lengths": [link.get("length") for link in links],
            "masses": [link.get("mass") for link in links],
        },
        "task": config.get("task"),
        "controller": config.get("controller"),
        "run": log.extra.get("run"),
        "provenance": log.extra.get("provenance"),
    }
    metrics, why = _safe_metrics(log, registry) if config else ({}, None)
    info["metrics"] = metrics
    info["metrics_unavailable"] = why
    return info


def _table_text(table: Any) -> str:
    if not isinstance(table, Mapping):
        return "—"
    kind = table.get("type", "?")
    rest = ", ".join(f"{k} = {_short(v)}" for k, v in table.items() if k != "type")
    return f"{kind}" + (f" ({rest})" if rest else "")


_RUN_UNITS = {"dt": "s", "duration": "s"}


def _run_value(key: str, value: Any) -> str:
    """One row of ``skelarm info``'s run section: a number as `skelarm run` prints it
    (a run's duration summed over steps is 35.160000000000004), with its unit."""
    if isinstance(value, float) and key in _RUN_UNITS:
        return f"{_fmt_value(value)} {_RUN_UNITS[key]}"
    return _short(value)


def _short(value: Any, limit: int = 40) -> str:
    text = json.dumps(value, default=_json_default)
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _cmd_info(args: argparse.Namespace, registry: Registry) -> int:
    log = _load_log(args.log)
    info = _log_info(log, args.log, registry)
    if args.json:
        _print_json(info)
        return EXIT_OK
    arm = info["arm"]
    arm_text = f"{arm['num_joints']} joints"
    if arm["num_joints"]:
        arm_text += (
            f", base {_fmt_value(arm['base_length'])} m, lengths "
            f"{', '.join(_fmt_value(v) for v in arm['lengths'])} m, masses "
            f"{', '.join(_fmt_value(v) for v in arm['masses'])} kg"
        )
    _rows(
        [
            ("file", info["file"]),
            ("producer", info["producer"]),
            ("created", info["created_at"]),
            ("schema", str(info["schema_version"])),
            ("frames", f"{info['frames']} ({info['duration']:.4g} s)"),
            ("arm", arm_text),
            ("task", _table_text(info["task"])),
            ("controller", _table_text(info["controller"])),
        ]
    )
    run = info["run"] or {}
    if run:
        keys = ("dt", "duration", "steps", "enforce_limits", "grav_vec", "friction", "started_at")
        print("run")
        _rows([(key, _run_value(key, run[key])) for key in keys if key in run], indent="  ")
    print("channels")
    _rows(
        [
            (
                ch["name"],
                f"{(ch['unit'] or '-'):<7} {tuple(ch['shape'])!s:<12} {ch['label']}"
                + (f" [{', '.join(ch['columns'])}]" if ch["columns"] else ""),
            )
            for ch in info["channels"]
        ],
        indent="  ",
    )
    provenance = info["provenance"] or {}
    if provenance:
        print("provenance")
        plugins = provenance.get("plugins", {})
        rows = [(k, str(v)) for k, v in provenance.items() if k != "plugins"]
        rows += [(f"plugin {k}", str(v)) for k, v in plugins.items()]
        _rows(rows, indent="  ")
    _print_metrics(info, registry)
    return EXIT_OK


# --------------------------------------------------------------------------------------
# The parser
# --------------------------------------------------------------------------------------
def _subparser(
    subparsers: Any, name: str, help_text: str, example: str, handler: Handler, *, exits: str
) -> argparse.ArgumentParser:
    codes = textwrap.fill(f"exit codes: {exits}.", width=79, subsequent_indent="  ")
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name,
        help=help_text,
        description=help_text[:1].upper() + help_text[1:] + ".",
        epilog=f"example:\n  {example}\n\n{codes}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(handler=handler)
    return parser


def _add_output_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--save", type=Path, metavar="LOG", help="write the run log (.sklog.npz) here"
    )
    parser.add_argument(
        "--quiet",
        "-q",
        action="store_true",
        help="print nothing on success (a failed --check still lists the differences)",
    )
    parser.add_argument("--json", action="store_true", help="print the summary and metrics as JSON")


def _plugin_handler(name: str, spec: Any, provider: str | None) -> Handler:
    def handler(args: argparse.Namespace, registry: Registry) -> int:
        try:
            code = spec.run(args)
        except ConfigError:
            raise
        except Exception as exc:
            _error(
                f"skelarm {name}: the command (from {provider}) failed: {type(exc).__name__}: {exc}"
            )
            return EXIT_RUN_FAILED
        if code is None:
            return EXIT_OK
        if isinstance(code, bool) or not isinstance(code, int):
            _error(
                f"skelarm {name}: the command (from {provider}) returned {code!r}, "
                "not an exit code (an int or None)"
            )
            return EXIT_RUN_FAILED
        return code

    return handler


def _broken_handler(name: str, provider: str | None, reason: str) -> Handler:
    def handler(args: argparse.Namespace, registry: Registry) -> int:
        _error(f"skelarm {name}: this plugin command (from {provider}) is broken: {reason}")
        return EXIT_RUN_FAILED

    return handler


def _add_plugin_commands(subparsers: Any, registry: Registry) -> None:
    for name, spec in sorted(registry.commands.items()):
        provider = registry.provider_of("command", name)
        if name in BUILTIN_COMMANDS:
            _error(
                f"warning: plugin {provider} provides a command {name!r}, which is built in; ignored"
            )
            continue
        parser = subparsers.add_parser(
            name, help=f"{spec.help} [{provider}]", description=spec.help, allow_abbrev=False
        )
        try:
            spec.configure(parser)
        except Exception as exc:  # a broken plugin must not break the other commands
            reason = f"{type(exc).__name__}: {exc}"
            _error(f"warning: cannot set up the command {name!r} from {provider}: {reason}")
            parser.set_defaults(handler=_broken_handler(name, provider, reason))
        else:
            parser.set_defaults(handler=_plugin_handler(name, spec, provider))


def build_parser(registry: Registry) -> argparse.ArgumentParser:
    """The ``skelarm`` argument parser, with the subcommands of ``registry``'s plugins."""
    parser = argparse.ArgumentParser(
        prog="skelarm",
        description="Simulate and control planar robot arms.",
        epilog=(
            "examples:\n"
            "  skelarm run examples/reach.toml --save reach.sklog.npz\n"
            "  skelarm rerun reach.sklog.npz --check\n"
            "  skelarm plugins\n\n"
            "exit codes: 0 ok, 1 run failed, 2 bad usage or bad input, 130 interrupted.\n"
            "Run `skelarm COMMAND --help` for a command's options."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=version_text())
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = _subparser(
        subparsers,
        "run",
        "run a scenario and print a summary with the task's metrics",
        "skelarm run examples/reach.toml --save reach.sklog.npz --duration 3 --pose 20,45",
        _cmd_run,
        exits="0 ok, 1 the run failed: it diverged or its controller raised, 2 bad usage or "
        f"bad input (one line per problem), {_INTERRUPTED}; on 1 and 130, --save still "
        "writes the frames so far",
    )
    add_scenario_arguments(run, active=True)
    run.add_argument(
        "--dt",
        type=_positive_seconds,
        metavar="S",
        help="integration step in seconds (default: [simulator].dt)",
    )
    run.add_argument(
        "--loop",
        choices=("auto", "compiled", "interpreted", "python"),
        default=None,
        help=(
            "the run path: 'compiled' (the whole run in one compiled call), 'interpreted' "
            "(that loop as plain Python: no numba, best for short runs), 'python' (the "
            "step-by-step reference loop); default 'auto': the quicker of compiled and "
            "interpreted. Same results on every path; the log's run.loop says which ran"
        ),
    )
    run.add_argument(
        "--python-loop",
        action="store_true",
        help="the same as --loop python",
    )
    _add_output_flags(run)

    rerun = _subparser(
        subparsers,
        "rerun",
        "re-simulate a run from the config embedded in its log",
        "skelarm rerun reach.sklog.npz --check",
        _cmd_rerun,
        exits="0 ok (with --check: the re-run matches), 1 the re-run differs from the "
        "recording (--check) or failed, 2 bad usage, a file that is not a skelarm log "
        f"or a log without an embedded config, {_INTERRUPTED}",
    )
    rerun.add_argument(
        "log", metavar="LOG", type=Path, help="a .sklog.npz written by `skelarm run`"
    )
    rerun.add_argument(
        "--check", action="store_true", help="compare with the recording; exit 1 when they differ"
    )
    _add_output_flags(rerun)

    export = _subparser(
        subparsers,
        "export-config",
        "write the scenario embedded in a log as an editable TOML file",
        "skelarm export-config reach.sklog.npz -o edited.toml",
        _cmd_export_config,
        exits="0 written, 2 bad usage, a file that is not a skelarm log, a log without an "
        "embedded config, or FILE exists (without --force: nothing is written)",
    )
    export.add_argument(
        "log", metavar="LOG", type=Path, help="a .sklog.npz written by `skelarm run`"
    )
    export.add_argument(
        "-o", "--output", type=Path, required=True, metavar="FILE", help="TOML file to write"
    )
    export.add_argument(
        "--force", action="store_true", help="replace FILE if it already exists (never by default)"
    )

    validate = _subparser(
        subparsers,
        "validate",
        "check scenario files and list every problem (exit 2 if any)",
        "skelarm validate examples/*.toml",
        _cmd_validate,
        exits="0 every file is valid (warnings do not count), 2 some file has a problem, "
        "or bad usage",
    )
    validate.add_argument("files", metavar="FILE", type=Path, nargs="+", help="scenario TOML files")
    validate.add_argument(
        "--json",
        action="store_true",
        help="print {valid, files: [{file, ok, problems: [{path, message}], warnings, ...}]}",
    )

    plugins = _subparser(
        subparsers,
        "plugins",
        "list the loaded plugins, what each provides, and load errors",
        "SKELARM_DISABLE_PLUGINS=gui skelarm plugins --json",
        _cmd_plugins,
        exits="0 listed (a plugin that failed to load is listed as FAILED), 2 bad usage",
    )
    plugins.add_argument("--json", action="store_true", help="print a JSON list")

    info = _subparser(
        subparsers,
        "info",
        "describe a run log: channels, arm, task, controller, provenance, metrics",
        "skelarm info reach.sklog.npz",
        _cmd_info,
        exits="0 ok, 2 bad usage or a file that is not a skelarm log",
    )
    info.add_argument("log", metavar="LOG", type=Path, help="a .sklog.npz file")
    info.add_argument("--json", action="store_true", help="print as JSON")

    add_data_commands(subparsers, _subparser)  # examples, export-data, plot
    _add_plugin_commands(subparsers, registry)
    return parser


def _show_warning(
    message: Any, category: Any, filename: Any, lineno: Any, file: Any = None, line: Any = None
) -> None:
    # Users see "warning: joint 2: 200.0 deg -> 180.0 deg", not a source location.
    print(f"warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``skelarm`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    if arguments == ["--version"]:  # answered from package metadata: no plugin is loaded
        print(version_text())
        return EXIT_OK
    registry = get_registry()
    parser = build_parser(registry)
    try:
        args = parser.parse_args(arguments)
    except SystemExit as exc:  # argparse: --help / --version (0) or a usage error (2)
        return (
            exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)
        )
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    for line in registry.conflict_warnings():
        _error(f"warning: {line}")
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            return handler(args, registry)
        except ConfigError as exc:
            _error(str(exc))
            _plugin_note(registry)
            return EXIT_USAGE
        except _InputError as exc:
            _error(str(exc))
            return EXIT_USAGE
        except PluginError as exc:
            _error(str(exc))
            return EXIT_RUN_FAILED
        except KeyboardInterrupt:
            _error("interrupted")
            return EXIT_INTERRUPTED
        except BrokenPipeError:
            # The reader went away (`skelarm info LOG | head`): not an error of ours.
            # Point stdout at devnull so the interpreter's final flush stays quiet.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
