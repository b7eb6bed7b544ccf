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
from typing import Any

import numba
import numpy as np

from skelarm import kernels  # noqa: F401  (materializes the lazy kernels before the imports below)
from skelarm.batched import link_angles_soa, step_soa, workspace
from skelarm.integrators import CLAMP, CONSTRAINT, SEMI_IMPLICIT_EULER, plant_step
from skelarm.kernels import step_into

__all__ = [
    "CODE_BAD_ACTION",
    "CODE_DIVERGED",
    "CODE_RUNNING",
    "CODE_TERMINATED",
    "CODE_TRUNCATED",
    "C_HEAD",
    "env_observe",
    "env_step",
    "env_step_any",
    "observation_size",
    "step_function",
    "vector_observe",
    "vector_step",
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

_jit = numba.njit(cache=True, nogil=True)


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
def vector_observe(P, cfg, path, goal, K, Q, DQ, C, S, counts, obs):
    """Observations of every arm (after a reset): link angles, then `_observe_block`."""
    blocks = Q.shape[0]
    width = Q.shape[2]
    dist = np.empty(width)
    for b in range(blocks):
        link_angles_soa(Q[b], C[b], S[b])
        _observe_block(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], obs, b * width, counts[b], dist
        )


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
def vector_step(
    P, cfg, path, goal, K, Q, DQ, C, S, dt, g, f_tip, friction, enforce, counts,
    actions, restart, obs, rewards, codes, b0, b1,
):  # fmt: skip
    """One step of the arms of blocks b0 … b1 − 1 with the default plant
    (`skelarm.batched.step_soa`). Releases the GIL: threads may step disjoint block
    ranges at once.

    Shapes: P (blocks, n, 7, W); K, dt, enforce (blocks, W); Q, DQ, C, S, friction
    (blocks, n, W); g, f_tip, goal (blocks, 2, W); counts (blocks,) arms in use per
    block; actions, obs (B, ·); rewards (B,); codes (B,) int8. C, S hold the link
    angles' cosines and sines of Q on entry and on return. An arm with ``restart`` set
    was just put at a new start by the caller (Q, DQ, K, goal): it is not stepped, only
    observed (reward 0, code running) — the vector API's next-step autoreset.
    """
    n, width = Q.shape[1], Q.shape[2]
    work = workspace(n, width)  # once per call: every block overwrites what it reads
    tau = np.zeros((n, width))
    effort = np.zeros(width)
    q_out = np.empty((n, width))
    dq_out = np.empty((n, width))
    for b in range(b0, b1):
        _block_actions(cfg, actions, b * width, counts[b], codes, tau, effort)
        step_soa(
            P[b], Q[b], C[b], S[b], DQ[b], tau, dt[b], g[b], f_tip[b], friction[b],
            enforce[b], work, q_out, dq_out,
        )  # fmt: skip
        _block_finish(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], b * width, counts[b],
            restart, effort, q_out, dq_out, obs, rewards, codes,
        )  # fmt: skip


@_jit
def vector_step_any(
    P, cfg, path, goal, K, Q, DQ, C, S, dt, g, f_tip, friction, enforce, counts,
    actions, restart, obs, rewards, codes, b0, b1,
):  # fmt: skip
    """`vector_step` with any integrator and limit model (``plant_step`` per arm)."""
    n, width = Q.shape[1], Q.shape[2]
    integrator = int(cfg[C_INTEGRATOR])
    limits = int(cfg[C_LIMITS])
    tau = np.zeros((n, width))
    effort = np.zeros(width)
    q_out = np.empty((n, width))
    dq_out = np.empty((n, width))
    for b in range(b0, b1):
        _block_actions(cfg, actions, b * width, counts[b], codes, tau, effort)
        _block_plant_any(
            P[b], Q[b], DQ[b], tau, dt[b], g[b], friction[b], integrator, limits, counts[b],
            q_out, dq_out,
        )  # fmt: skip
        _block_finish(
            P[b], cfg, path, goal[b], K[b], Q[b], DQ[b], C[b], S[b], b * width, counts[b],
            restart, effort, q_out, dq_out, obs, rewards, codes,
        )  # fmt: skip
