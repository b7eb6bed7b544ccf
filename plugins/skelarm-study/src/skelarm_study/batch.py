"""The batched loop: many runs of the joint trackers as one compiled loop over all arms.

Runs whose controller is one of skelarm-ctrl-classic's joint trackers (``joint_pd``,
``inverse_dynamics_pd``, ``computed_torque``, exactly those classes) following a
`SampledJointReference` are grouped by (law, joint count, step count); each group
runs in `_run_trackers`: the arms are cut into blocks run in parallel over the cores,
and inside a block every quantity is an (n, B) array with the arms innermost, advanced
by the structure-of-arrays kernels of `skelarm.batched`. Arms may differ in anything
else — model, initial state, gains, reference, dt, gravity, friction, limits.

Each step does what `skelarm.simulate.Simulation.step` does for one arm, in the same
order and with the same floating-point operations: sample the reference at t = k·dt
(exactly the sample on a sample time, else the same interpolation), the law, the
non-finite-torque check, the frame, the semi-implicit Euler step with hard stops, the
non-finite-state check; a final frame at t_end. So every run's log is bit for bit the
log `run_scenario` gives for that run alone (the study tests check this per law).

The laws here are the classic trackers' (`skelarm_ctrl_classic.controllers`):
    joint_pd             τ = Kp e + Kd ė
    inverse_dynamics_pd  τ = ID(q_r, q̇_r, q̈_r) + Kp e + Kd ė
    computed_torque      τ = ID(q, q̇, q̈_r + Kd ė + Kp e)
written over arm batches until the controllers offer their laws as compiled functions
(the compiled-law protocol of issue 12); then this loop calls those instead.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numba
import numpy as np

from skelarm.batched import link_angles_soa, rnea_soa, step_soa, tip_soa, workspace
from skelarm.control import Controller, SampledJointReference
from skelarm.recording import StateLog
from skelarm.scenario import RunSettings, Scenario, resolve_run, run_metadata
from skelarm.simulate import Simulation
from skelarm_study.rows import OK, status_diverged

__all__ = ["BLOCK", "LAWS", "Group", "batch_groups", "law_of", "pack", "run_batched", "run_group"]

BLOCK = 128
"""Arms per block: a block's (n, B) arrays stay in the L1/L2 cache; blocks run in parallel."""

JOINT_PD, INVERSE_DYNAMICS_PD, COMPUTED_TORQUE = 0, 1, 2


def _known_laws() -> dict[type, int]:
    try:
        from skelarm_ctrl_classic.controllers import (
            ComputedTorque,
            InverseDynamicsFeedforwardPD,
            JointPD,
        )
    except ImportError:  # without skelarm-ctrl-classic every run goes the single way
        return {}
    return {
        JointPD: JOINT_PD,
        InverseDynamicsFeedforwardPD: INVERSE_DYNAMICS_PD,
        ComputedTorque: COMPUTED_TORQUE,
    }


LAWS = _known_laws()
"""Controller class → law number, for the classes whose runs the loop batches."""


def law_of(controller: Controller) -> int | None:
    """The batched law of ``controller``, or None when its runs go the single way."""
    law = LAWS.get(type(controller))
    if law is None or type(getattr(controller, "reference", None)) is not SampledJointReference:
        return None
    return law


# --------------------------------------------------------------------------------------
# The compiled loop
# --------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _sample(times, values, rate, accel, count, t, pointer, out_value, out_rate, out_accel, a):
    """Arm ``a``'s reference at ``t`` into column ``a`` (as `SampledJointReference.sample`);
    the reference arrays are (K, …, B): sample k of every arm side by side."""
    n = out_value.shape[0]
    last = count - 1
    if t <= times[0, a]:
        for i in range(n):
            out_value[i, a] = values[0, i, a]
            out_rate[i, a] = rate[0, i, a]
            out_accel[i, a] = accel[0, i, a]
        return
    if t > times[last, a]:
        for i in range(n):
            out_value[i, a] = values[last, i, a]
            out_rate[i, a] = 0.0
            out_accel[i, a] = 0.0
        return
    k = pointer[a]  # the first sample time >= t (t only grows, so it only moves on)
    while times[k, a] < t:
        k += 1
    pointer[a] = k
    if times[k, a] == t:
        for i in range(n):
            out_value[i, a] = values[k, i, a]
            out_rate[i, a] = rate[k, i, a]
            out_accel[i, a] = accel[k, i, a]
        return
    w = (t - times[k - 1, a]) / (times[k, a] - times[k - 1, a])
    for i in range(n):
        out_value[i, a] = (1.0 - w) * values[k - 1, i, a] + w * values[k, i, a]
        out_rate[i, a] = (1.0 - w) * rate[k - 1, i, a] + w * rate[k, i, a]
        out_accel[i, a] = (1.0 - w) * accel[k - 1, i, a] + w * accel[k, i, a]


