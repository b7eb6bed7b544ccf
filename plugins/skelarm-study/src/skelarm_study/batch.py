"""The batched loop: many runs as one compiled loop over all their arms.

Runs whose controller offers a compiled law (`skelarm.compiled.CompiledLaw`: the
joint trackers, the endpoint reaching laws, any plugin's law of that protocol) are
grouped by (law, update, joint count, step count, integrator, limits, array shapes);
each group is cut into blocks of arms run in parallel on threads (the block loop is
compiled and releases the GIL). Within a block:

* the controller's own law and update functions are called for each arm with that
  arm's arrays — the very functions the compiled single run and the Python
  ``control()`` call, so a law exists once — or the law's form over a block
  (`skelarm.compiled.CompiledLaw.arms`), one call on the block's arms-innermost state,
  link-angle cosines and sines (the plant's, computed once per step), torques and
  channels;
* the plant advances every arm at once with the arms innermost (structure of arrays,
  `skelarm.batched`) for the semi-implicit Euler step (hard stops or none); other
  integrators and limit models step each arm with the kernel's ``plant_step``.

Each step does what `skelarm.compiled` does for one arm, in the same order and with
the same arithmetic: update, law, non-finite-torque check, the frame, the plant step,
non-finite-state check; a final frame at t_end. So every run's log is bit for bit the
log `run_scenario` gives for that run alone (the study tests check it per law).
"""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numba
import numpy as np

from skelarm import compiled
from skelarm.batched import link_angles_soa, step2, step_soa, tip_soa, workspace
from skelarm.control import Controller
from skelarm.integrators import CLAMP, NO_LIMITS, SEMI_IMPLICIT_EULER, plant_step
from skelarm.lazyjit import prefer_python, source_function
from skelarm.recording import StateLog
from skelarm.scenario import RunSettings, Scenario, resolve_run, run_metadata
from skelarm.simulate import base_channels, plant_codes, plant_terms
from skelarm_study.rows import OK, status_diverged

__all__ = [
    "BLOCK",
    "FramePool",
    "Group",
    "arm_log",
    "arm_status",
    "batch_groups",
    "offers_law",
    "offers_law_of",
    "pack",
    "quicker_singly",
    "run_batched",
    "run_group",
]

BLOCK = 64
"""Arms per block: a block's arrays stay in cache; blocks run in parallel."""


def offers_law(controller: Controller) -> bool:
    """Whether ``controller``'s class can offer a compiled law (it may still decline)."""
    return type(controller).compiled_law is not Controller.compiled_law


def offers_law_of(scenario: Scenario) -> bool:
    """Whether ``scenario``'s controller can offer a compiled law (a batched run)."""
    return scenario.controller is not None and offers_law(scenario.controller)


