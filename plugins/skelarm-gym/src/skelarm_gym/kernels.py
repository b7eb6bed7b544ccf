"""The compiled step of the environments: one arm (`env_step`) or many (`vector_step`).

Both advance the plant with the kernel's own step functions — ``plant_step`` (the step
`skelarm.compiled` runs, which for semi-implicit Euler is ``kernels.step_into``) for one
arm, and `skelarm.batched.step_soa` (bit-identical to ``step_into``) over many arms at
once — so an episode is exactly the run `run_scenario` would simulate with the same
torques. Everything else an env step needs (clipping the action, recording the frame,
the observation, the reward, the end of the episode) happens in the same compiled call,
so a step costs one dispatch from Python.

Layouts (n joints; all float64, C-contiguous):

``cfg`` — the env's constants: see the ``C_*`` offsets; ``tau_max`` (n) at `C_HEAD`,
``friction`` (n) after it.

``targets`` — (rows, 4): target x, y and its velocity vx, vy; step k reads row
min(k, rows − 1) (one row: a fixed target).

``state`` (single env) — [k, q (n), dq (n), scratch (3n + 4)].

``rec`` — (frames, 1 + 3n + 2): per frame t, q, dq, τ, tip; frame k holds the state
after k steps, with the torque applied at step k (0 until it is applied).

``obs`` — [cos q (n), sin q (n), dq (n), target − tip (2), target (2)] and, for a
moving target, its velocity (2). cos q_i and sin q_i come from the link angles'
cosines and sines (which the dynamics and the tip need anyway) by the angle-difference
identities, so a step evaluates 2n trigonometric functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from skelarm import kernels  # noqa: F401  (materializes the lazy kernels before the imports below)
from skelarm.batched import link_angles_soa, sqrt, step2, step_soa, workspace
from skelarm.integrators import CLAMP, CONSTRAINT, SEMI_IMPLICIT_EULER, plant_step
from skelarm.kernels import step_into

__all__ = [
    "CODE_BAD_ACTION",
    "CODE_DIVERGED",
    "CODE_RUNNING",
    "CODE_TERMINATED",
    "CODE_TRUNCATED",
    "C_HEAD",
    "STRIDE",
    "claim_block",
    "env_observe",
    "env_step",
    "env_step_any",
    "observation_size",
    "step_function",
    "vector_observe",
    "vector_step",
    "vector_step2",
    "vector_step_any",
]

# Offsets into ``cfg``.
C_DT = 0
C_GX = 1
C_GY = 2
C_BASE = 3
C_W_DIST = 4
C_W_EFFORT = 5
C_BONUS = 6
C_TOL = 7  # < 0: no success criterion
C_INTEGRATOR = 8
C_LIMITS = 9
C_STEPS = 10
C_MOVING = 11
C_HEAD = 12

# What a step returns about the episode.
CODE_RUNNING = 0
CODE_TERMINATED = 1  # success: the tip within the tolerance
CODE_TRUNCATED = 2  # the task's duration is over
CODE_DIVERGED = 3  # the state became non-finite (not integrated further)
CODE_BAD_ACTION = 4  # a non-finite action (nothing was applied)
RESTARTED = -1  # (within `vector_step2` only) a sub-env put at its new start, not stepped

_jit = numba.njit(cache=True, nogil=True)

STRIDE = 256
"""Columns per block of `vector_step2`'s arrays, a compile-time constant: with the rows
of a block a constant distance apart, the compiler proves its loops free of aliasing
and vectorises them (with a run-time stride it gives up)."""


@intrinsic
def _fetch_add_intrinsic(typingctx, counters, index):
    """``counters[index] += 1`` as one atomic operation (int64 array); the value before."""
    ok = isinstance(counters, types.Array) and counters.dtype == types.int64
    if not (ok and counters.ndim == 1 and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        array = context.make_array(signature.args[0])(context, builder, args[0])
        position = builder.gep(array.data, [args[1]])
        one = ir.Constant(ir.IntType(64), 1)
        return builder.atomic_rmw("add", position, one, "seq_cst")

    return types.int64(counters, index), codegen


_fetch_add = cast("Callable[[np.ndarray, int], int]", _fetch_add_intrinsic)


@_jit
def claim_block(counters, blocks, from_end):
    """The next block of a step for the calling thread, −1 when all are taken: threads
    share a step's blocks out through ``counters`` (int64 [taken, front, back], zeros
    before the step), some taking them from the front, the others (``from_end``) from
    the back. Every claim first counts itself in ``taken``, so the two ends never
    meet; and each thread keeps finding its own end's blocks in its caches, step
    after step, while a thread that starts late simply takes fewer."""
    if _fetch_add(counters, 0) >= blocks:
        return -1
    if from_end:
        return blocks - 1 - _fetch_add(counters, 2)
    return _fetch_add(counters, 1)


def observation_size(n: int, moving: bool) -> int:
    """Length of the observation vector of an n-joint arm."""
    return 3 * n + 4 + (2 if moving else 0)


# --------------------------------------------------------------------------------------
# One arm
# --------------------------------------------------------------------------------------
@_jit
def env_observe(P, cfg, targets, state, rec, obs):
    """Write the observation and frame k (t, q, dq, τ = 0, tip) of the current state;
    return the tip-to-target distance."""
    n = P.shape[0]
    k = int(state[0])
    moving = cfg[C_MOVING] != 0.0
    # The tip with the arithmetic of skelarm.kinematics' tip kernel (same bits).
    theta = 0.0
    x = cfg[C_BASE]
    y = 0.0
    c_prev = 1.0
    s_prev = 0.0
    for i in range(n):
        q = state[1 + i]
        theta += q
        c = math.cos(theta)
        s = math.sin(theta)
        x += P[i, 0] * c
        y += P[i, 0] * s
        obs[i] = c * c_prev + s * s_prev  # cos(θ_i − θ_{i−1}) = cos q_i
        obs[n + i] = s * c_prev - c * s_prev
        obs[2 * n + i] = state[1 + n + i]
        c_prev = c
        s_prev = s
    row = min(k, targets.shape[0] - 1)
    tx = targets[row, 0]
    ty = targets[row, 1]
    ex = tx - x
    ey = ty - y
    m = 3 * n
    obs[m] = ex
    obs[m + 1] = ey
    obs[m + 2] = tx
    obs[m + 3] = ty
    if moving:
        obs[m + 4] = targets[row, 2]
        obs[m + 5] = targets[row, 3]
    if k < rec.shape[0]:
        rec[k, 0] = k * cfg[C_DT]
        for i in range(n):
            rec[k, 1 + i] = state[1 + i]
            rec[k, 1 + n + i] = state[1 + n + i]
            rec[k, 1 + 2 * n + i] = 0.0
        rec[k, 1 + 3 * n] = x
        rec[k, 2 + 3 * n] = y
    return math.sqrt(ex * ex + ey * ey)


@_jit
def _clip_action(cfg, action, tau):
    """τ = the action clipped to ±tau_max; the effort Σ (τ_i / tau_max_i)²; −1 if non-finite."""
    effort = 0.0
    for i in range(tau.shape[0]):
        a = action[i]
        if not math.isfinite(a):
            return -1.0
        limit = cfg[C_HEAD + i]
        a = min(max(a, -limit), limit)
        tau[i] = a
        u = a / limit
        effort += u * u
    return effort


@_jit
def _outcome(cfg, k, distance, effort):
    """(reward, code) after step k − 1 → k ended at ``distance`` from the target."""
    reward = -cfg[C_W_DIST] * distance - cfg[C_W_EFFORT] * effort
    tolerance = cfg[C_TOL]
    if tolerance >= 0.0 and distance <= tolerance:
        return reward + cfg[C_BONUS], CODE_TERMINATED
    if k >= cfg[C_STEPS]:
        return reward, CODE_TRUNCATED
    return reward, CODE_RUNNING


@_jit
def _finish_step(P, cfg, targets, state, rec, obs, k, effort, q_next, dq_next):
    """After the plant step: check, commit, observe; (reward, code)."""
    n = P.shape[0]
    for i in range(n):
        if not (math.isfinite(q_next[i]) and math.isfinite(dq_next[i])):
            return 0.0, CODE_DIVERGED
    for i in range(n):
        state[1 + i] = q_next[i]
        state[1 + n + i] = dq_next[i]
    state[0] = k + 1
    distance = env_observe(P, cfg, targets, state, rec, obs)
    return _outcome(cfg, k + 1, distance, effort)


@_jit
def _begin_step(cfg, state, action, rec, n):
    """Clip the action into τ (in ``state``) and record it; the effort, −1 if non-finite."""
    k = int(state[0])
    effort = _clip_action(cfg, action, state[1 + 2 * n : 1 + 3 * n])
    if effort >= 0.0 and k < rec.shape[0]:
        for i in range(n):
            rec[k, 1 + 2 * n + i] = state[1 + 2 * n + i]
    return k, effort


@_jit
def env_step(P, cfg, targets, state, action, rec, obs):
    """One env step with the default plant (semi-implicit Euler, clamped or no stops:
    ``kernels.step_into``): clip, record τ, integrate, observe; returns (reward, code)."""
    n = P.shape[0]
    k, effort = _begin_step(cfg, state, action, rec, n)
    if effort < 0.0:
        return 0.0, CODE_BAD_ACTION
    q_next = state[1 + 3 * n : 1 + 4 * n]
    dq_next = state[1 + 4 * n : 1 + 5 * n]
    step_into(
        P,
        state[1 : 1 + n],
        state[1 + n : 1 + 2 * n],
        state[1 + 2 * n : 1 + 3 * n],
        cfg[C_DT],
        cfg[C_GX : C_GY + 1],
        state[1 + 5 * n : 3 + 5 * n],
        cfg[C_HEAD + n : C_HEAD + 2 * n],
        int(cfg[C_LIMITS]) == CLAMP,
        q_next,
        dq_next,
    )
    return _finish_step(P, cfg, targets, state, rec, obs, k, effort, q_next, dq_next)


@_jit
def env_step_any(P, cfg, targets, state, action, rec, obs):
    """`env_step` with any ``[simulator]`` integrator and limit model (``plant_step``)."""
    n = P.shape[0]
    k, effort = _begin_step(cfg, state, action, rec, n)
    if effort < 0.0:
        return 0.0, CODE_BAD_ACTION
    q_next = state[1 + 3 * n : 1 + 4 * n]
    dq_next = state[1 + 4 * n : 1 + 5 * n]
    plant_step(
        P,
        state[1 : 1 + n],
        state[1 + n : 1 + 2 * n],
        state[1 + 2 * n : 1 + 3 * n],
        cfg[C_DT],
        cfg[C_GX : C_GY + 1],
        state[1 + 5 * n : 3 + 5 * n],
        cfg[C_HEAD + n : C_HEAD + 2 * n],
        int(cfg[C_INTEGRATOR]),
        int(cfg[C_LIMITS]),
        q_next,
        dq_next,
    )
    return _finish_step(P, cfg, targets, state, rec, obs, k, effort, q_next, dq_next)


def step_function(cfg: np.ndarray, vector: bool = False) -> Any:
    """The compiled step for the env's plant: the default-plant one when it suffices
    (it compiles in a fraction of the time of the general one)."""
    simple = int(cfg[C_INTEGRATOR]) == SEMI_IMPLICIT_EULER and int(cfg[C_LIMITS]) != CONSTRAINT
    if vector:
        return vector_step if simple else vector_step_any
    return env_step if simple else env_step_any


# --------------------------------------------------------------------------------------
# Many arms: block-major structure of arrays, arms innermost within a block
# --------------------------------------------------------------------------------------
@_jit
def _observe_block(P, cfg, path, goal, K, Q, DQ, C, S, obs, a0, count, out_dist):
    """Observations of arms a0 … a0 + count − 1 (this block's columns 0 … count − 1)
    from the link angles' cosines C and sines S; distances into ``out_dist``."""
    n = Q.shape[0]
    moving = cfg[C_MOVING] != 0.0
    m = 3 * n
    for j in range(count):
        a = a0 + j
        x = cfg[C_BASE]
        y = 0.0
        c_prev = 1.0
        s_prev = 0.0
        for i in range(n):
            c = C[i, j]
            s = S[i, j]
            x += P[i, 0, j] * c
            y += P[i, 0, j] * s
            obs[a, i] = c * c_prev + s * s_prev
            obs[a, n + i] = s * c_prev - c * s_prev
            obs[a, 2 * n + i] = DQ[i, j]
            c_prev = c
            s_prev = s
        if moving:
            row = min(int(K[j]), path.shape[0] - 1)
            tx = path[row, 0]
            ty = path[row, 1]
            obs[a, m + 4] = path[row, 2]
            obs[a, m + 5] = path[row, 3]
        else:
            tx = goal[0, j]
            ty = goal[1, j]
        ex = tx - x
        ey = ty - y
        obs[a, m] = ex
        obs[a, m + 1] = ey
        obs[a, m + 2] = tx
        obs[a, m + 3] = ty
        out_dist[j] = math.sqrt(ex * ex + ey * ey)


@_jit
def vector_observe(P, cfg, path, goal, K, Q, DQ, C, S, counts, per_block, obs):
    """Observations of every arm (after a reset): link angles, then `_observe_block`."""
    blocks = Q.shape[0]
    dist = np.empty(Q.shape[2])
    for b in range(blocks):
        link_angles_soa(Q[b], C[b], S[b])
        _observe_block(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], obs, b * per_block,
            counts[b], dist,
        )  # fmt: skip


