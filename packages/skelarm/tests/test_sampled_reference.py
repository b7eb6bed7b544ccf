"""A sampled reference's arrays: frozen, and shared only when nothing can write them."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_the_table_holds_each_sample_as_one_row_and_is_made_once() -> None:
    times, values = _samples()
    reference = SampledJointReference(times=times, value=values, rate=2 * values, accel=-values)
    table = reference.table
    assert np.array_equal(table, np.column_stack([times, values, 2 * values, -values]))
    assert table.flags.c_contiguous and not table.flags.writeable
    assert reference.table is table


def test_a_reference_from_a_table_views_it() -> None:
    times, values = _samples()
    rows = np.column_stack([times, values, 2 * values, -values])
    rows.flags.writeable = False
    reference = SampledJointReference.from_table(rows)
    assert reference.table is rows
    for array, expected in zip(
        (reference.times, reference.value, reference.rate, reference.accel),
        (times, values, 2 * values, -values),
        strict=True,
    ):
        assert np.shares_memory(array, rows) and np.array_equal(array, expected)
    separate = SampledJointReference(times=times, value=values, rate=2 * values, accel=-values)
    for t in (-1.0, 0.1, 0.25, 9.0):  # the same samples, bit for bit
        for got, want in zip(reference.sample(t), separate.sample(t), strict=True):
            assert np.array_equal(got, want)


def test_a_writable_table_is_copied_so_the_reference_cannot_change() -> None:
    times, values = _samples()
    rows = np.column_stack([times, values, values, values])
    reference = SampledJointReference.from_table(rows)
    rows[0, 1] = 42.0
    assert reference.value[0, 0] == 0.0 and reference.table[0, 1] == 0.0
    assert not np.shares_memory(reference.table, rows)


def test_a_table_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match=r"\(K, 1 \+ 3n\)"):
        SampledJointReference.from_table(np.zeros((4, 6)))


def _stack(count: int = 6, k: int = 9, n: int = 3) -> np.ndarray:
    rng = np.random.default_rng(7)
    stack = rng.normal(size=(count, k, 1 + 3 * n))
    stack[:, :, 0] = np.cumsum(rng.uniform(0.01, 0.2, (count, k)), axis=1)
    return stack


def test_references_from_a_stack_of_tables_are_each_tables_own() -> None:
    """`from_tables` makes what `from_table` makes of each table: every field the same
    (views of the frozen stack, read-only, the table its row), the same samples."""
    import attrs

    stack = _stack()
    stack.flags.writeable = False
    batch = SampledJointReference.from_tables(stack)
    assert len(batch) == stack.shape[0]
    for v, reference in enumerate(batch):
        alone = SampledJointReference.from_table(stack[v])
        assert type(reference) is SampledJointReference
        for field in attrs.fields(SampledJointReference):
            got, want = getattr(reference, field.name), getattr(alone, field.name)
            assert got.shape == want.shape and got.strides == want.strides, field.name
            assert got.tobytes() == want.tobytes(), field.name
            assert not got.flags.writeable and np.shares_memory(got, stack), field.name
        assert reference.table is reference._table and reference.table.base is stack
        for t in (-1.0, float(stack[v, 3, 0]), float(stack[v, 3, 0]) + 1e-3, 99.0):
            for got_sample, want_sample in zip(reference.sample(t), alone.sample(t), strict=True):
                assert np.array_equal(got_sample, want_sample)


def test_a_writable_stack_is_copied_once_and_the_references_cannot_change() -> None:
    stack = _stack()
    batch = SampledJointReference.from_tables(stack)
    stack[:, 0, 1] = 42.0
    assert all(r.value[0, 0] != 42.0 for r in batch)
    assert all(r.table.base is batch[0].table.base for r in batch)  # one copy


def test_a_stack_from_tables_refuses_what_from_table_refuses() -> None:
    with pytest.raises(ValueError, match=r"\(K, 1 \+ 3n\), got shape \(4, 6\)"):
        SampledJointReference.from_tables(np.zeros((3, 4, 6)))
    with pytest.raises(ValueError, match=r"\(K, 1 \+ 3n\)"):
        SampledJointReference.from_tables(np.zeros((4, 7)))
    with pytest.raises(ValueError, match=">= 1"):
        SampledJointReference.from_tables(np.zeros((2, 0, 7)))
    stack = _stack()
    stack[4, 5, 0] = stack[4, 4, 0]  # one table's times stop increasing
    with pytest.raises(ValueError, match="must increase"):
        SampledJointReference.from_tables(stack)
    with pytest.raises(ValueError, match="must increase"):
        SampledJointReference.from_table(stack[4])
    assert SampledJointReference.from_tables(np.zeros((0, 5, 7))) == []


def test_a_subclass_from_tables_is_made_by_its_own_from_table() -> None:
    import attrs

    @attrs.frozen(eq=False)
    class Checked(SampledJointReference):
        made: list[int] = attrs.field(factory=list)

        def __attrs_post_init__(self) -> None:
            super().__attrs_post_init__()
            self.made.append(1)

    batch = Checked.from_tables(_stack())
    assert [type(r) for r in batch] == [Checked] * 6 and all(r.made == [1] for r in batch)
