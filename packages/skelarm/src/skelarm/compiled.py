"""Compiled runs: a controller's law as compiled functions, and the whole run in one call.

A controller that offers a `CompiledLaw` (from `Controller.compiled_law`) is run by
`run_compiled`: reference sampling, the law, the dynamics, the integrator, the hard
stops, the finite checks and the recording happen in one numba-compiled loop, with
the same arithmetic, in the same order, as the Python loop of `skelarm.simulate`.

The protocol (see ``docs/plugins.md``, "Compiled laws") is two module-level
``@numba.njit`` functions over flat float64 arrays, with these exact signatures::

    law(t, P, q, dq, params, state, ref, work, tau_out, chan_out)      # the torque now
    update(t, dt, P, q, dq, params, state, ref, work)                  # advance state

``P`` is `ArmModel.packed` (n, 7, read-only), ``q``/``dq`` the arm state (read-only),
``params`` the law's constants, ``state`` its mutable state (advanced by ``update``),
``ref`` a 2-D table (the sampled reference, `joint_reference_table`), ``work`` scratch
space; the law writes τ into ``tau_out`` (n,) and the logged channels, flattened in
the order of `CompiledLaw.channels`, into ``chan_out``. Neither function may allocate
per call nor keep anything outside these arrays: a batched loop calls them per arm.

The loop is compiled once (cached on disk) for every law: laws reach it as numba
first-class functions (``numba.types.FunctionType``) of the signatures above, so a
new law compiles only itself.
"""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import attrs
import numpy as np
from numpy.typing import NDArray

from skelarm import lazyjit
from skelarm.dynamics import _friction, _step_kernel
from skelarm.integrators import CLAMP, CONSTRAINT, SEMI_IMPLICIT_EULER, plant_step
from skelarm.kinematics import _tip_kernel
from skelarm.plainfields import set_plain
from skelarm.recording import ChannelInfo

__all__ = [
    "LAW_COST",
    "LAW_SIGNATURE",
    "LOOP_COST",
    "PLANT_COST",
    "UPDATE_SIGNATURE",
    "CompiledLaw",
    "borrowed",
    "choose_tier",
    "compiled_function",
    "inline_function",
    "interpreted_step_cost",
    "joint_reference_table",
    "no_update",
    "prefetch_row",
    "run_compiled",
    "sample_joint_reference",
    "sample_joint_reference_from",
    "sample_joint_reference_into",
    "tip_jacobian",
]

FloatArray = NDArray[np.float64]

_SIGNATURES: dict[str, Any] = {}
LAW_SIGNATURE: Any  # numba signatures, made on first access (module __getattr__)
UPDATE_SIGNATURE: Any


def _signature(name: str) -> Any:
    """``LAW_SIGNATURE``, ``UPDATE_SIGNATURE`` or ``PLANT_SIGNATURE`` (numba types, made
    on first use: importing a module of laws does not import numba)."""
    if not _SIGNATURES:
        from numba import types

        vector = types.Array(types.float64, 1, "C")
        table = types.Array(types.float64, 2, "C")
        model = types.Array(types.float64, 2, "C", readonly=True)
        state = types.Array(types.float64, 1, "C", readonly=True)
        f64, i64 = types.float64, types.int64
        _SIGNATURES["LAW_SIGNATURE"] = types.void(
            f64, model, state, state, vector, vector, table, vector, vector, vector
        )
        _SIGNATURES["UPDATE_SIGNATURE"] = types.void(
            f64, f64, model, state, state, vector, vector, table, vector
        )
        # The plant sees q and q̇ read-only, as laws do: a kernel both call (rnea) then
        # compiles once for both.
        _SIGNATURES["PLANT_SIGNATURE"] = types.void(
            model, state, state, vector, f64, vector, vector, vector, i64, i64, vector, vector
        )
    return _SIGNATURES[name]


