"""The compiled dynamics kernels, for use inside your own ``numba.njit`` code.

`skelarm.dynamics` wraps these for Python callers (argument checks, batch axes).
From compiled code — a whole simulation loop, an MPC rollout — call them directly:
no Python is involved and nothing is checked, so pass float64, C-contiguous arrays of
the right shapes. ``P`` is ``model.packed`` (n, 7): columns length, mass, inertia,
com x, com y, q min, q max.

    import numba, numpy as np
    from skelarm import kernels

    @numba.njit
    def settle(P, q, dq, steps, dt):
        zero2, mu, tau = np.zeros(2), np.zeros(q.size), np.zeros(q.size)
        q_next, dq_next = np.empty(q.size), np.empty(q.size)
        for _ in range(steps):
            kernels.step_into(P, q, dq, tau, dt, zero2, zero2, mu, True, q_next, dq_next)
            q, q_next = q_next, q
            dq, dq_next = dq_next, dq
        return q, dq

| kernel | arguments (outputs last) |
|---|---|
| `rnea_into` | P, q, dq, ddq, gravity (2,), f_tip (2,), friction (n,), tau_out (n,) |
| `rnea_work_into` | as `rnea_into`, with a scratch array work (7n,) before tau_out: allocates nothing (for code called every step, such as a control law) |
| `rnea_at` | P, q, iq, dq, idq, ddq, iddq, gx, gy, fx, fy, friction, ifr, work, iw, tau_out — `rnea_work_into` reading each input at an offset into a flat array (``q[iq + i]``…), gravity and tip force as scalars, scratch at ``work[iw : iw + 7n]``: for a law that keeps everything in its flat params and work (no array views) |
| `rnea_cs_at` | P, cs, ic, dq, idq, ddq, iddq, gx, gy, fx, fy, friction, ifr, work, iw, tau_out — `rnea_at` at the state whose absolute link angles q1 + … + qi have the cosines ``cs[ic + i]`` and sines ``cs[ic + n + i]``: for a law that shares them with the plant (a batched loop computes them once per state) |
| `mass_matrix_into` | P, q, M_out (n, n) |
| `forward_dynamics_into` | P, q, dq, tau, gravity, f_tip, friction, ddq_out (n,) |
| `step_into` | P, q, dq, tau, dt, gravity, f_tip, friction, enforce_limits, q_out, dq_out — one semi-implicit Euler step with hard stops |
| `cholesky_solve` | M (n, n, overwritten by its factor), b (n,), x_out (n,); NaN when M is not positive definite |
| `cholesky_factor` | A (overwritten), m — lower factor of the leading m×m block; returns False if not positive definite |
| `cholesky_substitute` | L, m, b, x_out — solve L Lᵀ x = b with that factor |
| `plant_step` | P, q, dq, tau, dt, gravity, f_tip, friction, integrator, limits, q_out, dq_out — one step with the `[simulator]` integrator and limit model as integer codes (`skelarm.integrators`) |
| `constrained_forward_dynamics` | as `forward_dynamics_into`, with joints resting on a stop held by unilateral constraints |
| `impact` | P, q, dq — removes the velocity into the stops q is on by an inelastic impulse (dq overwritten); True if one was applied |
"""

from skelarm.dynamics import (
    _cholesky_factor as cholesky_factor,
)
from skelarm.dynamics import (
    _cholesky_solve as cholesky_solve,
)
from skelarm.dynamics import (
    _cholesky_substitute as cholesky_substitute,
)
from skelarm.dynamics import (
    _forward_dynamics_kernel as forward_dynamics_into,
)
from skelarm.dynamics import (
    _mass_matrix_kernel as mass_matrix_into,
)
from skelarm.dynamics import (
    _rnea_at as rnea_at,
)
from skelarm.dynamics import (
    _rnea_cs_at as rnea_cs_at,
)
from skelarm.dynamics import (
    _rnea_kernel as rnea_into,
)
from skelarm.dynamics import (
    _rnea_work_kernel as rnea_work_into,
)
from skelarm.dynamics import (
    _step_kernel as step_into,
)
from skelarm.integrators import constrained_forward_dynamics, impact, plant_step

# The names above are lazy kernels (`skelarm.lazyjit`) until one is first used: numba
# types a lazy kernel met in your compiled function as its dispatcher (materializing
# them all then), so importing this module imports no numba.

__all__ = [
    "cholesky_factor",
    "cholesky_solve",
    "cholesky_substitute",
    "constrained_forward_dynamics",
    "forward_dynamics_into",
    "impact",
    "mass_matrix_into",
    "plant_step",
    "rnea_at",
    "rnea_cs_at",
    "rnea_into",
    "rnea_work_into",
    "step_into",
]
