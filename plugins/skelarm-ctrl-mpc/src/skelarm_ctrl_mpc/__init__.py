"""skelarm_ctrl_mpc: joint-space model predictive control for skelarm (``type = "mpc"``).

`JointSpaceMPC` optimises the torque sequence over a short horizon through the arm's
own dynamics at every control step (see its docstring for the formulation, keys and
channels); `MPCProblem` is the underlying finite-horizon problem and its compiled
projected Gauss–Newton solver; `solve_mpc` is that solver's compiled entry point for
other ``numba.njit`` code (flat arrays and a preallocated workspace, see its docstring),
`solve_mpc_riccati` / `solve_mpc_condensed` the same for one solver (compiling only it).
`skelarm_ctrl_mpc.law` is the controller's law in the `skelarm.compiled` protocol (the
Python loop and the compiled run call it alike); `skelarm_ctrl_mpc.clock` the
compiled-code clock behind ``solve_time``.
"""

from skelarm_ctrl_mpc.controller import (
    DEFAULTS,
    VOLATILE_CHANNELS,
    JointSpaceMPC,
    MPCParams,
    build_mpc,
)
from skelarm_ctrl_mpc.solver import (
    COST_MODES,
    SOLVERS,
    MPCProblem,
    SolveResult,
    shift_into,
    shift_warm_start,
    solve_mpc,
    solve_mpc_condensed,
    solve_mpc_riccati,
    solver_function,
    workspace_size,
)

__all__ = [
    "COST_MODES",
    "DEFAULTS",
    "SOLVERS",
    "VOLATILE_CHANNELS",
    "JointSpaceMPC",
    "MPCParams",
    "MPCProblem",
    "SolveResult",
    "build_mpc",
    "shift_into",
    "shift_warm_start",
    "solve_mpc",
    "solve_mpc_condensed",
    "solve_mpc_riccati",
    "solver_function",
    "workspace_size",
]
