"""Compare the human-like reaching controllers on the seed reach (examples/reach.toml).

Runs computed torque and the five endpoint laws of skelarm-ctrl-reaching on the same
arm, start pose and target, prints a table of the human-likeness and reach metrics,
and saves one figure of the tip paths and the tip speed profiles.

    uv run python examples/compare_reaching.py                 # -> docs/images/reaching_comparison.png
    uv run python examples/compare_reaching.py --output cmp.png --duration 3

Each endpoint law uses its override file in examples/controllers/ (tuned to finish the
2 s reach); computed torque tracks the task's minimum-jerk reference.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: the script only writes a file

import matplotlib.pyplot as plt
import numpy as np

from skelarm import StateLog, load_scenario, run_metrics, run_scenario
from skelarm_ctrl_reaching.metrics import tip_speed

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "reach.toml"
DEFAULT_OUTPUT = HERE.parent / "docs" / "images" / "reaching_comparison.png"

CONTROLLERS = [
    ("computed_torque", "computed torque (reference)", "black", "--"),
    ("virtual_spring_damper", "virtual spring-damper", "tab:red", "-"),
    ("time_varying_stiffness", "time-varying stiffness", "tab:orange", "-"),
    ("online_shaping", "online shaping", "tab:green", "-"),
    ("position_dependent_shaping", "position-dependent shaping", "tab:blue", "-"),
    ("adaptive_shaping", "adaptive shaping", "tab:purple", "-"),
]

COLUMNS = [
    # (header, metric set, metric name, format)
    ("reached", "reach", "time_to_reach", "{:.2f} s"),
    ("straightness", "human_likeness", "path_straightness", "{:.4f}"),
    ("max dev", "human_likeness", "max_path_deviation", "{:.1f} mm"),
    ("peaks", "human_likeness", "speed_peaks", "{:d}"),
    ("t_peak/T", "human_likeness", "peak_speed_time_ratio", "{:.2f}"),
    ("v_max", "human_likeness", "peak_speed", "{:.2f} m/s"),
    ("a_init", "human_likeness", "peak_initial_acceleration", "{:.1f} m/s²"),
]


def run_all(duration: float | None) -> dict[str, tuple[StateLog, dict[str, dict[str, object]]]]:
    """Run every controller on the seed reach: {type: (log, metrics)}."""
    results = {}
    for name, *_ in CONTROLLERS:
        scenario = load_scenario(SCENARIO, controller=HERE / "controllers" / f"{name}.toml")
        log = run_scenario(scenario, duration=duration)
        results[name] = (log, run_metrics(log, registry=scenario.registry))
    return results


def _cell(metrics: dict[str, dict[str, object]], group: str, key: str, fmt: str) -> str:
    value = metrics.get(group, {}).get(key)
    if value is None:
        return "—"
    if key == "max_path_deviation":
        value = 1000.0 * float(value)  # type: ignore[arg-type]
    return fmt.format(value)


def metrics_table(results: dict[str, tuple[StateLog, dict[str, dict[str, object]]]]) -> str:
    """The metrics of every run as a fixed-width text table."""
    headers = ["controller"] + [header for header, *_ in COLUMNS]
    rows = [
        [name] + [_cell(metrics, group, key, fmt) for _, group, key, fmt in COLUMNS]
        for name, (_, metrics) in results.items()
    ]
    widths = [max(len(row[i]) for row in [headers, *rows]) for i in range(len(headers))]
    lines = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in [headers, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def comparison_figure(
    results: dict[str, tuple[StateLog, dict[str, dict[str, object]]]], output: Path
) -> Path:
    """Tip paths (with the straight line and the target ring) and speed profiles, side by side."""
    scenario = load_scenario(SCENARIO)
    target = scenario.task.target_spec
    start = scenario.skeleton.tip
    fig, (paths, speeds) = plt.subplots(
        1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1, 1.25]}
    )

    paths.plot(*np.stack([start, target.pos]).T, color="0.6", lw=1, ls=":", label="straight line")
    if target.tolerance is not None:  # no tolerance: no ring (nothing is "reached")
        ring = plt.Circle(
            target.pos, target.tolerance, fill=False, color="purple", lw=1.5, zorder=5
        )
        paths.add_patch(ring)
        target_label = f"target (±{1000 * target.tolerance:.0f} mm)"
    else:
        target_label = "target"
    paths.plot(*target.pos, marker="+", color="purple", ms=10, label=target_label)
    paths.plot(*start, marker="o", color="0.3", ms=5, label="start")
    for name, label, color, style in CONTROLLERS:
        log = results[name][0]
        paths.plot(log["tip"][:, 0], log["tip"][:, 1], color=color, ls=style, lw=1.6, label=label)
        speed = tip_speed(log.time, log["tip"])
        speeds.plot(log.time, speed, color=color, ls=style, lw=1.6, label=label)

    paths.set_aspect("equal", adjustable="datalim")
    paths.set_xlabel("x (m)")
    paths.set_ylabel("y (m)")
    paths.set_title("tip paths")
    paths.grid(alpha=0.3)
    paths.legend(fontsize=8, loc="upper left")

    speeds.set_xlabel("time (s)")
    speeds.set_ylabel("tip speed (m/s)")
    speeds.set_title("tip speed profiles")
    speeds.set_xlim(0.0, float(results[CONTROLLERS[0][0]][0].time[-1]))
    speeds.set_ylim(bottom=0.0)
    speeds.grid(alpha=0.3)
    speeds.legend(fontsize=8, loc="upper right")

    fig.suptitle(
        "Reaching from the seed pose to (0.55, 1.21) m: computed torque vs human-like endpoint laws"
    )
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=120)
    plt.close(fig)
    return output


def main(argv: list[str] | None = None) -> int:
    """Run the comparison, print the table, save the figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="figure file (PNG)")
    parser.add_argument(
        "--duration", type=float, default=None, help="run length in s (default: the task's)"
    )
    args = parser.parse_args(argv)
    results = run_all(args.duration)
    print(metrics_table(results))
    print(f"\nfigure: {comparison_figure(results, args.output)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
