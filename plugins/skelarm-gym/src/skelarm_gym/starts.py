"""Episode starts drawn in compiled code, from the env's own numpy random generator.

Both env kinds draw a start with `draw_start` — the single env one per reset, the vector
env every sub-env that restarts in one compiled call (`restart_arms`) — so a sub-env
starts exactly where a single env with the same generator does, and a reset costs
about a hundred nanoseconds instead of the tens of microseconds of Python per start
(4096 sub-envs whose episodes end together used to cost the vector env 80 ms).

The draws are those of the generator's methods: the kernels call the generator's bit
generator through numpy's documented ctypes interface (``BitGenerator.ctypes``: the
address of its ``next_double`` C function and of its state, `bit_generator_addresses`),
advancing its state in place, and turn each double into a draw with the arithmetic of
``Generator.uniform`` (``low + (high − low) · next_double``), so a reset consumes the
stream exactly as the documented ``rng.uniform`` calls would (a test checks the
draws against numpy's own).

Layouts: ``spec`` (`SPEC_SIZE`) — the constants at the ``S_*`` offsets; ``joints``
(`J_ROWS`, n) — per joint the start angle in degrees, the limits in degrees and in
radians, the start angle (rad) and the start velocity (rad/s).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import cast

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from skelarm.kernelcache import guard

__all__ = [
    "J_DQ",
    "J_HI",
    "J_HI_DEG",
    "J_LO",
    "J_LO_DEG",
    "J_Q0",
    "J_Q0_DEG",
    "J_ROWS",
    "SPEC_SIZE",
    "S_HAS_TARGET",
    "S_POSE_NOISE",
    "S_REACH",
    "S_SHOULDER_X",
    "S_SHOULDER_Y",
    "S_TARGET_RADIUS",
    "S_TARGET_X",
    "S_TARGET_Y",
    "S_TRIES",
    "bit_generator_addresses",
    "draw_start",
    "restart_arms",
]

# Offsets into ``spec``.
S_POSE_NOISE = 0  # ± degrees per joint (0: the scenario's start pose)
S_TARGET_RADIUS = 1  # m (0: the scenario's target)
S_TARGET_X = 2  # the scenario's target (when it has a fixed one)
S_TARGET_Y = 3
S_SHOULDER_X = 4  # the first joint
S_SHOULDER_Y = 5
S_REACH = 6  # a drawn target farther than this from the first joint is drawn again
S_TRIES = 7  # draws of a target before the scenario's own is taken
S_HAS_TARGET = 8  # 1: a fixed target (drawn from the disk); 0: a moving one
SPEC_SIZE = 9

# Rows of ``joints``.
J_Q0_DEG = 0
J_LO_DEG = 1
J_HI_DEG = 2
J_LO = 3
J_HI = 4
J_Q0 = 5  # the start angle (rad) without pose noise
J_DQ = 6  # the start velocity (rad/s)
J_ROWS = 7

guard()  # numba's cache stamps these kernels with their callees' files

_jit = numba.njit(cache=True, nogil=True)
_DEG = math.pi / 180.0  # np.deg2rad's factor (x · (π/180))


def bit_generator_addresses(rng: np.random.Generator) -> tuple[int, int]:
    """(address of ``next_double``, address of the state) of ``rng``'s bit generator —
    numpy's ctypes interface, which the bit generator keeps alive as long as itself."""
    face = rng.bit_generator.ctypes
    function = ctypes.cast(face.next_double, ctypes.c_void_p).value
    assert function is not None
    return int(function), int(face.state_address)


@intrinsic
def _next_double_intrinsic(typingctx, function, state):
    """The bit generator's next double in [0, 1): ``next_double(state)`` called through
    the addresses (any integer type) of the C function and of its state."""
    if not (isinstance(function, types.Integer) and isinstance(state, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        void_p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.DoubleType(), [void_p])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [builder.inttoptr(args[1], void_p)])

    return types.float64(function, state), codegen


_next_double = cast("Callable[[int, int], float]", _next_double_intrinsic)


@_jit
def _uniform(function, state, low, high):
    """``Generator.uniform(low, high)``'s arithmetic on the next double."""
    return low + (high - low) * _next_double(function, state)


@_jit
def _clip(x, low, high):
    """``min(max(x, low), high)`` as Python evaluates it on floats (ties keep x)."""
    x = low if low > x else x
    return high if high < x else x


@_jit
def draw_start(function, state, spec, joints, q_deg, q, target):
    """Draw one episode's start (the ranges: `skelarm_gym.problem`): joint angles into
    ``q`` (rad) and ``q_deg`` (degrees, as ``[initial]`` would hold them; untouched
    without pose noise), the target into ``target`` (with a fixed target). The draws,
    in order: one ``uniform(−noise, noise)`` per joint, then per target try
    ``uniform()`` for the radius and ``uniform()`` for the angle."""
    n = q.shape[0]
    noise = spec[S_POSE_NOISE]
    if noise > 0.0:
        for i in range(n):
            offset = _uniform(function, state, -noise, noise)
            d = _clip(joints[J_Q0_DEG, i] + offset, joints[J_LO_DEG, i], joints[J_HI_DEG, i])
            q_deg[i] = d
            q[i] = _clip(d * _DEG, joints[J_LO, i], joints[J_HI, i])
    else:
        for i in range(n):
            q[i] = joints[J_Q0, i]
    if spec[S_HAS_TARGET] == 0.0:
        return
    x0 = spec[S_TARGET_X]
    y0 = spec[S_TARGET_Y]
    target[0] = x0
    target[1] = y0
    radius_max = spec[S_TARGET_RADIUS]
    if radius_max <= 0.0:
        return
    for _ in range(int(spec[S_TRIES])):
        radius = radius_max * math.sqrt(_uniform(function, state, 0.0, 1.0))
        angle = 2.0 * math.pi * _uniform(function, state, 0.0, 1.0)
        x = x0 + radius * math.cos(angle)
        y = y0 + radius * math.sin(angle)
        if math.hypot(x - spec[S_SHOULDER_X], y - spec[S_SHOULDER_Y]) <= spec[S_REACH]:
            target[0] = x
            target[1] = y
            return


@_jit
def restart_arms(functions, states, arms, spec, joints, per_block, Q, DQ, K, goal):
    """Put each sub-env in ``arms`` at a new start drawn with its generator
    (``functions[a]``, ``states[a]``: `bit_generator_addresses`) — the vector env's
    block-major arrays: Q, DQ (blocks, n, W), K (blocks, W), goal (blocks, 2, W);
    sub-env a is column a % ``per_block`` of block a // ``per_block``."""
    n = joints.shape[1]
    q_deg = np.empty(n)
    q = np.empty(n)
    target = np.empty(2)
    has_target = spec[S_HAS_TARGET] != 0.0
    for a in arms:
        draw_start(functions[a], states[a], spec, joints, q_deg, q, target)
        b = a // per_block
        j = a % per_block
        for i in range(n):
            Q[b, i, j] = q[i]
            DQ[b, i, j] = joints[J_DQ, i]
        K[b, j] = 0.0
        if has_target:
            goal[b, 0, j] = target[0]
            goal[b, 1, j] = target[1]
