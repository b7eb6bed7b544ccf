"""What a controller is, and the references that joint trackers follow.

A controller is driven by the simulation loop once per step, always in this order::

    controller.update(t, skeleton, dt)   # advance internal state (filters, lags, …)
    tau = controller.control(t, skeleton)  # the joint torques to apply now, shape (n,)

with ``skeleton`` posed at the current state. ``reset(skeleton)`` is called once before
the first step; a controller whose `compiled_law` returns a law is run by the compiled
loop instead (the same law, the same order, one compiled call for the whole run); `log_channels` is read right after `control` and its values are
recorded in the frame, with the metadata `channel_info` declares.

Joint trackers read a `JointReference` — q_r(t), q̇_r(t), q̈_r(t) — which a task type
builds; `SampledJointReference` is the usual one: samples on a uniform time grid.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import attrs
import numpy as np
from numpy.typing import ArrayLike, NDArray

from skelarm.model import Skeleton
from skelarm.recording import ChannelInfo

if TYPE_CHECKING:
    from skelarm.compiled import CompiledLaw

__all__ = [
    "Controller",
    "JointReference",
    "Retargetable",
    "SampledJointReference",
    "SampledTaskReference",
]

FloatArray = NDArray[np.float64]


class Controller:
    """Base class of every controller. Subclasses override `control` (and what else they need).

    Class attribute ``channels`` declares the extra channels the controller logs each
    frame (name → `ChannelInfo`); `log_channels` returns their current values.
    """

    channels: Mapping[str, ChannelInfo] = {}

    def reset(self, skeleton: Skeleton) -> None:
        """Called once before the first step, with the arm at its initial state."""

    def update(self, t: float, skeleton: Skeleton, dt: float) -> None:
        """Advance internal state by one step of ``dt`` (s) at time ``t``."""

    def control(self, t: float, skeleton: Skeleton) -> FloatArray:
        """The joint torques (N·m), shape (n,), to apply at time ``t``."""
        raise NotImplementedError(f"{type(self).__name__} must implement control(t, skeleton)")

    def log_channels(self) -> Mapping[str, ArrayLike]:
        """Current values of the channels declared in ``channels`` (read after `control`)."""
        return {}

    def channel_info(self) -> Mapping[str, ChannelInfo]:
        """Metadata of the logged channels (defaults to the class attribute ``channels``)."""
        return self.channels

    def compiled_law(self) -> CompiledLaw | None:
        """The controller's law as a `skelarm.compiled.CompiledLaw`, or None (the default).

        Called after `reset`. A controller that returns one is run by the compiled
        whole-run loop (`skelarm.compiled.run_compiled`); None selects the Python loop,
        which then resets the controller again. See ``docs/plugins.md``, "Compiled laws".
        """
        return None


@runtime_checkable
class Retargetable(Protocol):
    """A controller whose goal can be moved while it runs (endpoint reaching laws)."""

    def set_target(self, target: ArrayLike) -> None:
        """Move the goal to ``target`` (m), shape (2,)."""


@runtime_checkable
class JointReference(Protocol):
    """A joint-space reference: q_r, q̇_r, q̈_r as functions of time."""

    @property
    def duration(self) -> float:
        """Time (s) after which the reference holds its final pose."""

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_r, q̇_r, q̈_r) at time ``t``, each shape (n,)."""


def _frozen(value: ArrayLike) -> FloatArray:
    """``value`` as a read-only float64 array: itself when nothing can write to its
    memory through it or any array it views (a study's batch of references shares
    its results so), else a frozen copy."""
    if _read_only(value):
        return value  # type: ignore[return-value]
    array = np.array(value, dtype=np.float64)
    array.flags.writeable = False
    return array


def _read_only(value: object) -> bool:
    """Whether ``value`` is a float64 array that neither it nor an array it views can
    write, down to the array owning the memory."""
    if type(value) is not np.ndarray or value.dtype != np.float64:
        return False
    array: object = value
    while isinstance(array, np.ndarray):
        if array.flags.writeable:
            return False
        array = array.base
    return array is None  # the memory is an array's own, not some other buffer's