# --------------------------------------------------------------------------------------
# The compiled block loop
# --------------------------------------------------------------------------------------
def _block_scratch(group: Group, a0: int, a1: int) -> tuple[np.ndarray, ...]:
    """The arm-major arrays the block loop lends the laws, owned by its caller: q, q̇
    (from the initial state), the next q, q̇, τ, the channels, a zero tip force."""
    n = group.q0.shape[1]
    count = a1 - a0
    width = max(group.CH.shape[1], 1)
    return (
        group.q0[a0:a1].copy(),
        group.dq0[a0:a1].copy(),
        np.empty((count, n)),
        np.empty((count, n)),
        np.empty((count, n)),
        np.empty((count, width)),
        np.zeros((1, 2)),
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _law_pass(
    law, update, arms, stateless, k, dt, P3, qa, dqa, params, state, ref, work, tau_a, chan_a,
    P, cs, x, tau, chan, a0, B, alive, frames, failed, T,
):  # fmt: skip
    """Step k's update and law for the block's arms a0 … a0 + B − 1, the
    non-finite-torque check, the times: the torques into ``tau`` (n, W) and the channels
    into ``chan`` (width, W), the arms innermost.

    ``arms``: the law's form over a block (`skelarm.compiled.CompiledLaw.arms`, the law
    inlined), one call on the block's arms-innermost model ``P`` (n, 7, W), link angles
    ``cs`` (cosines, then sines: 2n, W) and state ``x`` (q, then q̇: 2n, W); None: the
    law called per arm (``law``, a first-class function) on the arm-major rows ``qa``,
    ``dqa``, ``tau_a``, ``chan_a``. The updates come first, all of them: the arms are
    independent.
    """
    if not stateless:
        for a in range(B):
            arm = a0 + a
            update(
                k * dt[arm], dt[arm], P3[arm], qa[a], dqa[a], params[arm], state[arm],
                ref[arm], work[arm],
            )  # fmt: skip
    n = tau.shape[0]
    if arms is not None:
        arms(k, dt, P, cs, x, params, state, ref, work, tau, chan, a0, B)
    else:
        for a in range(B):
            arm = a0 + a
            law(
                k * dt[arm], P3[arm], qa[a], dqa[a], params[arm], state[arm], ref[arm],
                work[arm], tau_a[a], chan_a[a],
            )  # fmt: skip
        for i in range(n):
            for a in range(B):
                tau[i, a] = tau_a[a, i]
        for j in range(chan_a.shape[1]):
            for a in range(B):
                chan[j, a] = chan_a[a, j]
    for i in range(n):
        for a in range(B):
            if alive[a] and not math.isfinite(tau[i, a]):
                alive[a] = False  # diverged at step k: frames 0..k-1 kept
                frames[a0 + a] = k
                failed[a0 + a] = k
    for a in range(B):
        T[k, a0 + a] = k * dt[a0 + a]


@numba.njit(cache=True, nogil=True)
def _run_block(
    law,
    update,
    arms,
    P3,
    P,
    base,
    dt,
    g3,
    gs,
    mu3,
    mus,
    integrator,
    limits,
    params,
    state,
    ref,
    work,
    q0,
    dq0,
    steps,
    a0,
    a1,
    T,
    Q,
    DQ,
    TAU,
    TIP,
    CH,
    frames,
    failed,
    scratch,
    stateless,
):
    """Arms a0 ≤ a < a1 of a group: all steps and the final frame.

    Per-arm arrays (``P3``, ``g3``, ``mu3``, ``params``, ``state``, ``ref``, ``work``,
    ``q0``, ``dq0``) have the arm axis first, as the law takes them; the plant's (``P``,
    ``gs``, ``mus``) and the frames have it last. ``scratch`` is `_block_scratch`.
    ``stateless``: the update is `no_update`, not called (a call per arm and step).
    """
    n = q0.shape[1]
    B = a1 - a0
    width = CH.shape[1]
    Pb = np.ascontiguousarray(P[:, :, a0:a1])
    gb = np.ascontiguousarray(gs[:, a0:a1])
    mub = np.ascontiguousarray(mus[:, a0:a1])
    dtb = dt[a0:a1].copy()
    baseb = base[a0:a1].copy()
    arrays_step = integrator == SEMI_IMPLICIT_EULER and limits <= CLAMP
    enforce = np.full(B, limits == CLAMP)
    ws = workspace(n, B)
    # The arrays the law and update see, per arm, as borrowed views (`skelarm.compiled.borrowed`):
    # their owners (the arguments, `scratch` included) outlive this call.
    P3 = compiled.borrowed(P3)
    g3 = compiled.borrowed(g3)
    mu3 = compiled.borrowed(mu3)
    params = compiled.borrowed(params)
    state = compiled.borrowed(state)
    ref = compiled.borrowed(ref)
    work = compiled.borrowed(work)
    qa = compiled.borrowed(scratch[0])  # arm-major state, what a per-arm law and update read
    dqa = compiled.borrowed(scratch[1])
    qa_next = compiled.borrowed(scratch[2])
    dqa_next = compiled.borrowed(scratch[3])
    tau_a = compiled.borrowed(scratch[4])
    chan_a = compiled.borrowed(scratch[5])
    # Arms innermost: the state (q, then q̇), what the plant advances and a block law
    # reads, the link angles' cosines and sines, the torques, the channels.
    x = np.empty((2 * n, B))
    x_next = np.empty((2 * n, B))
    for i in range(n):
        for a in range(B):
            x[i, a] = qa[a, i]
            x[n + i, a] = dqa[a, i]
    cs = np.empty((2 * n, B))
    tau = np.empty((n, B))
    chan = np.zeros((chan_a.shape[1], B))
    tip = np.empty((2, B))
    zero2 = np.zeros((2, B))
    zero = compiled.borrowed(scratch[6])[0]
    alive = np.ones(B, dtype=np.bool_)
    for k in range(steps + 1):
        link_angles_soa(x[:n], cs[:n], cs[n:])
        _law_pass(
            law, update, arms, stateless, k, dt, P3, qa, dqa, params, state, ref, work,
            tau_a, chan_a, Pb, cs, x, tau, chan, a0, B, alive, frames, failed, T,
        )  # fmt: skip
        tip_soa(Pb, baseb, cs[:n], cs[n:], tip)
        for j in range(2):
            for a in range(B):
                TIP[k, j, a0 + a] = tip[j, a]
        for i in range(n):
            for a in range(B):
                Q[k, i, a0 + a] = x[i, a]
                DQ[k, i, a0 + a] = x[n + i, a]
                TAU[k, i, a0 + a] = tau[i, a]
        for j in range(width):
            for a in range(B):
                CH[k, j, a0 + a] = chan[j, a]
        if k == steps:
            break
        if arrays_step:
            step_soa(
                Pb, x[:n], cs[:n], cs[n:], x[n:], tau, dtb, gb, zero2, mub, enforce, ws,
                x_next[:n], x_next[n:],
            )  # fmt: skip
        else:
            for a in range(B):
                for i in range(n):
                    tau_a[a, i] = tau[i, a]
                plant_step(
                    P3[a0 + a],
                    qa[a],
                    dqa[a],
                    tau_a[a],
                    dtb[a],
                    g3[a0 + a],
                    zero,
                    mu3[a0 + a],
                    integrator,
                    limits,
                    qa_next[a],
                    dqa_next[a],
                )
                for i in range(n):
                    x_next[i, a] = qa_next[a, i]
                    x_next[n + i, a] = dqa_next[a, i]
        for a in range(B):
            if alive[a]:
                for i in range(2 * n):
                    if not math.isfinite(x_next[i, a]):
                        alive[a] = False  # diverged at step k: frames 0..k kept
                        frames[a0 + a] = k + 1
                        failed[a0 + a] = k
                        break
            for i in range(n):
                qa[a, i] = x_next[i, a]
                dqa[a, i] = x_next[n + i, a]
        x, x_next = x_next, x
    for a in range(B):
        if alive[a]:
            frames[a0 + a] = steps + 1
            failed[a0 + a] = -1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _plant2(Pf, x, tau, cs, dtb, gb, mub, enforce, count, nxt):
    """The semi-implicit Euler step (hard stops or none) of arms 0 … count − 1 of a
    two-joint block, `skelarm.batched.step2` per arm, into ``nxt`` (rows q0, q1, q̇0,
    q̇1). The block's arrays are flat, row r at r·BLOCK (a compile-time constant, so the
    compiler proves the rows apart): only arithmetic, the loop vectorises."""
    W = BLOCK
    for a in range(count):
        arm = (
            Pf[a], Pf[W + a], Pf[2 * W + a], Pf[3 * W + a], Pf[4 * W + a], Pf[5 * W + a],
            Pf[6 * W + a], Pf[7 * W + a], Pf[8 * W + a], Pf[9 * W + a], Pf[10 * W + a],
            Pf[11 * W + a], Pf[12 * W + a], Pf[13 * W + a],
        )  # fmt: skip
        q0, q1, v0, v1 = step2(
            arm, x[a], x[W + a], x[2 * W + a], x[3 * W + a], tau[a], tau[W + a],
            cs[a], cs[2 * W + a], cs[W + a], cs[3 * W + a], dtb[a], gb[a], gb[W + a],
            0.0, 0.0, mub[a], mub[W + a], enforce,
        )  # fmt: skip
        nxt[a] = q0
        nxt[W + a] = q1
        nxt[2 * W + a] = v0
        nxt[3 * W + a] = v1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _record2(Pf, baseb, x, tau, cs, count, TIP, Q0, Q1, DQ0, DQ1, TAU0, TAU1):
    """A frame's tip (as `skelarm.batched.tip_soa`, from the link angles' cosines and
    sines ``cs``: rows c0, c1, s0, s1), q, q̇ and τ of a two-joint block into the
    recording's rows (contiguous over the arms)."""
    W = BLOCK
    for a in range(count):
        TIP[0, a] = baseb[a] + Pf[a] * cs[a] + Pf[7 * W + a] * cs[W + a]
        TIP[1, a] = 0.0 + Pf[a] * cs[2 * W + a] + Pf[7 * W + a] * cs[3 * W + a]
        Q0[a] = x[a]
        Q1[a] = x[W + a]
        DQ0[a] = x[2 * W + a]
        DQ1[a] = x[3 * W + a]
        TAU0[a] = tau[a]
        TAU1[a] = tau[W + a]


@numba.njit(cache=True, nogil=True)
def _angles2(x, count, cs):
    """cos and sin of the link angles q0 and q0 + q1 (as `skelarm.batched.link_angles_soa`)
    of a two-joint block into ``cs`` (rows c0, c1, s0, s1): four libm calls per arm."""
    W = BLOCK
    for a in range(count):
        theta = 0.0 + x[a]
        cs[a] = math.cos(theta)
        cs[2 * W + a] = math.sin(theta)
        theta += x[W + a]
        cs[W + a] = math.cos(theta)
        cs[3 * W + a] = math.sin(theta)


@numba.njit(cache=True, nogil=True)
def _block2_arrays(P, base, dt, gs, mus, q0, dq0, a0, a1):
    """The flat block arrays of `_run_block2` for arms a0 … a1 − 1, row r at r·BLOCK:
    the models (row 7·i + column of P[i]), gravity, friction, the initial state (rows
    q0, q1, q̇0, q̇1), dt and the base lengths."""
    W = BLOCK
    B = a1 - a0
    Pf = np.zeros(14 * W)
    for i in range(2):
        for c in range(7):
            for a in range(B):
                Pf[(7 * i + c) * W + a] = P[i, c, a0 + a]
    gb = np.zeros(2 * W)
    mub = np.zeros(2 * W)
    x = np.zeros(4 * W)
    for i in range(2):
        for a in range(B):
            gb[i * W + a] = gs[i, a0 + a]
            mub[i * W + a] = mus[i, a0 + a]
            x[i * W + a] = q0[a0 + a, i]
            x[(2 + i) * W + a] = dq0[a0 + a, i]
    dtb = np.zeros(W)
    baseb = np.zeros(W)
    dtb[:B] = dt[a0:a1]
    baseb[:B] = base[a0:a1]
    return Pf, gb, mub, x, dtb, baseb


@numba.njit(cache=True, nogil=True)
def _run_block2(
    law,
    update,
    arms,
    P3,
    P,
    base,
    dt,
    g3,
    gs,
    mu3,
    mus,
    integrator,
    limits,
    params,
    state,
    ref,
    work,
    q0,
    dq0,
    steps,
    a0,
    a1,
    T,
    Q,
    DQ,
    TAU,
    TIP,
    CH,
    frames,
    failed,
    scratch,
    stateless,
):
    """`_run_block` for two-joint arms stepped by semi-implicit Euler (hard stops or
    none), a0 < a1 ≤ a0 + BLOCK: the same steps, the same arithmetic, with the plant
    as `skelarm.batched.step2` over the block (vectorised) and the link angles' four
    libm calls made once per arm and step, for the plant and the tip alike."""
    W = BLOCK
    B = a1 - a0
    width = CH.shape[1]
    Pf, gb, mub, x, dtb, baseb = _block2_arrays(P, base, dt, gs, mus, q0, dq0, a0, a1)
    enforce = limits == CLAMP
    nxt = np.zeros(4 * W)
    tau = np.zeros(2 * W)
    cs = np.zeros(4 * W)  # the link angles' cosines and sines: rows c0, c1, s0, s1
    # The arrays the law and update see, per arm, as borrowed views (`skelarm.compiled.borrowed`).
    P3 = compiled.borrowed(P3)
    params = compiled.borrowed(params)
    state = compiled.borrowed(state)
    ref = compiled.borrowed(ref)
    work = compiled.borrowed(work)
    qa = compiled.borrowed(scratch[0])  # arm-major state, what a per-arm law and update read
    dqa = compiled.borrowed(scratch[1])
    tau_a = compiled.borrowed(scratch[4])
    chan_a = compiled.borrowed(scratch[5])
    chan = np.zeros((chan_a.shape[1], W))
    # A block law's views of the flat block arrays (rows of W, the arms innermost).
    Pv, csv, xv, tauv = (
        Pf.reshape((2, 7, W)),
        cs.reshape((4, W)),
        x.reshape((4, W)),
        tau.reshape((2, W)),
    )
    per_arm = arms is None or not stateless  # a law or update reads the arm-major state
    alive = np.ones(B, dtype=np.bool_)
    _angles2(x, B, cs)
    for k in range(steps + 1):
        _law_pass(
            law, update, arms, stateless, k, dt, P3, qa, dqa, params, state, ref, work,
            tau_a, chan_a, Pv, csv, xv, tauv, chan, a0, B, alive, frames, failed, T,
        )  # fmt: skip
        _record2(
            Pf, baseb, x, tau, cs, B, TIP[k, :, a0:a1], Q[k, 0, a0:a1], Q[k, 1, a0:a1],
            DQ[k, 0, a0:a1], DQ[k, 1, a0:a1], TAU[k, 0, a0:a1], TAU[k, 1, a0:a1],
        )  # fmt: skip
        for j in range(width):
            for a in range(B):
                CH[k, j, a0 + a] = chan[j, a]
        if k == steps:
            break
        _plant2(Pf, x, tau, cs, dtb, gb, mub, enforce, B, nxt)
        for a in range(B):
            if alive[a]:
                for r in range(4):
                    if not math.isfinite(nxt[r * W + a]):
                        alive[a] = False  # diverged at step k: frames 0..k kept
                        frames[a0 + a] = k + 1
                        failed[a0 + a] = k
                        break
        for r in range(4):
            for a in range(B):
                x[r * W + a] = nxt[r * W + a]
        if per_arm:
            for a in range(B):
                for i in range(2):
                    qa[a, i] = x[i * W + a]
                    dqa[a, i] = x[(2 + i) * W + a]
        _angles2(x, B, cs)
    for a in range(B):
        if alive[a]:
            frames[a0 + a] = steps + 1
            failed[a0 + a] = -1


# --------------------------------------------------------------------------------------
# From scenarios to the loop and back to logs
# --------------------------------------------------------------------------------------
class _Arm:
    """One run's pieces: its settings, controller and compiled law, its plant (the arm
    at its initial state, dt, gravity, friction), the log metadata `run_scenario` embeds."""

    def __init__(self, scenario: Scenario) -> None:
        self.settings: RunSettings = resolve_run(scenario)
        s = self.settings
        self.controller: Any = scenario.take_controller(
            s.dt, gravity=s.gravity, friction=s.friction
        )
        self.scenario = scenario
        integrator, limits = plant_codes(s.integrator, s.limits)
        # The plant as `Simulation` holds it, with no log: a batched run records into
        # the group's arrays.
        self.initial = scenario.skeleton.clone()
        self.dt = float(s.dt)
        self.gravity, self.friction = plant_terms(self.initial.model, s.gravity, s.friction)
        # As simulate_controlled does: the controller is reset on the arm it starts
        # from (this run's own copy, which the loop only reads), then asked for its law.
        self.controller.reset(self.initial)
        self.law: Any = self.controller.compiled_law()  # a CompiledLaw (None: single path)
        self.codes = (integrator, limits if s.enforce_limits else NO_LIMITS)
        self.n = scenario.skeleton.num_joints

    @functools.cached_property
    def extra(self) -> dict[str, Any]:
        """The metadata of the arm's log, as `run_scenario` embeds it (made when a log
        is: most batched runs need none, and it holds a copy of the whole config)."""
        extra = run_metadata(self.scenario, self.settings)
        extra["run"]["loop"] = "batched"
        return extra

    def key(self) -> tuple[Any, ...]:
        """Runs with equal keys share one batched loop."""
        law = self.law
        # By the functions compiled, not the objects held: arms built before numba was
        # loaded hold a kernel's lazy proxy, later ones its dispatcher.
        return (
            source_function(law.law),
            source_function(law.update),
            self.n,
            self.settings.steps,
            self.codes,
            law.params.shape,
            law.state.shape,
            law.reference.shape,
            law.work.shape,
            law.layout,
        )


def _arm_last(rows: list[np.ndarray]) -> np.ndarray:
    return np.ascontiguousarray(np.moveaxis(np.stack(rows), 0, -1), dtype=np.float64)


def _arm_first_into(rows: list[np.ndarray], empty: Any) -> np.ndarray:
    """`_arm_first` of float64 rows of one shape, into ``empty(shape)`` (a `FramePool`'s:
    the references' rows are as big as a run's frames)."""
    out = empty((len(rows), *rows[0].shape))
    return np.stack(rows, out=out)


def _arm_first(rows: list[np.ndarray]) -> np.ndarray:
    return np.ascontiguousarray(np.stack(rows), dtype=np.float64)


class Group(NamedTuple):
    """One batch of arms: the law functions, the inputs, the frames (arm axis last:
    ``Q[:, :, a]`` is arm ``a``'s q channel) and per arm the frames kept and the step
    it diverged at (-1: it did not)."""

    law: Any
    update: Any
    P3: np.ndarray
    P: np.ndarray
    base: np.ndarray
    dt: np.ndarray
    g3: np.ndarray
    gs: np.ndarray
    mu3: np.ndarray
    mus: np.ndarray
    integrator: int
    limits: int
    params: np.ndarray
    state: np.ndarray
    ref: np.ndarray
    work: np.ndarray
    q0: np.ndarray
    dq0: np.ndarray
    steps: int
    T: np.ndarray
    Q: np.ndarray
    DQ: np.ndarray
    TAU: np.ndarray
    TIP: np.ndarray
    CH: np.ndarray
    frames: np.ndarray
    failed: np.ndarray
    arms: Any = None  # the law over a block of arms (CompiledLaw.arms), or None


class FramePool:
    """The frame arrays (``T``, ``Q``, ``DQ``, ``TAU``, ``TIP``, ``CH``) and the stacked
    references (``ref``) of finished groups, kept for the next `pack` of the same shape.

    A fresh array's pages are faulted in (and zeroed) by the operating system as the
    loop first writes them: ~5,000 page faults for a chunk of 256 two-joint arms × 1,000
    steps, 10–25 ms of CPU, every chunk (freed, the memory goes back to the system). A
    reused array's are in already. The block loops write every element of the frame
    arrays (every frame of every arm of a block, a diverged arm's too) and `pack` every
    element of ``ref``, so what a reused array held before is never read: the numbers
    are those of a fresh one.
    """

    def __init__(self) -> None:
        self._spare: dict[tuple[int, ...], list[np.ndarray]] = {}

    def empty(self, shape: tuple[int, ...]) -> np.ndarray:
        """An array of ``shape`` (float64, C order, any content): a spare one, else new."""
        spare = self._spare.get(shape)
        return spare.pop() if spare else np.empty(shape)

    def release(self, group: Group) -> int:
        """Keep ``group``'s frame arrays and ``ref`` that nothing else holds (no log,
        batch or view of them is left: CPython's reference count tells), for the next
        group of their shape; the caller uses none of them after. Returns how many
        were kept."""
        arrays = [group.T, group.Q, group.DQ, group.TAU, group.TIP, group.CH, group.ref]
        kept = 0
        for i in range(len(arrays)):
            if _references(arrays, i) <= _ALONE:
                self._spare.setdefault(arrays[i].shape, []).append(arrays[i])
                kept += 1
        return kept


def _references(arrays: list[np.ndarray], i: int) -> int:
    return sys.getrefcount(arrays[i])


# What `_references` counts for an array that a group tuple and a list alone hold (as
# in `FramePool.release`), measured rather than assumed: a view of an array, a log's
# channel say, holds one more (its ``base``).
_PROBE = (np.empty(0),)
_ALONE = _references([_PROBE[0]], 0)
del _PROBE


def pack(arms: list[_Arm], pool: FramePool | None = None) -> Group:
    """The arrays of one batch of arms with equal `_Arm.key` (the frame arrays from
    ``pool`` when it has some of their shape)."""
    empty = np.empty if pool is None else pool.empty
    first = arms[0]
    laws = [arm.law for arm in arms]
    n, steps, count = first.n, first.settings.steps, len(arms)
    frames = steps + 1
    models = [arm.initial.model for arm in arms]
    # As first-class function values of the protocol's signatures (what the compiled
    # single run calls): one block loop for every law, and no law in its cache key.
    law_fn, update_fn = first.law.functions()
    return Group(
        law=law_fn,
        update=update_fn,
        P3=_arm_first([m.packed for m in models]),
        P=_arm_last([m.packed for m in models]),
        base=np.array([m.base_length for m in models], dtype=np.float64),
        dt=np.array([arm.dt for arm in arms], dtype=np.float64),
        g3=_arm_first([arm.gravity for arm in arms]),
        gs=_arm_last([arm.gravity for arm in arms]),
        mu3=_arm_first([arm.friction for arm in arms]),
        mus=_arm_last([arm.friction for arm in arms]),
        integrator=first.codes[0],
        limits=first.codes[1],
        params=_arm_first([law.params for law in laws]),
        state=_arm_first([law.state for law in laws]),
        ref=_arm_first_into([law.reference for law in laws], empty),
        work=_arm_first([law.work for law in laws]),
        q0=_arm_first([arm.initial.q for arm in arms]),
        dq0=_arm_first([arm.initial.dq for arm in arms]),
        steps=steps,
        T=empty((frames, count)),
        Q=empty((frames, n, count)),
        DQ=empty((frames, n, count)),
        TAU=empty((frames, n, count)),
        TIP=empty((frames, 2, count)),
        CH=empty((frames, first.law.channel_width, count)),
        frames=np.zeros(count, dtype=np.int64),
        failed=np.zeros(count, dtype=np.int64),
        arms=None if first.law.arms is None else _arms_function(first.law),
    )


def _arms_function(law: Any) -> Any:
    """``law.arms`` as a first-class function value for the block loops (compiled, or
    loaded from the cache, once per process)."""
    from numba import types

    if "ARMS" not in _SIGNATURE:
        f64, i64 = types.float64, types.int64
        a1, a2, a3 = (types.Array(f64, d, "C") for d in (1, 2, 3))
        _SIGNATURE["ARMS"] = types.void(i64, a1, a3, a2, a2, a2, a2, a3, a2, a2, a2, i64, i64)
    return compiled._function(law.arms, _SIGNATURE["ARMS"])


_SIGNATURE: dict[str, Any] = {}


def run_group(group: Group, *, threads: int | None = None, block: int = BLOCK) -> None:
    """Run one batch: its blocks of arms in parallel on ``threads`` threads (default:
    numba's thread count), each block one compiled call that releases the GIL."""
    count = group.P.shape[2]
    ranges = [(a0, min(count, a0 + block)) for a0 in range(0, count, block)]
    inputs = (group.law, group.update, group.arms, *group[2:19])
    outputs = group[19:27]
    stateless = group.update.dispatcher is compiled.no_update  # both numba's by now

    two = _two_joint_loop(group.q0.shape[1], group.integrator, group.limits) and block <= BLOCK
    loop = _run_block2 if two else _run_block

    def run(bounds: tuple[int, int]) -> None:
        loop(*inputs, *bounds, *outputs, _block_scratch(group, *bounds), stateless)

    workers = max(1, min(len(ranges), threads or numba.get_num_threads() or os.cpu_count() or 1))
    if workers == 1:
        for bounds in ranges:
            run(bounds)
        return
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(run, ranges))


