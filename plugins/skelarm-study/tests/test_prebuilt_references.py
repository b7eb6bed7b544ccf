"""References built ahead for a whole study by the task type's batch builder: what each
run's controller then tracks is bit for bit the reference its scenario builds alone."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from skelarm import Registry
from skelarm_study import study_from_config
from skelarm_study.references import (
    _asks_for_a_reference,
    _Memoized,
    fingerprint,
    prebuild_references,
    study_registry,
)


def _study(base: dict[str, Any], **blocks: Any) -> Any:
    return study_from_config({"scenario": base, **blocks}, source="s.toml")


def test_prebuilt_references_are_each_runs_own_reference(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic", "ctrl_reaching")
    study = _study(
        base,
        grid={
            "task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]],
            "controller.kp": [100.0, 200.0],
            "initial.q": [[34.4, 57.3], [30.0, 60.0]],
        },
    )
    prepared = study_registry(registry)
    wrapper = prepared.reference_builders["reaching"]
    assert isinstance(wrapper, _Memoized)
    prebuild_references(study, range(len(study)), prepared)
    # 3 targets × 2 poses: six distinct requests, built ahead in one call (the probe
    # that sees computed_torque ask for one stops at the ask: it builds none).
    assert len(wrapper.prebuilt) == 6
    calls = []
    original = wrapper.builder
    wrapper.builder = lambda *request: calls.append(request) or original(*request)
    try:
        built = study.check(registry=prepared)
    finally:
        wrapper.builder = original
    assert calls == [] and wrapper.prebuilt == {}
    for run, scenario in enumerate(built):
        alone = study.scenario(run, registry=registry)  # no study wrappers: built alone
        for name in ("times", "value", "rate", "accel"):
            got = getattr(scenario.controller.reference, name)
            assert np.array_equal(got, getattr(alone.controller.reference, name)), (run, name)


def test_the_probe_sees_the_ask_and_builds_no_reference(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic", "ctrl_reaching")
    study = _study(base, grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0]]})
    prepared = study_registry(registry)
    wrapper = prepared.reference_builders["reaching"]
    assert isinstance(wrapper, _Memoized)
    wrapper.cache.clear()
    assert _asks_for_a_reference(study, 0, prepared)
    assert wrapper.cache == {} and wrapper.prebuilt == {} and not wrapper.probing
    base["controller"] = {"type": "virtual_spring_damper"}
    assert not _asks_for_a_reference(_study(base), 0, prepared)
    # A build that fails is the study's to report, not the probe's.
    base["controller"] = {"type": "computed_torque", "kp": "stiff"}
    assert not _asks_for_a_reference(_study(base), 0, prepared)
    assert not wrapper.probing


def test_nothing_is_prebuilt_for_controllers_that_ask_for_no_reference(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic", "ctrl_reaching")
    base["controller"] = {"type": "virtual_spring_damper"}
    study = _study(base, grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]]})
    prepared = study_registry(registry)
    prebuild_references(study, range(len(study)), prepared)
    wrapper = prepared.reference_builders["reaching"]
    assert isinstance(wrapper, _Memoized) and wrapper.prebuilt == {}


def test_a_replaced_reference_builder_is_not_batched(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    from skelarm import ReferenceBuilderSpec
    from skelarm_tasks_reaching.tasks import build_reaching_reference

    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic")
    registry.register(ReferenceBuilderSpec("reaching", lambda *a: build_reaching_reference(*a)))
    study = _study(base, grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]]})
    prepared = study_registry(registry)
    prebuild_references(study, range(len(study)), prepared)
    wrapper = prepared.reference_builders["reaching"]
    assert isinstance(wrapper, _Memoized) and wrapper.prebuilt == {}


@contextmanager
def _batch_calls(registry: Registry, fail: bool = False) -> Iterator[list[tuple[str, int]]]:
    """Record (thread name, requests) of each call of the reaching batch builder
    (which raises instead when ``fail``) inside the block."""
    import threading

    spec = registry.task_types["reaching"]  # the plugin's record: restored after
    batch = spec.reference_batch_builder
    calls: list[tuple[str, int]] = []

    def recorded(requests: Any) -> Any:
        calls.append((threading.current_thread().name, len(requests)))
        if fail:
            raise RuntimeError("a batch builder that fails")
        return batch(requests)

    object.__setattr__(spec, "reference_batch_builder", recorded)
    try:
        yield calls
    finally:
        object.__setattr__(spec, "reference_batch_builder", batch)


def test_references_are_built_ahead_in_pieces_on_a_thread_of_their_own(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    from skelarm_study.references import FIRST_PIECE, PIECE

    assert (FIRST_PIECE, PIECE) == (32, 128)  # the sizes below are worked out for these
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic")
    base["task"]["duration"] = 0.02
    study = _study(
        base,
        random={
            "samples": 2 * PIECE + 5,
            "seed": 3,
            "task.target.pos": {"uniform": [[0.45, 1.0], [0.7, 1.3]]},
        },
    )
    prepared = study_registry(registry)
    with _batch_calls(registry) as calls:
        prebuild_references(study, range(len(study)), prepared)
        built = study.check(registry=prepared)
    # 32 first, doubling while more than twice as many are left (up to 128), then
    # halving: 261 - 96 = 165 left gives 82, then 41, then the last 42 (no batch of 10).
    assert [count for _, count in calls] == [32, 64, 82, 41, 42]
    assert all(name.startswith("skelarm-references") for name, _ in calls)
    for run in (0, 31, 32, 95, 96, 219, 2 * PIECE + 4):
        alone = study.scenario(run, registry=registry)
        for name in ("times", "value", "rate", "accel"):
            got = getattr(built[run].controller.reference, name)
            assert np.array_equal(got, getattr(alone.controller.reference, name)), (run, name)


def test_a_thousand_requests_go_in_small_first_and_last_pieces() -> None:
    from skelarm_study.references import piece_ends

    ends = sorted(piece_ends(1000))
    sizes = [b - a for a, b in zip([0, *ends], ends, strict=False)]
    assert sizes == [32, 64, 128, 128, 128, 128, 128, 128, 68, 34, 34]
    assert sorted(piece_ends(20)) == [20] and sorted(piece_ends(48)) == [32, 48]


def test_a_failing_batch_leaves_each_reference_to_the_single_builder(
    skelarm_registry: Any, base: dict[str, Any]
) -> None:
    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic")
    study = _study(base, grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]]})
    prepared = study_registry(registry)
    with _batch_calls(registry, fail=True) as calls:
        prebuild_references(study, range(len(study)), prepared)
        built = study.check(registry=prepared)
    assert len(calls) == 1
    for run, scenario in enumerate(built):
        alone = study.scenario(run, registry=registry)
        assert np.array_equal(scenario.controller.reference.value, alone.controller.reference.value)


def test_a_request_key_is_its_content(skelarm_registry: Any, base: dict[str, Any]) -> None:
    from skelarm.scenario import scenario_from_config

    registry: Registry = skelarm_registry("tasks_reaching", "ctrl_classic")
    one, two = (scenario_from_config(base, registry=registry) for _ in range(2))
    key = _Memoized.key(one.task, one.skeleton, 0.002)
    same = _Memoized.key(two.task, two.skeleton.clone(), 0.002)  # other objects, same content
    assert key == same and hash(key) == hash(same) and {key: 1}[same] == 1
    two.task.tolerance = 0.021
    moving = one.skeleton.clone()
    moving.dq = np.ones(moving.num_joints)
    others = [
        _Memoized.key(one.task, one.skeleton, 0.001),  # another dt
        _Memoized.key(two.task, one.skeleton, 0.002),  # another task
        _Memoized.key(one.task, moving, 0.002),  # the arm in another state
    ]
    assert all(key != other and hash(key) != hash(other) for other in others)
    assert key != key.value  # a key equals keys only


_PARENT: dict[str, Any] = {}
"""What a forked child finds as its parent left it (the test's registry)."""


def _study_in_child(study: Any) -> Any:
    from skelarm_study import run_study

    return run_study(study, registry=_PARENT["registry"])


def test_a_forked_child_builds_its_references_on_a_thread_of_its_own(
    plugins: Registry, base: dict[str, Any]
) -> None:
    # The parent's builder thread exists (its references were built on it): a child
    # forked now has no such thread, and must not queue its batches for it (it would
    # wait for them forever). The child's targets are new, so it must build them.
    import multiprocessing

    from skelarm_study import run_study

    first = _study(base, grid={"task.target.pos": [[0.55, 1.21], [0.5, 1.0], [0.9, 0.9]]})
    assert list(run_study(first, registry=plugins)["status"]) == ["ok"] * 3
    second = _study(base, grid={"task.target.pos": [[0.6, 1.2], [0.5, 1.1], [0.8, 0.9]]})
    _PARENT["registry"] = plugins
    try:
        with multiprocessing.get_context("fork").Pool(1) as pool:
            there = pool.apply_async(_study_in_child, (second,)).get(timeout=120)
    finally:
        _PARENT.clear()
    here = run_study(second, registry=plugins)
    assert list(here["status"]) == ["ok"] * 3 and there.equals(here)


def test_a_fingerprint_tells_apart_what_compares_equal_across_types() -> None:
    values = [1, 1.0, True, "1", None, [1], {"a": 1}]
    assert len({fingerprint(v) for v in values}) == len(values)
    # Arrays of one shape and the same bytes, another dtype; equal arrays agree.
    arrays = [np.zeros(1, dtype="<i8"), np.zeros(1, dtype="<f8"), np.zeros(1, dtype=">f8")]
    assert len({fingerprint(a) for a in arrays}) == len(arrays)
    assert fingerprint(np.array([0.5, 1.0])) == fingerprint(np.array([0.5, 1.0]).copy())
    assert fingerprint(np.array([0.5, 1.0])) != fingerprint(np.array([0.5, 1.0]).reshape(2, 1))


def test_a_builder_that_is_a_callable_object_keeps_its_attributes_to_itself(
    skelarm_registry: Any,
) -> None:
    # A plugin's builder may be an object with a __call__ and attributes of its own,
    # named like the study wrapper's: they must not replace the wrapper's.
    registry: Registry = skelarm_registry("tasks_reaching")
    plain = registry.reference_builder("reaching")
    assert plain is not None

    class Builder:
        def __init__(self) -> None:
            self.builder = "the plugin's own builder setting"
            self.key = "the plugin's own key"
            self.calls = 0

        def __call__(self, task: Any, skeleton: Any, dt: float) -> Any:
            self.calls += 1
            return plain(task, skeleton, dt)

    builder = Builder()
    wrapper = _Memoized(builder)
    assert wrapper.builder is builder and callable(wrapper.key)
    assert builder.builder == "the plugin's own builder setting"
    assert wrapper.__wrapped__ is builder  # still names what it wraps
