"""A sampled reference's arrays: frozen, and shared only when nothing can write them."""

from __future__ import annotations

import numpy as np

from skelarm import SampledJointReference


def _samples(k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(k) * 0.1
    values = np.linspace(0.0, 1.0, 2 * k).reshape(k, 2)
    return times, values


def test_writable_inputs_are_copied_and_the_reference_is_read_only() -> None:
    times, values = _samples()
    reference = SampledJointReference(times=times, value=values, rate=values, accel=values)
    values[0, 0] = 42.0  # the caller's array changes, the reference does not
    assert reference.value[0, 0] == 0.0
    for array in (reference.times, reference.value, reference.rate, reference.accel):
        assert not array.flags.writeable


def test_a_read_only_view_of_writable_memory_is_copied() -> None:
    times, values = _samples()
    view = values.view()
    view.flags.writeable = False
    reference = SampledJointReference(times=times, value=view, rate=view, accel=view)
    assert not np.shares_memory(reference.value, values)
    values[1, 1] = -1.0
    assert reference.value[1, 1] != -1.0


def test_arrays_no_one_can_write_are_shared_not_copied() -> None:
    times, values = _samples()
    batch = np.stack([values, 2.0 * values])  # one batch's results, frozen after
    for array in (times, batch):
        array.flags.writeable = False
    first = SampledJointReference(times=times, value=batch[0], rate=batch[0], accel=batch[0])
    second = SampledJointReference(times=times, value=batch[1], rate=batch[1], accel=batch[1])
    assert first.times is times and second.times is times
    assert np.shares_memory(first.value, batch) and np.shares_memory(second.rate, batch)
    assert np.array_equal(second.value, 2.0 * values)
