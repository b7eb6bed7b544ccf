"""`build_reaching_references`: many references at once, each bit for bit the single builder's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import attrs
import numpy as np
import pytest

from skelarm import Skeleton
from skelarm.config import load_toml
from skelarm.scenario import scenario_from_config
from skelarm_tasks_reaching.tasks import build_reaching_reference, build_reaching_references

REACH = Path(__file__).resolve().parents[3] / "examples" / "reach.toml"


@pytest.fixture(autouse=True)
def _reaching(skelarm_registry: Any) -> None:
    skelarm_registry("tasks_reaching")


def _reach() -> tuple[object, Skeleton]:
    config = load_toml(REACH)
    del config["controller"]
    scenario = scenario_from_config(config, controlled=False)
    assert scenario.task is not None
    return scenario.task, scenario.skeleton


def test_every_batched_reference_is_the_single_one_bit_for_bit() -> None:
    task, skeleton = _reach()
    other = skeleton.clone()
    other.set_pose(np.radians([20.0, 70.0]))
    requests = []
    for i, target in enumerate([[0.55, 1.21], [0.5, 1.0], [0.9, 0.9], [0.2, 1.3]]):
        aimed = task.with_target(target)  # type: ignore[attr-defined]
        requests.append((aimed, skeleton if i % 2 else other, 0.002))
    requests.append((attrs.evolve(requests[0][0], schedule="cubic"), skeleton, 0.004))
    requests.append((attrs.evolve(requests[1][0], duration=1.0), other, 0.001))
    built = build_reaching_references(requests)
    assert len(built) == len(requests)
    for request, reference in zip(requests, built, strict=True):
        assert reference is not None
        alone = build_reaching_reference(*request)  # type: ignore[arg-type]
        for name in ("times", "value", "rate", "accel"):
            assert np.array_equal(getattr(reference, name), getattr(alone, name)), name


def test_what_it_cannot_batch_is_left_to_the_single_builder() -> None:
    task, skeleton = _reach()
    unreachable = task.with_target([3.0, 3.0])  # type: ignore[attr-defined]
    blended = attrs.evolve(task, params={**task.params, "start_velocity": [0.1, 0.0]})  # type: ignore[attr-defined]
    built = build_reaching_references(
        [(unreachable, skeleton, 0.002), (blended, skeleton, 0.002), (task, skeleton, 0.002)]
    )
    assert built[0] is None and built[1] is None and built[2] is not None
    with pytest.raises(ValueError, match="cannot follow"):
        build_reaching_reference(unreachable, skeleton, 0.002)  # type: ignore[arg-type]


def _random_reaches(seed: int, count: int) -> list[dict[str, Any]]:
    """Straight reaches of random 2-, 3- and 4-joint arms (random links, base, joint
    limits, start pose, target, IK method, schedule, grid): the arms the batch builder
    runs with its joint count a constant (2) and the ones it does not."""
    from skelarm import ArmModel

    rng = np.random.default_rng(seed)
    cases = []
    for v in range(count):
        n = (2, 2, 3, 4)[v % 4]
        lengths = rng.uniform(0.3, 1.0, n)
        limits = None
        if v % 3 == 0:  # limits near the start pose: some paths run into them
            limits = np.stack([-rng.uniform(0.5, 2.5, n), rng.uniform(0.5, 2.5, n)], axis=1)
        model = ArmModel.from_links(
            lengths, rng.uniform(0.2, 1.5, n), rng.uniform(0.01, 0.1, n), limits=limits,
            base_length=float(rng.choice([0.0, 0.2])),
        )  # fmt: skip
        q0 = model.clip(rng.uniform(-1.5, 1.5, n))
        skeleton = Skeleton(model, q0)
        # Mostly within reach, a few beyond it (those the batch leaves, as None).
        radius = model.reach * rng.uniform(0.2, 1.1 if v % 7 == 0 else 0.9)
        angle = rng.uniform(-np.pi, np.pi)
        target = [model.base_length + radius * np.cos(angle), radius * np.sin(angle)]
        methods = ["lm_sugihara", "lm", "sr_inverse", "pseudoinverse"] + (["nr"] if n == 2 else [])
        cases.append(
            {
                "skeleton": skeleton,
                "target": target,
                "method": str(rng.choice(methods)),
                "schedule": str(rng.choice(["linear", "cubic", "quintic", "minimum_jerk"])),
                "duration": float(rng.choice([0.3, 0.5])),
                "dt": float(rng.choice([0.002, 0.01, 0.05])),  # 0.05: predictions to polish
            }
        )
    return cases


def _polished_samples(case: dict[str, Any], reference: Any) -> int:
    """How many of ``reference``'s samples the IK had to polish: their flow prediction
    from the sample before missed the path by more than the IK tolerance."""
    from skelarm.ik import _predict
    from skelarm_tasks_reaching.reference import IK_TOLERANCE, reference_grid, straight_line_path

    skeleton, q = case["skeleton"], reference.value
    times = reference_grid(case["duration"], case["dt"])
    p, dp, ddp = straight_line_path(
        skeleton.tip, case["target"], times, case["duration"], case["schedule"]
    )
    model = skeleton.model
    polished = 0
    for k in range(1, times.shape[0]):
        guess = np.empty(model.num_joints)
        h = float(times[k] - times[k - 1])
        _predict(model.packed, q[k - 1], h, dp[k - 1], ddp[k - 1], dp[k], ddp[k], guess)
        tip = Skeleton(model, model.clip(guess)).tip
        polished += bool(np.hypot(*(p[k] - tip)) > IK_TOLERANCE)
    return polished


def test_batched_references_of_random_arms_are_the_tip_path_conversion_bit_for_bit() -> None:
    """Every reference the batch builder makes (`joint_references_along_lines`, its
    two-joint arms on their own unrolled code, each sample's first RK4 slope taken from
    the rates of the sample before) is, to the last bit, what the separate conversion
    `joint_reference_from_tip_path` (the path IK, then `joint_rates`) gives; a path the
    batch leaves (None) is one that conversion refuses."""
    from skelarm.config import ConfigError
    from skelarm.lazyjit import compiling
    from skelarm_tasks_reaching.reference import (
        joint_reference_from_tip_path,
        joint_references_along_lines,
        reference_grid,
        straight_line_path,
    )
    from skelarm_tasks_reaching.schedules import evaluate_schedule

    cases = _random_reaches(seed=13, count=96)
    groups: dict[tuple[Any, ...], list[int]] = {}
    for v, case in enumerate(cases):
        key = (case["duration"], case["dt"], case["schedule"], case["skeleton"].num_joints)
        groups.setdefault(key, []).append(v)
    built: dict[int, Any] = {}
    with compiling():
        for (duration, dt, schedule, _), members in groups.items():
            times = reference_grid(duration, dt)
            arms = [cases[v]["skeleton"] for v in members]
            references = joint_references_along_lines(
                [a.model for a in arms],
                times,
                evaluate_schedule(schedule, times, duration),
                [a.tip for a in arms],
                [cases[v]["target"] for v in members],
                [a.q for a in arms],
                [cases[v]["method"] for v in members],
                threads=2,
            )
            built.update(zip(members, references, strict=True))
    compared = {2: 0, 3: 0, 4: 0}
    left = polished = 0
    for v, case in enumerate(cases):
        skeleton = case["skeleton"]
        times = reference_grid(case["duration"], case["dt"])
        p, dp, ddp = straight_line_path(
            skeleton.tip, case["target"], times, case["duration"], case["schedule"]
        )
        if built[v] is None:
            with pytest.raises(ConfigError):
                joint_reference_from_tip_path(skeleton, times, p, dp, ddp, ik_method=case["method"])
            left += 1
            continue
        alone = joint_reference_from_tip_path(skeleton, times, p, dp, ddp, ik_method=case["method"])
        for name in ("times", "value", "rate", "accel"):
            assert getattr(built[v], name).tobytes() == getattr(alone, name).tobytes(), (v, name)
        compared[skeleton.num_joints] += 1
        if case["dt"] == 0.05:
            polished += _polished_samples(case, alone)
    # The cases cover what they are meant to: every joint count, refused paths, and
    # samples whose prediction the IK polished (the slope handed over after a polish).
    assert min(compared.values()) >= 10, compared
    assert left >= 1
    assert polished >= 10, polished


def test_two_joint_paths_run_on_their_own_kernel_and_the_others_on_the_general_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A batch of two-joint reaches calls only `_lines_kernel2` (its joint count a
    constant), a batch of three-joint reaches only `_lines_kernel`: a study compiles
    the one its arms need."""
    from skelarm import lazyjit
    from skelarm_tasks_reaching import reference
    from skelarm_tasks_reaching.schedules import evaluate_schedule

    calls: list[str] = []
    for name in ("_lines_kernel", "_lines_kernel2"):
        kernel = getattr(reference, name)

        def counted(*arguments: Any, _kernel: Any = kernel, _name: str = name) -> Any:
            calls.append(_name)
            return _kernel(*arguments)

        monkeypatch.setattr(reference, name, counted)
    monkeypatch.setattr(lazyjit, "prefer_python", lambda *_: False)  # compiled, as in a study
    by_joints = {}
    for case in _random_reaches(seed=5, count=8):
        by_joints.setdefault(case["skeleton"].num_joints, case)
    for n in (2, 3):
        case = by_joints[n]
        skeleton = case["skeleton"]
        times = reference.reference_grid(0.05, 0.01)
        calls.clear()
        reference.joint_references_along_lines(
            [skeleton.model],
            times,
            evaluate_schedule("quintic", times, 0.05),
            [skeleton.tip],
            [skeleton.tip],
            [skeleton.q],
            ["lm_sugihara"],
        )
        assert calls == ["_lines_kernel2" if n == 2 else "_lines_kernel"]
