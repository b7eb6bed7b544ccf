"""The Gymnasium ids of skelarm-gym, registered when `skelarm_gym` is imported.

| id | scenario |
|---|---|
| ``skelarm/Reach-v0`` | the seed reach (``reach.toml``: two links, target (0.55, 1.21), 2 s) |
| ``skelarm/Reach4-v0`` | the four-joint reach with joint limits (``reach_four_joint.toml``) |
| ``skelarm/Track-v0`` | tracing an ellipse twice (``ellipse.toml``, a moving target) |
| ``skelarm/Scenario-v0`` | any scenario file: ``gymnasium.make("skelarm/Scenario-v0", scenario="my.toml")`` |

Each id's vector entry point is `skelarm_gym.SkelarmVectorEnv`, so
``gymnasium.make_vec(id, num_envs=N)`` steps all N arms in one compiled call.
Gymnasium 1.x no longer loads environment plugins from entry points: import
``skelarm_gym`` first (``gymnasium.register_envs(skelarm_gym)`` says so to linters),
or name the module in the id, ``gymnasium.make("skelarm_gym:skelarm/Reach-v0")``.
"""

from __future__ import annotations

import gymnasium as gym

from skelarm.examples import example_path

__all__ = ["ENV_IDS", "EXAMPLES", "register_envs"]

EXAMPLES = {
    "skelarm/Reach-v0": "reach.toml",
    "skelarm/Reach4-v0": "reach_four_joint.toml",
    "skelarm/Track-v0": "ellipse.toml",
}
ENV_IDS = (*EXAMPLES, "skelarm/Scenario-v0")

ENTRY_POINT = "skelarm_gym.env:SkelarmEnv"
VECTOR_ENTRY_POINT = "skelarm_gym.vector:SkelarmVectorEnv"


def register_envs() -> None:
    """Register every id of `ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, example in EXAMPLES.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                vector_entry_point=VECTOR_ENTRY_POINT,
                kwargs={"scenario": str(example_path(example))},
            )
    if "skelarm/Scenario-v0" not in gym.registry:
        gym.register(
            id="skelarm/Scenario-v0",
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
        )
