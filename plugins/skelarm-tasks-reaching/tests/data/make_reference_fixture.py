"""Write ``reference_fixture.npz``: reaching references as the single builder made them.

    uv run python plugins/skelarm-tasks-reaching/tests/data/make_reference_fixture.py

The file pins the floats of `build_reaching_reference` (the single builder a scenario
calls) so that a faster path IK or rates kernel can be checked against the references
the code before it built, to the last bit (`test_reaching_reference_fixture.py`), not
against itself. It was written by the code of commit c630fc4 (main before the fused
path-and-rates pass); regenerate it only for a change that means to move the floats.

Two kinds of case, all seeded:

* ``small``: short reaches (0.2–0.5 s, dt 4–40 ms, so the large steps make the IK
  polish its predictions, not only check them) of a two-, a three- (joint limits in
  the way of some) and a four-joint arm (with a base link), from perturbed start
  poses, every schedule and IK method, some with a blended start (`blended_path`,
  the conversion's other way in); the arrays themselves are stored (``small_floats``:
  each case's q_r, q̇_r, q̈_r flattened, case after case).
* ``study``: the 1000-variant benchmark's reaches (``examples/reach.toml``'s arm,
  2 s at 2 ms, targets uniform in [0.45, 0.7] × [1.0, 1.3] m); only the SHA-256 of
  each reference's bytes is stored (1001 samples each), the first one's arrays in full too.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from skelarm import ArmModel, ConfigError, Skeleton, lazyjit
from skelarm.config import load_toml
from skelarm.scenario import scenario_from_config
from skelarm.task import Task

HERE = Path(__file__).resolve().parent
OUTPUT = HERE / "reference_fixture.npz"
REACH = HERE.parents[3] / "examples" / "reach.toml"
SEED = 20261218
SMALL = 48
STUDY = 200
SCHEDULES = ("linear", "cubic", "quintic", "minimum_jerk")
METHODS = ("lm_sugihara", "lm", "sr_inverse", "pseudoinverse", "nr")
DTS = (0.004, 0.01, 0.02, 0.04)
ARRAYS = ("value", "rate", "accel")


def arms() -> list[Skeleton]:
    """The fixture's arms (index = the ``arm`` column of a case)."""
    two = ArmModel.from_links([1.0, 0.8], [1.0, 0.8], [0.1, 0.05], [[0.5, 0.0], [0.4, 0.0]])
    three = ArmModel.from_links(
        [0.5, 0.4, 0.3],
        [1.0, 0.8, 0.5],
        [0.03, 0.02, 0.01],
        limits=[[-1.0, 2.5], [0.1, 1.6], [-0.6, 1.2]],
    )
    four = ArmModel.from_links(
        [0.45, 0.4, 0.3, 0.2], [1.2, 1.0, 0.6, 0.3], [0.02, 0.015, 0.006, 0.002], base_length=0.1
    )
    return [
        Skeleton(two, np.deg2rad([34.4, 57.3])),
        Skeleton(three, np.deg2rad([15.0, 45.0, 30.0])),
        Skeleton(four, np.deg2rad([10.0, 40.0, 30.0, 15.0])),
    ]


def base_task() -> Task:
    """``examples/reach.toml``'s reaching task (its tolerance and label play no part)."""
    config = load_toml(REACH)
    del config["controller"]
    task = scenario_from_config(config, controlled=False).task
    assert task is not None
    return task


def small_case(rng: np.random.Generator, task: Task, skeletons: list[Skeleton]) -> dict[str, Any]:
    """One short reach's inputs (plain numbers)."""
    arm = int(rng.integers(len(skeletons)))
    skeleton = skeletons[arm]
    n = skeleton.num_joints
    q0 = skeleton.model.clip(skeleton.q + rng.uniform(-0.25, 0.25, n))
    start = Skeleton(skeleton.model, q0).tip
    distance = rng.uniform(0.05, 0.4) * skeleton.model.reach
    angle = rng.uniform(0.0, 2.0 * np.pi)
    methods = METHODS if n == 2 else METHODS[:4]
    return {
        "arm": arm,
        "q0": q0,
        "target": start + distance * np.array([np.cos(angle), np.sin(angle)]),
        "duration": float(rng.uniform(0.2, 0.5)),
        "dt": float(DTS[rng.integers(len(DTS))]),
        "schedule": SCHEDULES[rng.integers(len(SCHEDULES))],
        "method": methods[rng.integers(len(methods))],
        "start_velocity": rng.normal(0.0, 0.3, 2) if rng.random() < 0.15 else None,
    }