@attrs.frozen(eq=False)
class _Sampled:
    """Samples (K, d) of a quantity and its first two time derivatives on a uniform grid."""

    times: FloatArray = attrs.field(converter=_frozen)
    value: FloatArray = attrs.field(converter=_frozen)
    rate: FloatArray = attrs.field(converter=_frozen)
    accel: FloatArray = attrs.field(converter=_frozen)

    def __attrs_post_init__(self) -> None:
        k = self.times.shape[0]
        if k < 1 or any(a.shape[0] != k for a in (self.value, self.rate, self.accel)):
            raise ValueError(
                "a sampled reference needs the same number (>= 1) of times and samples"
            )
        # t[i + 1] > t[i], as t[i + 1] − t[i] > 0 (no subtraction of floats that
        # differ gives 0), without the differences' array.
        if k > 1 and not (self.times[1:] > self.times[:-1]).all():
            raise ValueError("reference sample times must increase")

    @property
    def duration(self) -> float:
        """Time of the last sample relative to the first (s)."""
        return float(self.times[-1] - self.times[0])

    def sample(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Value, rate and acceleration at ``t``.

        On a sample time the sample itself is returned exactly (the loop's times are
        k·dt, the same floats the reference was built on); between samples the three
        are interpolated linearly; before the first sample the first is held, after
        the last the final value is held at rest.
        """
        times = self.times
        if t <= times[0]:
            return self.value[0], self.rate[0], self.accel[0]
        if t > times[-1]:
            zero = np.zeros_like(self.value[-1])
            return self.value[-1], zero, zero
        k = int(np.searchsorted(times, t))
        if times[k] == t:
            return self.value[k], self.rate[k], self.accel[k]
        w = (t - times[k - 1]) / (times[k] - times[k - 1])
        return tuple((1.0 - w) * a[k - 1] + w * a[k] for a in (self.value, self.rate, self.accel))


@attrs.frozen(eq=False)
class SampledJointReference(_Sampled):
    """A joint reference from samples: ``times`` (K,), ``value`` q_r (K, n), ``rate``
    q̇_r (K, n), ``accel`` q̈_r (K, n); all of them as one array: `table`."""

    # `table`, once made: the arrays are read-only, so it never goes stale.
    _table: FloatArray | None = attrs.field(default=None, init=False, repr=False)

    @classmethod
    def from_table(cls, table: ArrayLike) -> SampledJointReference:
        """The reference whose samples are the rows of ``table`` (K, 1 + 3n), each
        [t, q_r (n), q̇_r (n), q̈_r (n)]: its arrays are views of the (read-only)
        table, which is its `table` (a builder that writes its results there spares
        every tracker that follows the reference a copy of them)."""
        rows = _frozen(table)
        n = (rows.shape[-1] - 1) // 3
        if rows.ndim != 2 or rows.shape[1] != 1 + 3 * n:
            raise ValueError(f"a reference table is (K, 1 + 3n), got shape {rows.shape}")
        reference = cls(
            times=rows[:, 0],
            value=rows[:, 1 : 1 + n],
            rate=rows[:, 1 + n : 1 + 2 * n],
            accel=rows[:, 1 + 2 * n :],
        )
        object.__setattr__(reference, "_table", rows)
        return reference

    @classmethod
    def from_tables(cls, tables: ArrayLike) -> list[SampledJointReference]:
        """`from_table` of each table of a stack (V, K, 1 + 3n): the same references
        (views of the frozen stack, each its table's), with the stack frozen and
        checked once for all of them, not once per table (a batch builder's V
        references: the per-reference checks were most of their Python).

        Raises:
            ValueError: as `from_table` would for any of the tables.
        """
        stack = _frozen(tables)
        n = (stack.shape[-1] - 1) // 3 if stack.ndim else 0
        if stack.ndim != 3 or stack.shape[2] != 1 + 3 * n:
            shape = stack.shape[1:] if stack.ndim == 3 else stack.shape
            raise ValueError(f"a reference table is (K, 1 + 3n), got shape {shape}")
        count, samples = stack.shape[0], stack.shape[1]
        if count and samples < 1:
            raise ValueError(
                "a sampled reference needs the same number (>= 1) of times and samples"
            )
        # t[i + 1] > t[i] in every table, as `__attrs_post_init__` checks one.
        if samples > 1 and not (stack[:, 1:, 0] > stack[:, :-1, 0]).all():
            raise ValueError("reference sample times must increase")
        fields = ("times", "value", "rate", "accel", "_table")
        if cls is not SampledJointReference or tuple(f.name for f in attrs.fields(cls)) != fields:
            # A subclass may check or hold more: each made as `from_table` makes it.
            return [cls.from_table(stack[v]) for v in range(count)]
        references = []
        for v in range(count):
            rows = stack[v]
            parts = (
                rows[:, 0],
                rows[:, 1 : 1 + n],
                rows[:, 1 + n : 1 + 2 * n],
                rows[:, 1 + 2 * n :],
            )
            # What `from_table(rows)` makes, its checks done above for the stack: its
            # converters give these very views (read-only, of a read-only table).
            reference = object.__new__(cls)
            for name, value in zip(fields, (*parts, rows), strict=True):
                object.__setattr__(reference, name, value)
            references.append(reference)
        return references

    @property
    def q(self) -> FloatArray:
        """The sampled q_r (K, n)."""
        return self.value

    @property
    def table(self) -> FloatArray:
        """The samples as one read-only C-contiguous table (K, 1 + 3n), a row
        [t, q_r (n), q̇_r (n), q̈_r (n)] per sample: what a compiled law samples
        (`skelarm.compiled.sample_joint_reference`). Made once per reference (the runs
        of a study that share a reference share it)."""
        table = self._table
        if table is None:
            n = self.value.shape[1]
            # Filled by columns (one long copy per row of the transpose, not one short
            # copy per sample as an hstack does), then transposed to rows in one copy.
            columns = np.empty((1 + 3 * n, self.times.shape[0]))
            columns[0] = self.times
            columns[1 : 1 + n] = self.value.T
            columns[1 + n : 1 + 2 * n] = self.rate.T
            columns[1 + 2 * n :] = self.accel.T
            table = np.ascontiguousarray(columns.T)
            table.flags.writeable = False
            object.__setattr__(self, "_table", table)
        return table


@attrs.frozen(eq=False)
class SampledTaskReference(_Sampled):
    """A task-space (tip) reference from samples: ``value`` p (K, 2), ``rate`` ṗ, ``accel`` p̈."""