@_jit
def _block_actions(cfg, actions, a0, count, codes, tau, effort):
    """τ of the block's arms (clipped actions) and their efforts (−1: non-finite)."""
    n = tau.shape[0]
    for j in range(count):
        a = a0 + j
        codes[a] = CODE_RUNNING
        e = 0.0
        for i in range(n):
            u = actions[a, i]
            if not math.isfinite(u):
                e = -1.0
                u = 0.0
            limit = cfg[C_HEAD + i]
            u = min(max(u, -limit), limit)
            tau[i, j] = u
            if e >= 0.0:
                e += (u / limit) * (u / limit)
        effort[j] = e


@_jit
def _block_plant_any(P, Q, DQ, tau, dt, g, friction, integrator, limits, count, q_out, dq_out):
    """Every arm of a block through ``plant_step`` (any integrator and limit model)."""
    n = Q.shape[0]
    qa = np.empty(n)
    dqa = np.empty(n)
    ta = np.empty(n)
    qn = np.empty(n)
    dqn = np.empty(n)
    Pa = np.empty((n, 7))
    ga = np.empty(2)
    fa = np.zeros(2)
    mu = np.empty(n)
    for j in range(count):
        for i in range(n):
            qa[i] = Q[i, j]
            dqa[i] = DQ[i, j]
            ta[i] = tau[i, j]
            mu[i] = friction[i, j]
            for c in range(7):
                Pa[i, c] = P[i, c, j]
        ga[0] = g[0, j]
        ga[1] = g[1, j]
        plant_step(Pa, qa, dqa, ta, dt[j], ga, fa, mu, integrator, limits, qn, dqn)
        for i in range(n):
            q_out[i, j] = qn[i]
            dq_out[i, j] = dqn[i]


