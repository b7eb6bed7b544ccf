"""The reaching references are the floats the code before them built, to the last bit.

``data/reference_fixture.npz`` holds references `build_reaching_reference` built at
commit c630fc4 (``data/make_reference_fixture.py`` says how), before the path IK and
the rates became one fused pass: short reaches of 2-, 3- and 4-joint arms with every
method and schedule (stored in full) and 200 reaches like the benchmark study's (their
SHA-256). Every way a reference is built today — the single builder, the batch builder
a study calls, either tier — must give those very bytes: old logs re-run bit for bit
(``skelarm rerun --check``), and a study's table does not move.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skelarm import lazyjit

DATA = Path(__file__).resolve().parent / "data"
_spec = importlib.util.spec_from_file_location(
    "make_reference_fixture", DATA / "make_reference_fixture.py"
)
assert _spec is not None and _spec.loader is not None
fixture = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fixture)


@pytest.fixture(autouse=True)
def _reaching(skelarm_registry: Any) -> None:
    skelarm_registry("tasks_reaching")


def _stored() -> tuple[list[dict[str, Any]], list[tuple[np.ndarray, ...]], Any]:
    """The small cases' inputs, their stored (q_r, q̇_r, q̈_r), and the whole file."""
    data = np.load(DATA / "reference_fixture.npz")
    skeletons = fixture.arms()
    cases, arrays = [], []
    offset = 0
    flat = data["small_floats"]
    for i in range(len(data["small_arm"])):
        arm = int(data["small_arm"][i])
        n = skeletons[arm].num_joints
        velocity = data["small_start_velocity"][i]
        case = {
            "arm": arm,
            "q0": data["small_q0"][i][:n],
            "target": data["small_target"][i],
            "duration": float(data["small_duration"][i]),
            "dt": float(data["small_dt"][i]),
            "schedule": str(data["small_schedule"][i]),
            "method": str(data["small_method"][i]),
            "start_velocity": None if np.isnan(velocity[0]) else velocity,
        }
        samples = round(case["duration"] / case["dt"]) + 1
        size = samples * n
        arrays.append(
            tuple(
                flat[offset + j * size : offset + (j + 1) * size].reshape(samples, n)
                for j in range(3)
            )
        )
        offset += 3 * size
        cases.append(case)
    assert offset == flat.size
    return cases, arrays, data


def _assert_is(reference: Any, stored: tuple[np.ndarray, ...], what: str) -> None:
    assert reference is not None, what
    for name, expected in zip(fixture.ARRAYS, stored, strict=True):
        got = np.asarray(getattr(reference, name))
        assert got.shape == expected.shape, (what, name)
        assert got.tobytes() == expected.tobytes(), (
            what,
            name,
            float(np.max(np.abs(got - expected))),
        )


@pytest.mark.parametrize("tier", ["compiled", "interpreted"])
def test_the_single_builder_gives_the_stored_references(
    tier: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skelarm_tasks_reaching.tasks import build_reaching_reference

    cases, arrays, _ = _stored()
    task, skeletons = fixture.base_task(), fixture.arms()
    with lazyjit.compiling() if tier == "compiled" else monkeypatch.context() as patch:
        if patch is not None:
            patch.setattr(lazyjit, "prefer_python", lambda *_: True)
        for i, case in enumerate(cases):
            _assert_is(
                build_reaching_reference(*fixture.request(case, task, skeletons)),
                arrays[i],
                f"case {i}",
            )


def test_the_batch_builder_gives_the_stored_references() -> None:
    from skelarm_tasks_reaching.tasks import build_reaching_references

    cases, arrays, _ = _stored()
    task, skeletons = fixture.base_task(), fixture.arms()
    requests = [fixture.request(case, task, skeletons) for case in cases]
    with lazyjit.compiling():
        built = build_reaching_references(requests)
    blended = 0
    for i, (case, reference) in enumerate(zip(cases, built, strict=True)):
        if case["start_velocity"] is not None:
            assert reference is None  # the single builder's to build
            blended += 1
            continue
        _assert_is(reference, arrays[i], f"case {i}")
    assert 0 < blended < len(cases)


def _study_cases(data: Any) -> list[dict[str, Any]]:
    rng = np.random.default_rng(0)  # only the case's shape: its target is the stored one
    cases = []
    for target in data["study_target"]:
        case = fixture.study_case(rng)
        case["target"] = target
        cases.append(case)
    return cases


def test_the_study_s_reaches_are_the_stored_ones_batched_singly_and_interpreted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from skelarm_tasks_reaching.tasks import build_reaching_reference, build_reaching_references

    _, _, data = _stored()
    task, skeletons = fixture.base_task(), fixture.arms()
    requests = [fixture.request(case, task, skeletons) for case in _study_cases(data)]
    digests = [bytes(row) for row in data["study_sha256"]]
    flat = data["study_floats"]
    first = tuple(part.reshape(-1, 2) for part in np.split(flat, 3))
    with lazyjit.compiling():
        built = build_reaching_references(requests)  # over the cores, as a study builds them
        singly = [build_reaching_reference(*r) for r in requests[:20]]
    _assert_is(built[0], first, "study reach 0")
    assert [fixture.digest(r) for r in built] == digests
    assert [fixture.digest(r) for r in singly] == digests[:20]
    with monkeypatch.context() as patch:
        patch.setattr(lazyjit, "prefer_python", lambda *_: True)
        interpreted = [build_reaching_reference(*r) for r in requests[:2]]
    _assert_is(interpreted[0], first, "study reach 0, interpreted")
    assert [fixture.digest(r) for r in interpreted] == digests[:2]
