"""skelarm_ctrl_mpc: joint-space model predictive control for skelarm (``type = "mpc"``).

`JointSpaceMPC` optimises the torque sequence over a short horizon through the arm's
own dynamics at every control step (see its docstring for the formulation, keys and
channels); `MPCProblem` is the underlying finite-horizon problem and its compiled
projected Gauss–Newton solver.
"""

from skelarm_ctrl_mpc.controller import (
    DEFAULTS,
    VOLATILE_CHANNELS,
    JointSpaceMPC,
    MPCParams,
    build_mpc,
)
from skelarm_ctrl_mpc.solver import COST_MODES, MPCProblem, SolveResult, shift_warm_start

__all__ = [
    "COST_MODES",
    "DEFAULTS",
    "VOLATILE_CHANNELS",
    "JointSpaceMPC",
    "MPCParams",
    "MPCProblem",
    "SolveResult",
    "build_mpc",
    "shift_warm_start",
]