@_jit
def _block_finish(
    P, cfg, path, goal, K, Q, DQ, C, S, a0, count, restart, effort, q_out, dq_out,
    obs, rewards, codes,
):  # fmt: skip
    """Commit the block's new states (arms not restarting), observe, reward."""
    n = Q.shape[0]
    for j in range(count):
        a = a0 + j
        if restart[a]:
            continue
        if effort[j] < 0.0:
            codes[a] = CODE_BAD_ACTION
            continue
        finite = True
        for i in range(n):
            finite = finite and math.isfinite(q_out[i, j]) and math.isfinite(dq_out[i, j])
        if not finite:
            codes[a] = CODE_DIVERGED
            continue
        for i in range(n):
            Q[i, j] = q_out[i, j]
            DQ[i, j] = dq_out[i, j]
        K[j] += 1.0
    dist = np.empty(count)
    link_angles_soa(Q, C, S)
    _observe_block(P, cfg, path, goal, K, Q, DQ, C, S, obs, a0, count, dist)
    for j in range(count):
        a = a0 + j
        if restart[a]:
            rewards[a] = 0.0
            codes[a] = CODE_RUNNING
        elif codes[a] < CODE_DIVERGED:
            rewards[a], codes[a] = _outcome(cfg, K[j], dist[j], effort[j])
        else:
            rewards[a] = 0.0