@numba.njit(cache=True, nogil=True)
def _law(law, P, q, dq, qr, dqr, ddqr, kp, kd, cg, zero2, cmu, work, e, de, cmd, cr, sr, tau):
    n, B = q.shape
    for i in range(n):
        for a in range(B):
            e[i, a] = qr[i, a] - q[i, a]
            de[i, a] = dqr[i, a] - dq[i, a]
    if law == JOINT_PD:
        for i in range(n):
            for a in range(B):
                tau[i, a] = kp[i, a] * e[i, a] + kd[i, a] * de[i, a]
    elif law == INVERSE_DYNAMICS_PD:
        link_angles_soa(qr, cr, sr)
        rnea_soa(P, cr, sr, dqr, ddqr, cg, zero2, cmu, work, tau)
        for i in range(n):
            for a in range(B):
                tau[i, a] = tau[i, a] + kp[i, a] * e[i, a] + kd[i, a] * de[i, a]
    else:  # computed torque, at the state's own link angles (work.cos, work.sin)
        for i in range(n):
            for a in range(B):
                cmd[i, a] = ddqr[i, a] + kd[i, a] * de[i, a] + kp[i, a] * e[i, a]
        rnea_soa(P, work.cos, work.sin, dq, cmd, cg, zero2, cmu, work, tau)


@numba.njit(cache=True, nogil=True)
def _record(k, a0, t, q, dq, tau, tip, qr, e, T, Q, DQ, TAU, TIP, QREF, ERR):
    # Frame k of every arm of the block, side by side (a stopped arm's are never read).
    n, B = q.shape
    for a in range(B):
        T[k, a0 + a] = t[a]
    for j in range(2):
        for a in range(B):
            TIP[k, j, a0 + a] = tip[j, a]
    for i in range(n):
        for a in range(B):
            Q[k, i, a0 + a] = q[i, a]
            DQ[k, i, a0 + a] = dq[i, a]
            TAU[k, i, a0 + a] = tau[i, a]
            QREF[k, i, a0 + a] = qr[i, a]
            ERR[k, i, a0 + a] = e[i, a]


@numba.njit(cache=True, nogil=True)
def _torque_ok(tau, a):
    ok = True  # (numba: no generator expressions, so no all())
    for i in range(tau.shape[0]):
        ok = ok and math.isfinite(tau[i, a])
    return ok


@numba.njit(cache=True, nogil=True)
def _run_block(
    law,
    P,
    base,
    q0,
    dq0,
    kp,
    kd,
    cg,
    cmu,
    pg,
    pmu,
    dt,
    enforce,
    rt,
    rv,
    rr,
    ra,
    rk,
    steps,
    a0,
    T,
    Q,
    DQ,
    TAU,
    TIP,
    QREF,
    ERR,
    frames,
    failed,
):
    n, _, B = P.shape
    work = workspace(n, B)
    q, dq = q0.copy(), dq0.copy()
    q_next, dq_next = np.empty((n, B)), np.empty((n, B))
    qr, dqr, ddqr = np.empty((n, B)), np.empty((n, B)), np.empty((n, B))
    e, de, cmd, tau = np.empty((n, B)), np.empty((n, B)), np.empty((n, B)), np.empty((n, B))
    tip, t = np.empty((2, B)), np.empty(B)
    cr, sr = np.empty((n, B)), np.empty((n, B))
    zero2 = np.zeros((2, B))
    pointer = np.zeros(B, dtype=np.int64)
    alive = np.ones(B, dtype=np.bool_)
    for k in range(steps + 1):
        for a in range(B):
            t[a] = k * dt[a]
            _sample(rt, rv, rr, ra, rk[a], t[a], pointer, qr, dqr, ddqr, a)
        link_angles_soa(q, work.cos, work.sin)  # once per step: law, tip and dynamics share them
        _law(law, P, q, dq, qr, dqr, ddqr, kp, kd, cg, zero2, cmu, work, e, de, cmd, cr, sr, tau)
        for a in range(B):
            if alive[a] and not _torque_ok(tau, a):  # diverged at step k: frames 0..k-1 kept
                alive[a] = False
                frames[a0 + a] = k
                failed[a0 + a] = k
        tip_soa(P, base, work.cos, work.sin, tip)
        _record(k, a0, t, q, dq, tau, tip, qr, e, T, Q, DQ, TAU, TIP, QREF, ERR)
        if k == steps:
            break
        step_soa(
            P, q, work.cos, work.sin, dq, tau, dt, pg, zero2, pmu, enforce, work, q_next, dq_next
        )
        for a in range(B):
            if alive[a]:
                for i in range(n):
                    if not (math.isfinite(q_next[i, a]) and math.isfinite(dq_next[i, a])):
                        alive[a] = False  # diverged at step k: frames 0..k kept
                        frames[a0 + a] = k + 1
                        failed[a0 + a] = k
                        break
        q, q_next = q_next, q
        dq, dq_next = dq_next, dq
    for a in range(B):
        if alive[a]:
            frames[a0 + a] = steps + 1
            failed[a0 + a] = -1


