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

from skelarm_gym.baselines import EpisodeStats, baseline
from skelarm_gym.env import SkelarmEnv
from skelarm_gym.registration import ENV_IDS, register_envs
from skelarm_gym.vector import SkelarmVectorEnv

__all__ = ["ENV_IDS", "EpisodeStats", "SkelarmEnv", "SkelarmVectorEnv", "baseline", "register_envs"]

register_envs()