@_jit
def _block_ends(codes, a0, count, ends):
    """Rows terminated, truncated and either of ``ends`` for the block's arms (what
    the vector env returns, and which sub-envs restart next step); the highest code."""
    worst = CODE_RUNNING
    for j in range(count):
        code = codes[a0 + j]
        terminated = code == CODE_TERMINATED
        truncated = code == CODE_TRUNCATED
        ends[0, a0 + j] = terminated
        ends[1, a0 + j] = truncated
        ends[2, a0 + j] = terminated or truncated
        worst = max(worst, code)
    return worst


@_jit
def vector_step(
    P, cfg, path, goal, K, Q, DQ, C, S, dt, g, f_tip, friction, enforce, counts, per_block,
    actions, restart, obs, rewards, codes, ends, flags, counters, from_end,
):  # fmt: skip
    """One step of the arms of the blocks this call claims (`claim_block` on
    ``counters``, from the back with ``from_end``) with the default plant
    (`skelarm.batched.step_soa`). Releases the GIL: threads calling it at once with the
    same arrays share the step's blocks out between them, and the results do not
    depend on who steps what.

    Shapes: P (blocks, n, 7, W); K, dt, enforce (blocks, W); Q, DQ, C, S, friction
    (blocks, n, W); g, f_tip, goal (blocks, 2, W); counts (blocks,) arms in use per
    block; sub-env a0 + j is column j of block b, a0 = b · ``per_block``; actions, obs
    (B, ·); rewards (B,); codes (B,) int8; ends (3, B) bool: terminated, truncated,
    either (`_block_ends`); flags (blocks,) int8: each block's highest code. C, S hold
    the link angles' cosines and sines of Q on entry and on return. An arm with ``restart`` set
    was just put at a new start by the caller (Q, DQ, K, goal): it is not stepped, only
    observed (reward 0, code running) — the vector API's next-step autoreset.
    """
    n, width = Q.shape[1], Q.shape[2]
    work = workspace(n, width)  # once per call: every block overwrites what it reads
    tau = np.zeros((n, width))
    effort = np.zeros(width)
    q_out = np.empty((n, width))
    dq_out = np.empty((n, width))
    blocks = counts.shape[0]
    while True:
        b = claim_block(counters, blocks, from_end)
        if b < 0:
            break
        _block_actions(cfg, actions, b * per_block, counts[b], codes, tau, effort)
        step_soa(
            P[b], Q[b], C[b], S[b], DQ[b], tau, dt[b], g[b], f_tip[b], friction[b],
            enforce[b], work, q_out, dq_out,
        )  # fmt: skip
        _block_finish(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], b * per_block, counts[b],
            restart, effort, q_out, dq_out, obs, rewards, codes,
        )  # fmt: skip
        flags[b] = _block_ends(codes, b * per_block, counts[b], ends)