def _two_joint_loop(joints: int, integrator: int, limits: int) -> bool:
    """Whether the two-joint block loop runs such arms (else the general one)."""
    return joints == 2 and integrator == SEMI_IMPLICIT_EULER and limits <= CLAMP


def quicker_singly(arms: list[_Arm]) -> bool:
    """Whether the arms of one batch (equal `_Arm.key`) get done sooner one by one, each
    on the loop `run_scenario` picks, than batched: the kernel's rule for a single run
    (`skelarm.lazyjit.prefer_python`) on their estimated interpreted time against
    getting the batched loop's kernels (its block loop, the law's block form and
    update) compiled. So a short study in a process with a cold kernel cache — the
    first after installing or upgrading — runs in seconds, not after the minute that
    compiling those kernels takes; a long one, or one whose kernels are cached, is
    batched."""
    first = arms[0]
    law = first.law
    per_step = compiled.interpreted_step_cost(law, *first.codes)
    estimate = len(arms) * first.settings.steps * per_step
    two = _two_joint_loop(first.n, *first.codes)
    kernels = (_run_block2 if two else _run_block, law.law if law.arms is None else law.arms)
    return prefer_python(estimate, *kernels, law.update)


def arm_status(arm: _Arm, group: Group, a: int) -> str:
    """Arm ``a``'s status after `run_group`: ok, or where it diverged."""
    step = int(group.failed[a])
    return OK if step < 0 else status_diverged(step * arm.settings.dt)


