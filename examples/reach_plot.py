"""Run a reach and save a plot of the tip path and the tip speed.

    uv run python examples/reach_plot.py                       # examples/reach.toml -> reach_plot.png
    uv run python examples/reach_plot.py examples/reach_four_joint.toml --output four.png

Left: the tip's path, the planned straight line and the target ring (its tolerance).
Right: the tip speed ‖J(q) q̇‖ over time — the bell shape of a minimum-jerk reach.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt
import numpy as np

from skelarm import ConfigError, jacobian, load_scenario, run_metrics, run_scenario


def main(argv: list[str] | None = None) -> int:
    """Run the scenario, plot, save; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).parent
    parser.add_argument("scenario", nargs="?", type=Path, default=here / "reach.toml")
    parser.add_argument("--output", "-o", type=Path, default=Path("reach_plot.png"))
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        log = run_scenario(scenario)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    if scenario.task is None or scenario.task.target is None:
        print(f"{args.scenario}: this script needs a task with a target", file=sys.stderr)
        return 2
    target = scenario.task.target_spec
    tip = log["tip"]
    model = scenario.skeleton.model
    speed = np.linalg.norm(np.einsum("kij,kj->ki", jacobian(model, log["q"]), log["dq"]), axis=1)

    fig, (ax_path, ax_speed) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax_path.plot(*scenario.skeleton.points.T, "o-", color="0.75", label="arm at start")
    ax_path.plot(*log.skeleton(len(log) - 1).points.T, "o-", color="0.4", label="arm at end")
    ax_path.plot(*np.array([tip[0], target.pos]).T, "--", color="gray", label="planned path")
    ax_path.plot(tip[:, 0], tip[:, 1], color="tab:blue", label="tip path")
    if target.tolerance:
        ring = plt.Circle(tuple(target.pos), target.tolerance, fill=False, color=target.color)
        ax_path.add_patch(ring)
    ax_path.plot(
        *target.pos, "+", color=target.color, markersize=12, label=target.label or "target"
    )
    ax_path.set(xlabel="x (m)", ylabel="y (m)", title="tip path", aspect="equal")
    ax_path.legend(loc="best", fontsize="small")

    ax_speed.plot(log.time, speed, color="tab:blue")
    ax_speed.set(xlabel="time (s)", ylabel="tip speed (m/s)", title="tip speed")
    ax_speed.grid(True, alpha=0.3)

    reach = run_metrics(log).get("reach", {})
    if reach:
        fig.suptitle(
            f"{args.scenario.name}: final error {1000 * reach['final_tip_error']:.3f} mm, "
            f"peak speed {reach['peak_tip_speed']:.3f} m/s at {reach['peak_tip_speed_time']:.2f} s"
        )
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"saved {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