@_jit
def vector_step_any(
    P, cfg, path, goal, K, Q, DQ, C, S, dt, g, f_tip, friction, enforce, counts, per_block,
    actions, restart, obs, rewards, codes, ends, flags, counters, from_end,
):  # fmt: skip
    """`vector_step` with any integrator and limit model (``plant_step`` per arm)."""
    n, width = Q.shape[1], Q.shape[2]
    integrator = int(cfg[C_INTEGRATOR])
    limits = int(cfg[C_LIMITS])
    tau = np.zeros((n, width))
    effort = np.zeros(width)
    q_out = np.empty((n, width))
    dq_out = np.empty((n, width))
    blocks = counts.shape[0]
    while True:
        b = claim_block(counters, blocks, from_end)
        if b < 0:
            break
        _block_actions(cfg, actions, b * per_block, counts[b], codes, tau, effort)
        _block_plant_any(
            P[b], Q[b], DQ[b], tau, dt[b], g[b], friction[b], integrator, limits, counts[b],
            q_out, dq_out,
        )  # fmt: skip
        _block_finish(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], b * per_block, counts[b],
            restart, effort, q_out, dq_out, obs, rewards, codes,
        )  # fmt: skip
        flags[b] = _block_ends(codes, b * per_block, counts[b], ends)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_plant2(arm, cfg, enforce, q, dq, c, s, act, count, tau, effort, nxt):
    """`vector_step2`'s first passes over a block: the actions into torques ``tau`` (as
    _clip_action; effort −1: non-finite), then the plant step of every arm into ``nxt``
    (q0, q1, dq0, dq1 rows). Only arithmetic over few arrays: both loops vectorise (in a
    function of their own: next to the per-arm pass they did not)."""
    W = STRIDE
    dt = cfg[C_DT]
    gx = cfg[C_GX]
    gy = cfg[C_GY]
    limit0 = cfg[C_HEAD]
    limit1 = cfg[C_HEAD + 1]
    mu0 = cfg[C_HEAD + 2]
    mu1 = cfg[C_HEAD + 3]
    # 1. Torques: the actions clipped (as _clip_action; effort −1: non-finite).
    for j in range(count):
        u0 = act[j, 0]
        u1 = act[j, 1]
        finite = math.isfinite(u0) and math.isfinite(u1)
        u0 = min(max(u0 if finite else 0.0, -limit0), limit0)
        u1 = min(max(u1 if finite else 0.0, -limit1), limit1)
        tau[j] = u0
        tau[W + j] = u1
        e = 0.0 + (u0 / limit0) * (u0 / limit0)
        e += (u1 / limit1) * (u1 / limit1)
        effort[j] = e if finite else -1.0
    # 2. The plant step of every arm (vectorised: only arithmetic, few arrays).
    for j in range(count):
        q0, q1, v0, v1 = step2(
            arm, q[j], q[W + j], dq[j], dq[W + j], tau[j], tau[W + j],
            c[j], s[j], c[W + j], s[W + j], dt, gx, gy, 0.0, 0.0, mu0, mu1, enforce,
        )  # fmt: skip
        nxt[j] = q0
        nxt[W + j] = q1
        nxt[2 * W + j] = v0
        nxt[3 * W + j] = v1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_observe2(
    cfg, l0, l1, target, k, dq, c, s, effort, state, count, rows, obs, rewards, codes
):  # fmt: skip
    """`vector_step2`'s last pass over a block: observation, reward and code of every arm
    (rows 0 … count − 1 of obs, rewards, codes) from its link angles' cosines ``c`` and
    sines ``s``, its target (rows x, y and, when moving, vx, vy of ``target``) and its
    ``state`` (a code, or RESTARTED), with the arithmetic of `env_observe` and
    `_outcome` (the single env's). The observations are computed into ``rows`` (one row
    per entry, STRIDE wide: the loop vectorises), then copied into obs's rows."""
    W = STRIDE
    base = cfg[C_BASE]
    moving = cfg[C_MOVING] != 0.0
    w_dist = cfg[C_W_DIST]
    w_effort = cfg[C_W_EFFORT]
    bonus = cfg[C_BONUS]
    tolerance = cfg[C_TOL]
    steps = cfg[C_STEPS]
    for j in range(count):
        c0 = c[j]
        s0 = s[j]
        c1 = c[W + j]
        s1 = s[W + j]
        x = base + l0 * c0
        y = 0.0 + l0 * s0
        x += l1 * c1
        y += l1 * s1
        rows[j] = c0 * 1.0 + s0 * 0.0  # cos(θ_i − θ_{i−1}), θ_0 = 0: as env_observe
        rows[2 * W + j] = s0 * 1.0 - c0 * 0.0
        rows[1 * W + j] = c1 * c0 + s1 * s0
        rows[3 * W + j] = s1 * c0 - c1 * s0
        rows[4 * W + j] = dq[j]
        rows[5 * W + j] = dq[W + j]
        tx = target[j]
        ty = target[W + j]
        if moving:
            rows[10 * W + j] = target[2 * W + j]
            rows[11 * W + j] = target[3 * W + j]
        ex = tx - x
        ey = ty - y
        rows[6 * W + j] = ex
        rows[7 * W + j] = ey
        rows[8 * W + j] = tx
        rows[9 * W + j] = ty
        distance = sqrt(ex * ex + ey * ey)
        # _outcome, for the arms that stepped.
        reward = -w_dist * distance - w_effort * effort[j]
        code = CODE_RUNNING
        if tolerance >= 0.0 and distance <= tolerance:
            reward = reward + bonus
            code = CODE_TERMINATED
        elif k[j] >= steps:
            code = CODE_TRUNCATED
        status = state[j]
        rewards[j] = reward if status == CODE_RUNNING else 0.0
        codes[j] = (
            code if status == CODE_RUNNING else (CODE_RUNNING if status == RESTARTED else status)
        )
    for j in range(count):  # written out: a loop over the entries would be vectorised instead
        obs[j, 0] = rows[j]
        obs[j, 1] = rows[W + j]
        obs[j, 2] = rows[2 * W + j]
        obs[j, 3] = rows[3 * W + j]
        obs[j, 4] = rows[4 * W + j]
        obs[j, 5] = rows[5 * W + j]
        obs[j, 6] = rows[6 * W + j]
        obs[j, 7] = rows[7 * W + j]
        obs[j, 8] = rows[8 * W + j]
        obs[j, 9] = rows[9 * W + j]
        if moving:
            obs[j, 10] = rows[10 * W + j]
            obs[j, 11] = rows[11 * W + j]