def arm_log(arm: _Arm, group: Group, a: int) -> StateLog:
    """Arm ``a``'s log after `run_group` (its frames up to a divergence)."""
    kept = int(group.frames[a])
    channels: dict[str, np.ndarray] = {
        "time": group.T[:kept, a],
        "q": group.Q[:kept, :, a],
        "dq": group.DQ[:kept, :, a],
        "tau": group.TAU[:kept, :, a],
        "tip": group.TIP[:kept, :, a],
    }
    for name, start, width, scalar in arm.law.layout:
        values = group.CH[:kept, start : start + width, a]
        channels[name] = values[:, 0] if scalar else values
    return _log(arm, channels if kept else {})


def _logs(arms: list[_Arm], group: Group) -> list[tuple[str, StateLog]]:
    return [(arm_status(arm, group, a), arm_log(arm, group, a)) for a, arm in enumerate(arms)]


def _log(arm: _Arm, channels: Mapping[str, np.ndarray]) -> StateLog:
    # What a `Simulation` of the arm declares (its log's geometry, channels), as the
    # compiled single run makes it.
    log = StateLog.from_channels(channels, geometry=arm.initial.model.to_dict(), extra=arm.extra)
    infos = {**base_channels(arm.n), **arm.controller.channel_info()}
    for name, info in infos.items():
        log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
    return log


def batch_groups(scenarios: Mapping[int, Scenario]) -> list[tuple[list[int], list[_Arm]]]:
    """The scenarios (by run number) whose controllers offer a compiled law, grouped."""
    groups: dict[tuple[Any, ...], tuple[list[int], list[_Arm]]] = {}
    for run, scenario in scenarios.items():
        try:
            if not offers_law_of(scenario):
                continue
            arm = _Arm(scenario)
        except Exception:  # whatever stops a run here is the single path's to report
            continue
        if arm.law is None:
            continue
        runs, arms = groups.setdefault(arm.key(), ([], []))
        runs.append(run)
        arms.append(arm)
    return list(groups.values())


def run_batched(scenarios: Mapping[int, Scenario]) -> dict[int, tuple[str, StateLog | None]]:
    """Run every scenario of ``scenarios`` (by run number) that the batched loop can;
    returns {run: (status, log)} for those (the others are left to the single path)."""
    outcomes: dict[int, tuple[str, StateLog | None]] = {}
    for runs, arms in batch_groups(scenarios):
        group = pack(arms)
        run_group(group)
        for run, outcome in zip(runs, _logs(arms, group), strict=True):
            outcomes[run] = outcome
    return outcomes
