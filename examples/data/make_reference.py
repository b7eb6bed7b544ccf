"""Generate ``reach_reference.sklog.npz``: a recorded reach with sensor noise, for the tracking examples.

    uv run python examples/data/make_reference.py            # writes examples/data/reach_reference.sklog.npz
    uv run python examples/data/make_reference.py --output other.sklog.npz

The recording: the two-link arm of ``examples/ellipse.toml`` reaches from q = (34.4°,
57.3°) to the tip point (0.55, 1.21) m in 2 s (minimum-jerk path, computed torque),
then holds for 0.5 s. The run (dt = 2 ms) is kept at 100 Hz, as a teach recorder would
sample it, and measurement noise is added: Gaussian joint-angle noise of σ = 0.1°
(seeded, so the file is the same every time), with the tip recomputed from the noisy
angles (σ ≈ 2–3 mm at the tip). The noisy ``q``, ``dq`` and ``tip`` channels are what
``examples/track_recorded.toml`` (tip path) and ``examples/track_recorded_joints.toml``
(joint angles) follow, with a filter to take the noise out again.

Needs skelarm-tasks-reaching and skelarm-ctrl-classic (installed with the workspace).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skelarm import StateLog, run_scenario, scenario_from_config, tip_position

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "reach_reference.sklog.npz"
SEED = 20240611
RATE_HZ = 100.0
NOISE_DEG = 0.1
REACH_S = 2.0
HOLD_S = 0.5

SCENARIO = {
    "skeleton": {
        "base_length": 0.0,
        "link": [
            {"length": 1.0, "mass": 1.0, "inertia": 0.1, "com": [0.5, 0.0]},
            {"length": 0.8, "mass": 0.8, "inertia": 0.05, "com": [0.4, 0.0]},
        ],
    },
    "initial": {"q": [34.4, 57.3]},
    "task": {
        "type": "reaching",
        "target": [0.55, 1.21],
        "duration": REACH_S,
        "schedule": "minimum_jerk",
    },
    "simulator": {"dt": 0.002},
    "controller": {"type": "computed_torque", "kp": 200.0, "kd": 30.0},
}


def make_reference() -> StateLog:
    """The noisy 100 Hz recording of the reach described in the module docstring."""
    scenario = scenario_from_config(SCENARIO, source="make_reference.py")
    run = run_scenario(scenario, duration=REACH_S + HOLD_S)
    step = round(1.0 / (RATE_HZ * scenario.simulator.dt))
    rows = slice(None, None, step)
    rng = np.random.default_rng(SEED)
    q = run["q"][rows] + rng.normal(0.0, math.radians(NOISE_DEG), run["q"][rows].shape)
    log = StateLog.from_channels(
        {
            "time": run.time[rows],
            "q": q,
            "dq": run["dq"][rows],
            "tip": tip_position(scenario.skeleton.model, q),
        },
        geometry=scenario.skeleton,
        producer="examples/data/make_reference.py",
        extra={
            "description": "reach with added joint-angle noise, for the tracking examples",
            "noise_deg": NOISE_DEG,
            "seed": SEED,
            "rate_hz": RATE_HZ,
        },
        created_at="2024-06-11T00:00:00+00:00",  # fixed, so regenerating gives the same file
    )
    for name, unit, label in (
        ("time", "s", "time"),
        ("q", "rad", "joint angles"),
        ("dq", "rad/s", "joint velocities"),
        ("tip", "m", "tip position"),
    ):
        log.declare(name, unit=unit, label=label)
    return log


def main(argv: Sequence[str] | None = None) -> int:
    """Write the reference log (``--output``, default next to this script)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=OUTPUT, help="where to write the log")
    args = parser.parse_args(argv)
    log = make_reference()
    log.save(args.output)
    print(f"wrote {len(log)} samples ({log.time[-1]:.2f} s at {RATE_HZ:g} Hz) to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