@_jit
def vector_step2(
    P, cfg, path, goal, K, Q, DQ, C, S, counts, per_block, actions, restart, obs, rewards,
    codes, ends, flags, counters, from_end,
):  # fmt: skip
    """`vector_step` for two-joint arms that share one model and plant (the vector env's
    case: P (2, 7) is ``problem.P``; dt, gravity, friction and the stops come from
    ``cfg``; no tip force), with the block arrays STRIDE columns wide.

    Per block, three passes over its arms: the actions into torques; the step
    (`skelarm.batched.step2`, the single-arm step's arithmetic), which vectorises; then,
    arm by arm, the commit, the new link angles' cosines and sines (the four libm calls
    of the step: kept in C, S for the next step), the observation and the reward, with
    the single env's arithmetic (`env_observe`, `_outcome`), so sub-env i equals a
    `SkelarmEnv` bit for bit."""
    W = STRIDE
    arm = (
        P[0, 0], P[0, 1], P[0, 2], P[0, 3], P[0, 4], P[0, 5], P[0, 6],
        P[1, 0], P[1, 1], P[1, 2], P[1, 3], P[1, 4], P[1, 5], P[1, 6],
    )  # fmt: skip
    enforce = int(cfg[C_LIMITS]) == CLAMP
    l0 = P[0, 0]
    l1 = P[1, 0]
    tau = np.empty(2 * W)
    effort = np.empty(W)
    nxt = np.empty(4 * W)
    state = np.empty(W, dtype=np.int8)
    moving = cfg[C_MOVING] != 0.0
    moving_target = np.empty(4 * W)
    rows = np.empty(obs.shape[1] * W)
    last = path.shape[0] - 1
    blocks = counts.shape[0]
    while True:
        b = claim_block(counters, blocks, from_end)
        if b < 0:
            break
        count = counts[b]
        a0 = b * per_block
        # The block's rows as flat views: row r at r·W, a constant distance apart, and
        # every index a loop index plus a constant (so provably in bounds, no wraparound).
        q = Q[b].reshape(-1)
        dq = DQ[b].reshape(-1)
        c = C[b].reshape(-1)
        s = S[b].reshape(-1)
        act = actions[a0 : a0 + count]
        # 1–2. Torques and plant steps of the block's arms (vectorised).
        _block_plant2(arm, cfg, enforce, q, dq, c, s, act, count, tau, effort, nxt)
        # 3. Per arm: the new state committed (or not), its link angles (scalar: libm).
        kb = K[b]
        for j in range(count):
            status = CODE_RUNNING
            if restart[a0 + j]:
                status = RESTARTED  # placed at its new start by the caller: not stepped
            elif effort[j] < 0.0:
                status = CODE_BAD_ACTION
            elif not (
                math.isfinite(nxt[j]) and math.isfinite(nxt[W + j])
                and math.isfinite(nxt[2 * W + j]) and math.isfinite(nxt[3 * W + j])
            ):  # fmt: skip
                status = CODE_DIVERGED
            else:
                q[j] = nxt[j]
                q[W + j] = nxt[W + j]
                dq[j] = nxt[2 * W + j]
                dq[W + j] = nxt[3 * W + j]
                kb[j] += 1.0
            state[j] = status
            theta = 0.0 + q[j]
            c[j] = math.cos(theta)
            s[j] = math.sin(theta)
            theta += q[W + j]
            c[W + j] = math.cos(theta)
            s[W + j] = math.sin(theta)
        # 4. Observations and rewards (vectorised), at the targets of step k.
        target = goal[b].reshape(-1)
        if moving:
            target = moving_target
            for j in range(count):
                row = min(int(kb[j]), last)
                for r in range(4):
                    target[r * W + j] = path[row, r]
        _block_observe2(
            cfg, l0, l1, target, kb, dq, c, s, effort, state, count, rows,
            obs[a0 : a0 + count], rewards[a0 : a0 + count], codes[a0 : a0 + count],
        )  # fmt: skip
        flags[b] = _block_ends(codes, a0, count, ends)