def request(case: dict[str, Any], task: Task, skeletons: list[Skeleton]) -> tuple[Any, ...]:
    """(task, skeleton, dt) of a case, as a scenario asks the builder."""
    params = {"ik_method": case["method"]}
    if case["start_velocity"] is not None:
        params["start_velocity"] = [float(v) for v in case["start_velocity"]]
    aimed = attrs.evolve(
        task.with_target([float(v) for v in case["target"]]),
        duration=case["duration"],
        schedule=case["schedule"],
        params=params,
    )
    model = skeletons[case["arm"]].model
    return aimed, Skeleton(model, case["q0"]), case["dt"]


def study_case(rng: np.random.Generator) -> dict[str, Any]:
    """A reach like the benchmark study's (its arm, grid and schedule; a target from its range)."""
    return {
        "arm": 0,
        "q0": np.deg2rad([34.4, 57.3]),
        "target": np.array([rng.uniform(0.45, 0.7), rng.uniform(1.0, 1.3)]),
        "duration": 2.0,
        "dt": 0.002,
        "schedule": "minimum_jerk",
        "method": "lm_sugihara",
        "start_velocity": None,
    }


def digest(reference: Any) -> bytes:
    """SHA-256 of the reference's times, values, rates and accelerations (their bytes)."""
    sha = hashlib.sha256()
    for name in ("times", *ARRAYS):
        sha.update(np.ascontiguousarray(getattr(reference, name)).tobytes())
    return sha.digest()


def main() -> None:
    from skelarm_tasks_reaching.tasks import build_reaching_reference

    lazyjit.always_compile()  # the compiled tier (the test checks both against this)
    rng = np.random.default_rng(SEED)
    task = base_task()
    skeletons = arms()
    cases: list[dict[str, Any]] = []
    floats: list[np.ndarray] = []  # each case's q_r, q̇_r, q̈_r, flattened, one after the other
    while len(cases) < SMALL:
        case = small_case(rng, task, skeletons)
        try:
            reference = build_reaching_reference(*request(case, task, skeletons))
        except ConfigError:
            continue  # out of reach or blocked by a limit: not a reference
        cases.append(case)
        floats += [np.asarray(getattr(reference, name)).ravel() for name in ARRAYS]
    studies = [study_case(rng) for _ in range(STUDY)]
    built = [build_reaching_reference(*request(case, task, skeletons)) for case in studies]
    out = {
        "small_arm": np.array([c["arm"] for c in cases]),
        "small_q0": np.array(
            [np.pad(c["q0"], (0, 4 - len(c["q0"])), constant_values=np.nan) for c in cases]
        ),
        "small_target": np.array([c["target"] for c in cases]),
        "small_duration": np.array([c["duration"] for c in cases]),
        "small_dt": np.array([c["dt"] for c in cases]),
        "small_schedule": np.array([c["schedule"] for c in cases]),
        "small_method": np.array([c["method"] for c in cases]),
        "small_start_velocity": np.array(
            [
                [np.nan, np.nan] if c["start_velocity"] is None else c["start_velocity"]
                for c in cases
            ]
        ),
        "small_floats": np.concatenate(floats),
        "study_target": np.array([c["target"] for c in studies]),
        "study_sha256": np.frombuffer(b"".join(map(digest, built)), dtype=np.uint8).reshape(
            STUDY, 32
        ),
        "study_floats": np.concatenate(
            [np.asarray(getattr(built[0], name)).ravel() for name in ARRAYS]
        ),
    }
    np.savez_compressed(OUTPUT, **out)
    print(f"wrote {OUTPUT} ({OUTPUT.stat().st_size} bytes, {SMALL} small, {STUDY} study cases)")


if __name__ == "__main__":
    main()