def __getattr__(name: str) -> Any:
    # LAW_SIGNATURE: law(t, P, q, dq, params, state, ref, work, tau_out, chan_out);
    # UPDATE_SIGNATURE: update(t, dt, P, q, dq, params, state, ref, work);
    # PLANT_SIGNATURE: plant(P, q, dq, tau, dt, gravity, f_tip, friction, integrator,
    # limits, q_out, dq_out).
    if name in ("LAW_SIGNATURE", "UPDATE_SIGNATURE", "PLANT_SIGNATURE"):
        return _signature(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


compiled_function = lazyjit.kernel
"""The decorator for law and update functions (and the helpers they call):
``numba.njit(cache=True, nogil=True)``, applied on first use (`skelarm.lazyjit`), so
that loading a plugin of laws imports no numba."""


inline_function = lazyjit.inline_kernel
"""`compiled_function` for a small helper a law calls every step: numba inlines it into
each caller (`skelarm.lazyjit.inline_kernel`), so passing it arrays costs nothing."""


def borrowed(array: Any) -> Any:
    """A view of ``array`` that holds no reference to its memory (a null meminfo, as
    `numba.carray` makes), valid while the array's owner is alive; in Python, the array.

    For compiled code that makes array views per arm and step, as a batched loop and a
    law's block form (`CompiledLaw.arms`) do: a view of an owned array takes and drops
    a reference each (a call outside the compiled code, an atomic operation), most of a
    small law's cost; views of a borrowed array — and their views, inside an inlined
    law — take none. Safe when the owner outlives the views (a function's arguments
    while it runs) and nothing keeps a view beyond that. (Compiled, it is a numba
    intrinsic, defined when the kernels materialize: refer to it as
    ``skelarm.compiled.borrowed`` from compiled code.)
    """
    return array


def _define_intrinsics() -> None:
    """Define `borrowed` and the intrinsic of `prefetch_row` (when the kernels
    materialize: importing this module imports no numba)."""
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def borrowed(typingctx: Any, array: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            source = context.make_array(signature.args[0])(context, builder, value=args[0])
            view = context.make_array(signature.return_type)(context, builder)
            cgutils.copy_struct(view, source)
            view.meminfo = cgutils.get_null_value(view.meminfo.type)
            view.parent = cgutils.get_null_value(view.parent.type)
            return view._getvalue()

        return array(array), codegen

    @intrinsic
    def prefetch(typingctx: Any, table: Any, row: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            array = context.make_array(signature.args[0])(context, builder, value=args[0])
            stride = cgutils.unpack_tuple(builder, array.strides)[0]
            start = builder.ptrtoint(array.data, stride.type)
            address = builder.add(start, builder.mul(args[1], stride))
            i32 = ir.IntType(32)
            pointer = ir.IntType(8).as_pointer()
            prototype = ir.FunctionType(ir.VoidType(), [pointer, i32, i32, i32])
            fn = cgutils.get_or_insert_function(builder.module, prototype, "llvm.prefetch.p0")
            # read, high locality, data cache: a hint, which never faults
            builder.call(
                fn, [builder.inttoptr(address, pointer), *(ir.Constant(i32, v) for v in (0, 3, 1))]
            )
            return context.get_dummy_value()

        return types.void(table, types.int64), codegen

    globals()["borrowed"] = borrowed
    globals()["_prefetch"] = prefetch


lazyjit.on_materialize(_define_intrinsics)


def _no_prefetch(table: Any, row: int) -> None:
    """`prefetch_row` in an interpreted run: nothing to ask."""


@lazyjit.kernel(interpreted=_no_prefetch)
def prefetch_row(table, row):
    """Ask the cache for row ``row`` of a 2-D ``table`` ahead of its use (any row: a
    hint, which never faults); interpreted, nothing. For code reading many tables a row
    at a time, as a batched loop's arms each sample their own reference: more streams
    than the hardware prefetcher follows."""
    _prefetch(table, row)  # type: ignore[name-defined]  # noqa: F821  (an intrinsic, above)


@compiled_function
def no_update(t, dt, P, q, dq, params, state, ref, work):
    """The ``update`` of a law without internal state."""


# --------------------------------------------------------------------------------------
# Helpers for laws
# --------------------------------------------------------------------------------------
@inline_function
def sample_joint_reference(ref, t, q_r, dq_r, ddq_r):
    """Write (q_r, q̇_r, q̈_r) at ``t`` from a `joint_reference_table` into the outputs.

    Exactly `SampledJointReference.sample`: the first sample before the first time,
    the last value at rest after the last, a sample itself on a sample time, linear
    interpolation between samples (same expression, same rounding).
    """
    _sample(ref, t, 0.0, q_r, 0, dq_r, 0, ddq_r, 0)


@inline_function
def sample_joint_reference_from(ref, t, cursor, q_r, dq_r, ddq_r):
    """`sample_joint_reference` (the same values, bit for bit), faster along a run.

    ``cursor`` (a one-element array the caller keeps between calls) holds the row the
    last call found. It is only a hint: when ``t`` lies after the time of the row
    before it (a run moving forward), the search walks on from there, a row or two per
    step, touching only the rows it returns; otherwise (a first call, a jump back) it
    searches the whole table. Any value of the cursor gives the same result, for the
    increasing times every joint reference has.
    """
    cursor[0] = _sample(ref, t, cursor[0], q_r, 0, dq_r, 0, ddq_r, 0)


@inline_function
def sample_joint_reference_into(ref, t, out, at):
    """`sample_joint_reference_from` on one flat array, for a law's ``work``: q_r into
    ``out[at : at + n]``, q̇_r and q̈_r right after it, the cursor at ``out[at + 3n]``
    (3n + 1 values from ``at``), so that a law takes no views of its arrays."""
    n = (ref.shape[1] - 1) // 3
    c = at + 3 * n
    out[c] = _sample(ref, t, out[c], out, at, out, at + n, out, at + 2 * n)


_AHEAD = 4
"""Rows `_sample` asks the cache for ahead of the one it reads (`prefetch_row`)."""


@inline_function
def _sample(ref, t, hint, q_r, iq, dq_r, idq, ddq_r, iddq):
    """The sample at ``t`` into q_r[iq + i], q̇_r[idq + i], q̈_r[iddq + i] (separate
    vectors or one flat array); returns the row it used, the next call's ``hint``
    (0 before the table, the row count after it).

    One body, no calls along a run (the search is the only call, on a jump): a law
    calls this every step.
    """
    last = ref.shape[0] - 1
    if 0.0 < hint <= last + 1 and ref[int(hint) - 1, 0] < t:  # "0.0 < hint" rejects NaN
        # Moving forward: t is after the row before the hint (so not before the table).
        row = int(hint)
        while row <= last and ref[row, 0] < t:
            row += 1
    else:
        row = _find_row(ref, t)
    # The rows a run moving forward reads a few steps on: a batched loop's arms each
    # walk their own table, more streams than the hardware prefetcher follows.
    prefetch_row(ref, row + _AHEAD)
    n = (ref.shape[1] - 1) // 3
    if row > last:  # after the table: the last value, at rest
        for i in range(n):
            q_r[iq + i] = ref[last, 1 + i]
            dq_r[idq + i] = 0.0
            ddq_r[iddq + i] = 0.0
    elif row == 0 or ref[row, 0] == t:  # before the table, or on a sample time
        for i in range(n):
            q_r[iq + i] = ref[row, 1 + i]
            dq_r[idq + i] = ref[row, 1 + n + i]
            ddq_r[iddq + i] = ref[row, 1 + 2 * n + i]
    else:  # between rows row - 1 and row
        w = (t - ref[row - 1, 0]) / (ref[row, 0] - ref[row - 1, 0])
        for i in range(n):
            q_r[iq + i] = (1.0 - w) * ref[row - 1, 1 + i] + w * ref[row, 1 + i]
            dq_r[idq + i] = (1.0 - w) * ref[row - 1, 1 + n + i] + w * ref[row, 1 + n + i]
            ddq_r[iddq + i] = (1.0 - w) * ref[row - 1, 1 + 2 * n + i] + w * ref[row, 1 + 2 * n + i]
    return row


@compiled_function
def _find_row(ref, t):
    """The first row whose time is at or after ``t`` (numpy's searchsorted, by binary
    search): 0 at or before the first time, the row count after the last."""
    last = ref.shape[0] - 1
    if t <= ref[0, 0]:
        return 0
    if t > ref[last, 0]:
        return last + 1
    lo = 0
    hi = last
    while lo < hi:
        mid = (lo + hi) // 2
        if ref[mid, 0] < t:
            lo = mid + 1
        else:
            hi = mid
    return lo


@compiled_function
def tip_jacobian(P, base_length, q, tip, jac):
    """Tip position (2,) and endpoint Jacobian (2, n) of the chain, in one pass.

    The sums run in the order of `skelarm.forward_kinematics` (segments summed from
    the base, then offset by it), so the tip agrees with ``Skeleton.tip``.
    """
    n = q.shape[0]
    theta = 0.0
    sx = 0.0
    sy = 0.0
    for i in range(n):
        jac[0, i] = base_length + sx if i else base_length  # joint i, turned below
        jac[1, i] = 0.0 + sy if i else 0.0
        theta += q[i]
        sx += P[i, 0] * math.cos(theta)
        sy += P[i, 0] * math.sin(theta)
    x = base_length + sx
    y = 0.0 + sy
    for i in range(n):
        px = jac[0, i]
        jac[0, i] = -(y - jac[1, i])
        jac[1, i] = x - px
    tip[0] = x
    tip[1] = y


def joint_reference_table(reference: Any) -> FloatArray | None:
    """A sampled joint reference as the table [t, q_r (n), q̇_r (n), q̈_r (n)] per row,
    the ``ref`` a law samples with `sample_joint_reference`; None for other references.
    The reference's own read-only `SampledJointReference.table`: a `CompiledLaw`
    given it makes its own copy."""
    from skelarm.control import SampledJointReference

    return reference.table if isinstance(reference, SampledJointReference) else None


# --------------------------------------------------------------------------------------
# The protocol object
# --------------------------------------------------------------------------------------
class _Function:
    """A compiled function as a numba first-class function value.

    Passing a dispatcher where a ``FunctionType`` is expected makes numba look its
    compiled address up on every call (~100 µs); this holds the address once.
    """

    def __init__(self, dispatcher: Any, signature: Any) -> None:
        from numba import types
        from numba.experimental.function_type import _get_wrapper_address

        self.dispatcher = dispatcher  # keeps the compiled code alive
        self._address = _get_wrapper_address(dispatcher, signature)
        self._numba_type_ = types.FunctionType(signature)

    def __wrapper_address__(self) -> int:
        return self._address


_FUNCTIONS: dict[tuple[int, int], _Function] = {}
_COMPILED: dict[tuple[int, str], Any] = {}  # (id, signature name) -> the function compiled


def _function(dispatcher: Any, signature: Any) -> _Function:
    """The `_Function` of a dispatcher, made once per process (the lookup costs ~0.1 ms)."""
    if isinstance(dispatcher, lazyjit.LazyKernel):
        lazyjit.materialize()
        dispatcher = dispatcher.dispatcher
    key = (id(dispatcher), id(signature))
    value = _FUNCTIONS.get(key)
    if value is None or value.dispatcher is not dispatcher:
        value = _FUNCTIONS[key] = _Function(dispatcher, signature)
    return value


def _channel_layout(channels: Mapping[str, ChannelInfo]) -> tuple[tuple[str, int, int, bool], ...]:
    layout = []
    start = 0
    for name, info in channels.items():
        width = len(info.columns) or 1
        layout.append((name, start, width, not info.columns))
        start += width
    return tuple(layout)


def _writable(value: Any, ndim: int) -> FloatArray:
    array = np.array(value, dtype=np.float64, order="C", ndmin=ndim)
    if array.ndim != ndim:
        raise ValueError(f"a compiled law's array needs {ndim} dimensions, got {array.ndim}")
    return array


def _reference(value: Any) -> FloatArray:
    """A law's ``reference``: a read-only C-contiguous 2-D float64 array as it is (a
    sampled reference's own `SampledJointReference.table`, shared until the law is
    called: `CompiledLaw._own_reference`), anything else as the law's own copy."""
    if (
        type(value) is np.ndarray
        and value.ndim == 2
        and value.dtype == np.float64
        and value.flags.c_contiguous
        and not value.flags.writeable
    ):
        return value
    return _writable(value, 2)


@attrs.define(eq=False)
class CompiledLaw:
    """A controller's law as compiled functions and the flat arrays they work on.

    ``law`` and ``update`` are ``@compiled_function`` (numba) functions of
    `LAW_SIGNATURE` / `UPDATE_SIGNATURE`; ``params``, ``state``, ``reference`` and
    ``work`` are the controller's own arrays (``state`` is advanced in place, by the
    compiled loop and by `advance` alike; a read-only ``reference`` is shared until
    the law is first called, which then gets its own copy: a study builds a thousand
    laws, and its batched loop reads their tables once, so each law copying its
    reference's 1000-row table up front cost 15 % of building the study's scenarios,
    measured — in page faults mostly); ``channels`` declares the logged channels in
    the order the law writes them (a channel without columns is one scalar).
    ``interpreted_cost`` is what one step of ``law`` and ``update`` costs run as plain
    Python (CPU seconds, for `choose_tier`); None means `LAW_COST` per joint, right for
    a law doing a dynamics pass or two.

    ``arms`` (optional) is ``law`` over a block of arms, for a batched loop (e.g.
    `skelarm_study`): a ``@compiled_function``
    ``arms(k, dt, P, cs, x, params, state, ref, work, tau, chan, a0, count)`` calling
    ``law`` (an `inline_function`, so it is inlined) for arms a0 … a0 + count − 1 at
    t = k·dt[arm]. ``dt``, ``params``, ``state``, ``ref``, ``work`` are indexed by the
    arm; the block's arrays have the arms innermost, column c = arm − a0 being that
    arm's: ``P`` (n, 7, W) the models, ``cs`` (2n, W) the cosines then the sines of
    the absolute link angles at the state (what the plant and a law at q share), ``x``
    (2n, W) the state q then q̇, and the outputs ``tau`` (n, W) and ``chan``
    (width, W). Column views (``x[:n, c]``) are the law's arrays; views of arrays made
    per arm and step should be of `borrowed` arrays. One call per block and step
    instead of one per arm, whose cost is most of a small law's.

    The controller's Python `control`/`update` should call `control`/`advance`, so the
    Python loop and the compiled loop run the same law.
    """

    law: Any
    update: Any
    params: FloatArray = attrs.field(converter=lambda v: _writable(v, 1))
    state: FloatArray = attrs.field(converter=lambda v: _writable(v, 1))
    channels: Mapping[str, ChannelInfo] = attrs.field(factory=dict)
    reference: FloatArray = attrs.field(factory=lambda: np.zeros((1, 1)), converter=_reference)
    work: FloatArray = attrs.field(factory=lambda: np.zeros(1), converter=lambda v: _writable(v, 1))
    num_joints: int = attrs.field(kw_only=True)
    interpreted_cost: float | None = attrs.field(default=None, kw_only=True)
    arms: Any = attrs.field(default=None, kw_only=True)
    # Made here, never converted: no on_setattr pipe (a study builds a thousand laws).
    tau: FloatArray = attrs.field(init=False, on_setattr=attrs.setters.NO_OP)
    chan: FloatArray = attrs.field(init=False, on_setattr=attrs.setters.NO_OP)
    layout: tuple[tuple[str, int, int, bool], ...] = attrs.field(
        init=False, on_setattr=attrs.setters.NO_OP
    )
    _ready: bool = attrs.field(init=False, default=False, on_setattr=attrs.setters.NO_OP)

    def __attrs_post_init__(self) -> None:
        layout = _channel_layout(self.channels)
        width = sum(w for _, _, w, _ in layout)
        set_plain(
            self,
            layout=layout,
            tau=np.zeros(self.num_joints),
            chan=np.zeros(max(width, 1)),
            _ready=False,
        )

    def _compile(self) -> None:
        # Compile (or load from the cache) for exactly the protocol's signatures, on first
        # use: building a controller (e.g. to validate a scenario) compiles nothing.
        lazyjit.materialize()
        for function, name in ((self.law, "LAW_SIGNATURE"), (self.update, "UPDATE_SIGNATURE")):
            key = (id(function), name)
            if _COMPILED.get(key) is not function:  # once per process: ~0.3 ms per call
                function.compile(_signature(name))
                _COMPILED[key] = function
        self._ready = True

    def _own_reference(self) -> None:
        """A shared (read-only) ``reference`` replaced by the law's own copy: its
        functions take writable arrays, and a law may write its ``ref``."""
        if not self.reference.flags.writeable:
            # Past the converter, which would keep nothing but copy again.
            object.__setattr__(self, "reference", np.array(self.reference))

    def step_cost(self) -> float:
        """CPU seconds of one interpreted step of ``law`` and ``update``."""
        if self.interpreted_cost is not None:
            return self.interpreted_cost
        return LAW_COST * self.num_joints

    @property
    def channel_width(self) -> int:
        """Total number of logged values per frame."""
        return sum(w for _, _, w, _ in self.layout)

    def functions(self) -> tuple[_Function, _Function]:
        """(law, update) as first-class function values for a compiled loop (which
        takes the law's arrays: ``reference`` is the law's own from here on)."""
        if not self._ready:
            self._compile()
        self._own_reference()
        return (
            _function(self.law, _signature("LAW_SIGNATURE")),
            _function(self.update, _signature("UPDATE_SIGNATURE")),
        )

    def control(self, t: float, P: FloatArray, q: FloatArray, dq: FloatArray) -> FloatArray:
        """τ at time ``t`` (a new array) from the read-only state ``q``, ``dq``."""
        if not self._ready:
            self._compile()
        self._own_reference()
        self.law(
            t, P, q, dq, self.params, self.state, self.reference, self.work, self.tau, self.chan
        )
        return self.tau.copy()

    def advance(self, t: float, dt: float, P: FloatArray, q: FloatArray, dq: FloatArray) -> None:
        """One ``update`` of the state."""
        if not self._ready:
            self._compile()
        self._own_reference()
        self.update(t, dt, P, q, dq, self.params, self.state, self.reference, self.work)

    def channel_values(self) -> dict[str, Any]:
        """The channels the last `control` wrote, by name (copies)."""
        chan = self.chan
        return {
            name: float(chan[start]) if scalar else chan[start : start + width].copy()
            for name, start, width, scalar in self.layout
        }


# --------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------
@compiled_function
def _plant_default(P, q, dq, tau, dt, gravity, f_tip, friction, integrator, limits, q_out, dq_out):
    """Semi-implicit Euler with clamped (limits 1) or no (0) stops: ``kernels.step_into``."""
    _step_kernel(P, q, dq, tau, dt, gravity, f_tip, friction, limits == CLAMP, q_out, dq_out)


@compiled_function
def _plant_any(P, q, dq, tau, dt, gravity, f_tip, friction, integrator, limits, q_out, dq_out):
    """Every integrator and limit model: `skelarm.integrators.plant_step`."""
    plant_step(P, q, dq, tau, dt, gravity, f_tip, friction, integrator, limits, q_out, dq_out)


LAW_COST = 15e-6
"""CPU seconds per joint of an interpreted step of a typical law and its update."""
PLANT_COST = 20e-6
"""CPU seconds per joint of an interpreted semi-implicit Euler step with clamped stops
(×4 for RK4, ×3 for constraint limits). With `LAW_COST` and `LOOP_COST`: 80 µs a
step for two joints, 150 µs for four (measured 60–75 and 130–200 µs for the trackers
and endpoint laws)."""
LOOP_COST = 10e-6
"""CPU seconds per step of the interpreted loop's own work (recording, checks)."""


def interpreted_step_cost(law: CompiledLaw, integrator: int, limits: int) -> float:
    """The estimated CPU seconds of one interpreted step of ``law`` on the plant
    ``integrator``/``limits``: `LOOP_COST` + the law's `CompiledLaw.step_cost` +
    `PLANT_COST` per joint (×4 for RK4, ×3 for constraint limits)."""
    factor = 4.0 if integrator != SEMI_IMPLICIT_EULER else 1.0
    factor *= 3.0 if limits == CONSTRAINT else 1.0
    return LOOP_COST + law.step_cost() + factor * PLANT_COST * law.num_joints


def choose_tier(law: CompiledLaw, steps: int, integrator: int, limits: int) -> str:
    """``"interpreted"`` or ``"compiled"``: the quicker way to run ``law`` for ``steps``
    steps in this process: `skelarm.lazyjit.prefer_python` on the estimated interpreted
    cost (`interpreted_step_cost` per step) against getting the loop, law, update and
    plant compiled (already here; cached on disk; or to be compiled)."""
    plant = _plant_kernel(integrator, limits)
    per_step = interpreted_step_cost(law, integrator, limits)
    functions = (_run_loop, law.law, law.update, plant)
    return "interpreted" if lazyjit.prefer_python(steps * per_step, *functions) else "compiled"


def _plant_kernel(integrator: int, limits: int) -> Any:
    # The run loop calls the plant through a first-class function too, so that a run
    # compiles only the step it uses (RK4 and the constraint solver compile slowly).
    simple = integrator == SEMI_IMPLICIT_EULER and limits != CONSTRAINT
    return _plant_default if simple else _plant_any


# Compiled on first use (cached on disk): every argument type is fixed, so there is one
# specialisation for every law.
@compiled_function
def _run_loop(
    law,
    update,
    plant,
    P,
    base_length,
    dt,
    gravity,
    friction,
    integrator,
    limits,
    forces,
    k_start,
    k_stop,
    steps,
    params,
    state,
    ref,
    work,
    q,
    dq,
    out_t,
    out_q,
    out_dq,
    out_tau,
    out_tip,
    out_f,
    out_chan,
    failed,
    raised,
):
    """Steps k_start ≤ k < k_stop (plus the final frame when k_stop = steps).

    Returns (0, k) on success, (1, k) for a non-finite torque at step k (not recorded),
    (2, k) for a non-finite state after integrating step k (frame k recorded), (3, k)
    when the law or update raised at step k (not recorded), (4, k) when the plant step
    raised integrating step k (frame k recorded). Same order as `Simulation.step`:
    update, control, check τ, record, integrate, check.

    An exception inside a first-class function cannot cross into this loop: numba
    reports it as "unraisable" and returns. `run_compiled`'s hook then sets
    ``raised[0]``, which is checked after every call.
    """
    # Plain element loops throughout: array expressions compile much slower.
    n = q.shape[0]
    width = out_chan.shape[1]
    tau = np.empty(n)
    chan = np.empty(width)
    f_tip = np.zeros(2)
    q_next = np.empty(n)
    dq_next = np.empty(n)
    tip = np.empty(2)
    record_force = out_f.shape[0] > 0
    end = k_stop + 1 if k_stop == steps else k_stop
    for k in range(k_start, end):
        t = k * dt
        update(t, dt, P, q, dq, params, state, ref, work)
        if raised[0] == 0.0:
            law(t, P, q, dq, params, state, ref, work, tau, chan)
        if raised[0] != 0.0:
            return 3, k
        for i in range(n):
            if not math.isfinite(tau[i]):
                for j in range(n):
                    failed[0, j] = tau[j]
                return 1, k
        if k < forces.shape[0]:
            f_tip[0] = forces[k, 0]
            f_tip[1] = forces[k, 1]
        else:
            f_tip[0] = 0.0
            f_tip[1] = 0.0
        out_t[k] = t
        for i in range(n):
            out_q[k, i] = q[i]
            out_dq[k, i] = dq[i]
            out_tau[k, i] = tau[i]
        _tip_kernel(P, base_length, q, tip)
        out_tip[k, 0] = tip[0]
        out_tip[k, 1] = tip[1]
        if record_force:
            out_f[k, 0] = f_tip[0]
            out_f[k, 1] = f_tip[1]
        for i in range(width):
            out_chan[k, i] = chan[i]
        if k == steps:
            break  # the final frame: recorded, not integrated
        plant(P, q, dq, tau, dt, gravity, f_tip, friction, integrator, limits, q_next, dq_next)
        if raised[0] != 0.0:
            return 4, k
        for i in range(n):
            if not (math.isfinite(q_next[i]) and math.isfinite(dq_next[i])):
                for j in range(n):
                    failed[1, j] = q_next[j]
                    failed[2, j] = dq_next[j]
                return 2, k
        for i in range(n):
            q[i] = q_next[i]
            dq[i] = dq_next[i]
    return 0, k_stop


def _catching(function: Any, raised: FloatArray, exceptions: list[BaseException]) -> Any:
    """``function`` (plain Python) behaving as a first-class function does in the
    compiled loop: an exception it raises is kept, sets ``raised[0]`` and returns."""

    def call(*args: Any) -> None:
        try:
            function(*args)
        except Exception as exc:
            if not exceptions:
                exceptions.append(exc)
            raised[0] = 1.0

    return call


@contextmanager
def _unraisable_into(raised: FloatArray, exceptions: list[BaseException]) -> Iterator[None]:
    """While the compiled loop runs, an exception numba reports as unraisable (one
    raised inside a first-class function) sets ``raised[0]`` and is kept, not printed."""
    previous = sys.unraisablehook
    loop_thread = threading.get_ident()

    def hook(info: Any) -> None:
        if info.exc_value is None or threading.get_ident() != loop_thread:
            previous(info)  # not from this loop
            return
        if not exceptions:
            exceptions.append(info.exc_value)
        raised[0] = 1.0

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def run_compiled(
    skeleton: Any,
    controller: Any,
    law: CompiledLaw,
    *,
    steps: int,
    dt: float,
    gravity: Any,
    integrator: int,
    limits: int,
    friction: Any,
    extra: Mapping[str, Any] | None,
    forces: FloatArray | None,
    progress: Any = None,
    interpreted: bool = False,
) -> Any:
    """Run ``law`` (offered by ``controller``, already reset on ``skeleton``) for
    ``steps`` steps plus the final frame; the `StateLog` the Python loop would record.
    ``integrator`` and ``limits`` are the plant step's kernel codes
    (`skelarm.integrators.integrator_code`, `limits_code`; `NO_LIMITS` for no stops).

    ``interpreted`` runs the same loop, law and plant as plain Python
    (`skelarm.lazyjit.python_function`): no numba import, no compiling; see
    `choose_tier` for when that is the faster way.

    Raises `SimulationError` (naming time and step, carrying the frames so far) when
    the torque or the state becomes non-finite, and `ControllerError` when the law or
    its update raises, with the Python loop's messages.
    """
    from skelarm.recording import StateLog
    from skelarm.simulate import (
        EXTERNAL_FORCE,
        RunInterrupted,
        SimulationError,
        base_channels,
        controller_fault,
    )

    model = skeleton.model
    n = model.num_joints
    P = model.packed
    q = np.array(skeleton.q, dtype=np.float64)
    dq = np.array(skeleton.dq, dtype=np.float64)
    frames = steps + 1
    out = {
        "time": np.empty(frames),
        "q": np.empty((frames, n)),
        "dq": np.empty((frames, n)),
        "tau": np.empty((frames, n)),
        "tip": np.empty((frames, 2)),
    }
    record_force = forces is not None
    f_out = np.empty((frames, 2)) if record_force else np.empty((0, 2))
    chan_out = np.empty((frames, max(law.channel_width, 1)))
    failed = np.zeros((3, n))
    raised = np.zeros(1)
    force_table = (
        np.array(forces, dtype=np.float64, order="C") if record_force else np.empty((0, 2))
    )
    exceptions: list[BaseException] = []
    law._own_reference()  # the loop takes the law's arrays (`CompiledLaw.functions`)
    if interpreted:
        loop: Any = lazyjit.python_function(_run_loop)
        law_fn, update_fn, plant_fn = (
            _catching(lazyjit.python_function(f), raised, exceptions)
            for f in (law.law, law.update, _plant_kernel(integrator, limits))
        )
    else:
        # The kernels the loop calls must be numba dispatchers, not lazy proxies, by now.
        lazyjit.materialize()
        loop = _run_loop
        law_fn, update_fn = law.functions()
        plant_fn = _function(_plant_kernel(integrator, limits), _signature("PLANT_SIGNATURE"))
    arguments = (
        P,
        float(model.base_length),
        float(dt),
        np.array(gravity, dtype=np.float64).reshape(2),
        np.array(_friction(model, friction), dtype=np.float64),
        int(integrator),
        int(limits),
        force_table,
    )
    # Interpreted, the loop runs in chunks too: Ctrl-C keeps the chunks done.
    chunk = steps if progress is None and not interpreted else max(1, steps // 20)
    k = 0
    code = 0
    interrupted = False
    while True:
        stop = min(k + chunk, steps)
        try:
            with _unraisable_into(raised, exceptions), np.errstate(all="ignore"):
                code, k = loop(
                    law_fn,
                    update_fn,
                    plant_fn,
                    *arguments,
                    k,
                    stop,
                    steps,
                    law.params,
                    law.state,
                    law.reference,
                    law.work,
                    q,
                    dq,
                    out["time"],
                    out["q"],
                    out["dq"],
                    out["tau"],
                    out["tip"],
                    f_out,
                    chan_out,
                    failed,
                    raised,
                )
        except KeyboardInterrupt:
            if not interpreted:
                raise
            interrupted = True  # frames from k on are incomplete
            break
        if code or stop >= steps:
            break
        if progress is not None:
            progress(stop, steps)
    recorded = k if interrupted else {1: k, 2: k + 1, 3: k, 4: k + 1}.get(code, frames)
    channels: dict[str, FloatArray] = {name: out[name][:recorded] for name in out}
    infos = base_channels(n)
    if record_force:
        channels["f_ext"] = f_out[:recorded]
        infos["f_ext"] = EXTERNAL_FORCE
    for name, start, width, scalar in law.layout:
        values = chan_out[:recorded, start : start + width]
        channels[name] = values[:, 0] if scalar else values
    infos.update(controller.channel_info())
    log = StateLog.from_channels(
        channels if recorded else {}, geometry=model.to_dict(), extra=extra
    )
    for name, info in infos.items():
        log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
    if interrupted:
        raise RunInterrupted(log) from None
    if code in (3, 4):
        exc = exceptions[0] if exceptions else RuntimeError("a compiled function raised")
        if code == 3:
            raise controller_fault(controller, k * dt, k, "computing the torque", exc, log) from exc
        raise SimulationError(
            f"the plant step raised at t = {k * dt:.6g} s (step {k}): {type(exc).__name__}: {exc}",
            time=k * dt,
            step=k,
            quantity="state",
            log=log,
        ) from exc
    if code:
        t = k * dt
        if code == 1:
            message = f"the controller returned a non-finite torque {failed[0].tolist()}"
            quantity = "tau"
        else:
            message = (
                "the state became non-finite after integrating "
                f"(q = {failed[1].tolist()}, dq = {failed[2].tolist()})"
            )
            quantity = "state"
        raise SimulationError(
            f"simulation diverged at t = {t:.6g} s (step {k}): {message}",
            time=t,
            step=k,
            quantity=quantity,
            log=log,
        )
    if progress is not None:
        progress(steps, steps)
    return log