@numba.njit(cache=True, nogil=True, parallel=True)
def _run_trackers(
    law,
    P,
    base,
    q0,
    dq0,
    kp,
    kd,
    cg,
    cmu,
    pg,
    pmu,
    dt,
    enforce,
    rt,
    rv,
    rr,
    ra,
    rk,
    steps,
    block,
    T,
    Q,
    DQ,
    TAU,
    TIP,
    QREF,
    ERR,
    frames,
    failed,
):
    A = P.shape[2]
    blocks = (A + block - 1) // block
    for b in numba.prange(blocks):
        a0 = b * block
        a1 = min(A, a0 + block)
        _run_block(
            law,
            np.ascontiguousarray(P[:, :, a0:a1]),
            base[a0:a1].copy(),
            np.ascontiguousarray(q0[:, a0:a1]),
            np.ascontiguousarray(dq0[:, a0:a1]),
            np.ascontiguousarray(kp[:, a0:a1]),
            np.ascontiguousarray(kd[:, a0:a1]),
            np.ascontiguousarray(cg[:, a0:a1]),
            np.ascontiguousarray(cmu[:, a0:a1]),
            np.ascontiguousarray(pg[:, a0:a1]),
            np.ascontiguousarray(pmu[:, a0:a1]),
            dt[a0:a1].copy(),
            enforce[a0:a1].copy(),
            np.ascontiguousarray(rt[:, a0:a1]),
            np.ascontiguousarray(rv[:, :, a0:a1]),
            np.ascontiguousarray(rr[:, :, a0:a1]),
            np.ascontiguousarray(ra[:, :, a0:a1]),
            rk[a0:a1],
            steps,
            a0,
            T,
            Q,
            DQ,
            TAU,
            TIP,
            QREF,
            ERR,
            frames,
            failed,
        )


# --------------------------------------------------------------------------------------
# From scenarios to the loop and back to logs
# --------------------------------------------------------------------------------------
class _Arm:
    """One run's pieces: its settings, controller, a template simulation (plant terms,
    channel metadata) and the log metadata `run_scenario` would embed."""

    def __init__(self, scenario: Scenario) -> None:
        self.settings: RunSettings = resolve_run(scenario)
        s = self.settings
        self.controller: Any = scenario.take_controller(
            s.dt, gravity=s.gravity, friction=s.friction
        )
        self.law = law_of(self.controller)
        self.extra = run_metadata(scenario, s)
        self.simulation = Simulation(
            scenario.skeleton,
            self.controller,
            dt=s.dt,
            gravity=s.gravity,
            enforce_limits=s.enforce_limits,
            friction=s.friction,
            extra=self.extra,
        )
        self.n = scenario.skeleton.num_joints


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    """Per-arm arrays stacked with the arm axis last, contiguous."""
    return np.ascontiguousarray(np.moveaxis(np.stack(rows), 0, -1), dtype=np.float64)


def _padded(rows: list[np.ndarray], length: int) -> np.ndarray:
    """Per-arm sample arrays (K_a, …) as one (K, …, arms) array (padded by the last sample)."""
    out = np.empty((length, *rows[0].shape[1:], len(rows)))
    for a, row in enumerate(rows):
        out[: len(row), ..., a] = row
        out[len(row) :, ..., a] = row[-1]
    return out


class Group(NamedTuple):
    """One batch: the arguments of `_run_trackers`, inputs then outputs, every array
    with the arm axis last (``Q[:, :, a]`` is run ``a``'s q channel, frames first)."""

    law: int
    P: np.ndarray
    base: np.ndarray
    q0: np.ndarray
    dq0: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    cg: np.ndarray
    cmu: np.ndarray
    pg: np.ndarray
    pmu: np.ndarray
    dt: np.ndarray
    enforce: np.ndarray
    rt: np.ndarray
    rv: np.ndarray
    rr: np.ndarray
    ra: np.ndarray
    rk: np.ndarray
    steps: int
    block: int
    T: np.ndarray
    Q: np.ndarray
    DQ: np.ndarray
    TAU: np.ndarray
    TIP: np.ndarray
    QREF: np.ndarray
    ERR: np.ndarray
    frames: np.ndarray
    failed: np.ndarray


