"""Opening windows: `prepare_scenario` (a path or a scenario plus the seed scripts'
overrides) and `launch` (open the window that fits, run the Qt event loop)."""

from __future__ import annotations

import copy
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from skelarm import Registry, Scenario, load_scenario, scenario_from_config
from skelarm.scenario import apply_overrides

__all__ = ["launch", "open_window", "prepare_scenario", "scenario_reloader"]


def prepare_scenario(
    scenario_or_path: Scenario | str | Path,
    *,
    task: str | Path | dict[str, Any] | None = None,
    controller: str | Path | dict[str, Any] | None = None,
    initial: str | Path | dict[str, Any] | None = None,
    pose: Sequence[float] | None = None,
    enforce_limits: bool | None = None,
    registry: Registry | None = None,
) -> Scenario:
    """Load a scenario (or re-derive a given one) with override files/tables, a pose
    (degrees) and ``enforce_limits`` (False for ``--no-joint-limits``).

    Overrides are merged into the config itself, so an exported recording carries
    them and re-runs the same way. Raises `skelarm.ConfigError`.
    """
    limits = None if enforce_limits is None else {"enforce_limits": bool(enforce_limits)}
    if isinstance(scenario_or_path, Scenario):
        if (
            task is None
            and controller is None
            and initial is None
            and pose is None
            and limits is None
        ):
            return scenario_or_path
        base = scenario_or_path
        # The tables an override file supplies are blamed on that file, not the base.
        config, sources = apply_overrides(
            base.config, task=task, controller=controller, initial=initial, pose=pose
        )
        source, reg = base.source, registry or base.registry
    else:
        path = Path(scenario_or_path)
        scn = load_scenario(
            path, task=task, controller=controller, initial=initial, pose=pose, registry=registry
        )
        if limits is None:
            return scn
        config, source, reg, sources = scn.config, scn.source, scn.registry, {}
    config = copy.deepcopy(config)
    if limits is not None:
        config["simulator"] = {**config.get("simulator", {}), **limits}
    return scenario_from_config(
        config, source=source, registry=reg, controlled=False, sources=sources
    )


def scenario_reloader(
    path: str | Path, registry: Registry, **overrides: Any
) -> Callable[[], Scenario]:
    """F5's loader of the scenario at ``path`` with the `prepare_scenario` ``overrides``:
    through ``registry``'s reference-keeping copy (`skelarm_gui.references.memo_registry`,
    the one the window's session uses), so an unchanged task's reference is the one the
    window has, and a new one is built where the window asks (its worker thread)."""
    from skelarm_gui.references import memo_registry

    kept = memo_registry(registry)
    given = {key: value for key, value in overrides.items() if key != "registry"}

    def reload() -> Scenario:
        return prepare_scenario(path, registry=kept, **given)

    return reload


def open_window(
    scenario: Scenario,
    *,
    kind: str = "auto",
    show_com: bool = False,
    speed: float = 1.0,
    record: bool = True,
    paused: bool = False,
    reloader: Any = None,
) -> Any:
    """Create (not show) the window for ``scenario``: ``kind`` is ``"simulator"``,
    ``"sandbox"``, ``"inspector"`` or ``"auto"`` (the simulator for a controlled
    scenario, the dynamics sandbox for a robot-only file)."""
    from skelarm_gui.scene import ensure_application

    ensure_application()
    if kind == "auto":
        controlled = scenario.task is not None and scenario.controller_config is not None
        kind = "simulator" if controlled else "sandbox"
    if kind == "simulator":
        from skelarm_gui.simulator import SimulatorWindow

        return SimulatorWindow(
            scenario,
            show_com=show_com,
            speed=speed,
            record=record,
            paused=paused,
            reloader=reloader,
        )
    if kind == "sandbox":
        from skelarm_gui.sandbox import DynamicsSandbox

        return DynamicsSandbox(scenario, show_com=show_com, speed=speed, paused=paused)
    if kind == "inspector":
        from skelarm_gui.inspector import KinematicsInspector

        return KinematicsInspector(scenario, show_com=show_com)
    raise ValueError(f"unknown window kind {kind!r} (simulator, sandbox, inspector, auto)")


def launch(
    scenario_or_path: Scenario | str | Path,
    *,
    show_com: bool = False,
    speed: float = 1.0,
    kind: str = "auto",
    record: bool = True,
    paused: bool = False,
    reload: Any = None,
    **overrides: Any,
) -> int:
    """Open the window that fits the scenario and run the Qt event loop until it closes.

    ``overrides`` are those of `prepare_scenario` (``task``, ``controller``,
    ``initial``, ``pose``, ``enforce_limits``, ``registry``). ``reload`` builds the
    scenario again for F5 (default: the same path and overrides, or the scenario's
    file). Returns the exit code:
    2 (with a message on stderr saying how to run headless) when there is no display.
    Raises `skelarm.ConfigError` for a bad scenario (before any window opens).
    """
    scenario = prepare_scenario(scenario_or_path, **overrides)
    from skelarm_gui.scene import (
        DisplayUnavailable,
        ensure_application,
        require_display,
        run_until_closed,
    )

    try:
        require_display()
    except DisplayUnavailable as exc:
        print(str(exc), file=sys.stderr)
        return 2
    app = ensure_application()
    if reload is None and not isinstance(scenario_or_path, Scenario):
        reload = scenario_reloader(scenario_or_path, scenario.registry, **overrides)

    window = open_window(
        scenario,
        kind=kind,
        show_com=show_com,
        speed=speed,
        record=record,
        paused=paused,
        reloader=reload,
    )
    window.show()
    return run_until_closed(app, "skelarm-gui")
