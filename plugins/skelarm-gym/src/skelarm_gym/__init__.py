"""skelarm-gym: Gymnasium environments from skelarm scenario files.

Importing this package registers the ids ``skelarm/Reach-v0``, ``skelarm/Reach4-v0``,
``skelarm/Track-v0`` and ``skelarm/Scenario-v0`` (`skelarm_gym.registration`)::

    import gymnasium as gym
    import skelarm_gym

    env = gym.make("skelarm/Reach-v0")
    envs = gym.make_vec("skelarm/Reach-v0", num_envs=256)   # one compiled call per step
    stats = skelarm_gym.baseline(env, "computed_torque")

The guide is the "Gymnasium environments" page of the skelarm documentation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from skelarm.lazyexports import lazy_exports
from skelarm_gym.registration import ENV_IDS, register_envs

if TYPE_CHECKING:
    from skelarm_gym.baselines import EpisodeStats, baseline
    from skelarm_gym.env import SkelarmEnv
    from skelarm_gym.vector import SkelarmVectorEnv

__all__ = ["ENV_IDS", "EpisodeStats", "SkelarmEnv", "SkelarmVectorEnv", "baseline", "register_envs"]

# The environments (and numba, which they compile with) are imported on first use: the
# skelarm kernel imports this package to load its plugin module (`skelarm_gym.plugin`)
# whatever the command, so `skelarm --help` or `plugins` must not pay for them.
_LAZY = {
    "EpisodeStats": "skelarm_gym.baselines",
    "baseline": "skelarm_gym.baselines",
    "SkelarmEnv": "skelarm_gym.env",
    "SkelarmVectorEnv": "skelarm_gym.vector",
}


__getattr__, __dir__ = lazy_exports(globals(), _LAZY)


register_envs()