def pack(arms: list[_Arm], steps: int) -> Group:
    """The arrays of one batch of arms sharing law, joint count and step count."""
    n = arms[0].n
    sims = [arm.simulation for arm in arms]
    refs = [arm.controller.reference for arm in arms]
    length = max(len(ref.times) for ref in refs)
    count, frames_max = len(arms), steps + 1
    return Group(
        law=int(arms[0].law),  # type: ignore[arg-type]
        P=_stack([sim.initial.model.packed for sim in sims]),
        base=np.array([sim.initial.model.base_length for sim in sims], dtype=np.float64),
        q0=_stack([sim.initial.q for sim in sims]),
        dq0=_stack([sim.initial.dq for sim in sims]),
        kp=_stack([arm.controller.kp for arm in arms]),
        kd=_stack([arm.controller.kd for arm in arms]),
        cg=_stack([arm.controller.gravity for arm in arms]),
        cmu=_stack([arm.controller.friction for arm in arms]),
        pg=_stack([sim.gravity for sim in sims]),
        pmu=_stack([sim.friction for sim in sims]),
        dt=np.array([sim.dt for sim in sims], dtype=np.float64),
        enforce=np.array([sim.enforce_limits for sim in sims], dtype=np.bool_),
        rt=_padded([np.asarray(ref.times) for ref in refs], length),
        rv=_padded([np.asarray(ref.value) for ref in refs], length),
        rr=_padded([np.asarray(ref.rate) for ref in refs], length),
        ra=_padded([np.asarray(ref.accel) for ref in refs], length),
        rk=np.array([len(ref.times) for ref in refs], dtype=np.int64),
        steps=steps,
        block=BLOCK,
        T=np.empty((frames_max, count)),
        Q=np.empty((frames_max, n, count)),
        DQ=np.empty((frames_max, n, count)),
        TAU=np.empty((frames_max, n, count)),
        TIP=np.empty((frames_max, 2, count)),
        QREF=np.empty((frames_max, n, count)),
        ERR=np.empty((frames_max, n, count)),
        frames=np.zeros(count, dtype=np.int64),
        failed=np.zeros(count, dtype=np.int64),
    )


def run_group(group: Group) -> None:
    """Run one batch (the compiled loop; fills the group's outputs)."""
    _run_trackers(*group)


def _run_group(arms: list[_Arm], steps: int) -> list[tuple[str, StateLog]]:
    group = pack(arms, steps)
    run_group(group)
    T, Q, DQ, TAU, TIP, QREF, ERR = (
        group.T,
        group.Q,
        group.DQ,
        group.TAU,
        group.TIP,
        group.QREF,
        group.ERR,
    )
    frames, failed = group.frames, group.failed
    outcomes = []
    for a, arm in enumerate(arms):
        kept = int(frames[a])
        step = int(failed[a])
        status = OK if step < 0 else status_diverged(step * arm.settings.dt)
        channels = {
            "time": T[:kept, a],
            "q": Q[:kept, :, a],
            "dq": DQ[:kept, :, a],
            "tau": TAU[:kept, :, a],
            "tip": TIP[:kept, :, a],
            "q_ref": QREF[:kept, :, a],
            "error": ERR[:kept, :, a],
        }
        outcomes.append((status, _log(arm, channels)))
    return outcomes


def _log(arm: _Arm, channels: Mapping[str, np.ndarray]) -> StateLog:
    template = arm.simulation.log
    log = StateLog.from_channels(
        channels, geometry=template.geometry, producer=template.producer, extra=arm.extra
    )
    for name in channels:
        info = template.info(name)
        log.declare(name, unit=info.unit, label=info.label, columns=info.columns)
    return log


def batch_groups(scenarios: Mapping[int, Scenario]) -> list[tuple[list[int], list[_Arm]]]:
    """The batchable scenarios (by run number) grouped by (law, joint count, step count)."""
    groups: dict[tuple[int, int, int], tuple[list[int], list[_Arm]]] = {}
    for run, scenario in scenarios.items():
        try:
            if law_of(scenario.controller) is None:
                continue
            arm = _Arm(scenario)
        except Exception:  # whatever stops a run here is the single path's to report
            continue
        if arm.law is None:
            continue
        runs, arms = groups.setdefault((arm.law, arm.n, arm.settings.steps), ([], []))
        runs.append(run)
        arms.append(arm)
    return list(groups.values())


def run_batched(scenarios: Mapping[int, Scenario]) -> dict[int, tuple[str, StateLog | None]]:
    """Run every batchable scenario of ``scenarios`` (by run number) in the batched loop;
    returns {run: (status, log)} for those (the others are left to the single path)."""
    outcomes: dict[int, tuple[str, StateLog | None]] = {}
    for runs, arms in batch_groups(scenarios):
        results = _run_group(arms, arms[0].settings.steps)
        for run, outcome in zip(runs, results, strict=True):
            outcomes[run] = outcome
    return outcomes
