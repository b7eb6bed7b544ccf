"""The Gymnasium ids of skelarm-gym, registered once both `skelarm_gym` and Gymnasium
are imported (in either order: `register_when_imported`).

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

import importlib.util
import sys
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

from skelarm.examples import example_path

__all__ = ["ENV_IDS", "EXAMPLES", "register_envs", "register_when_imported"]

EXAMPLES = {
    "skelarm/Reach-v0": "reach.toml",
    "skelarm/Reach4-v0": "reach_four_joint.toml",
    "skelarm/Track-v0": "ellipse.toml",
}
ENV_IDS = (*EXAMPLES, "skelarm/Scenario-v0")

ENTRY_POINT = "skelarm_gym.env:SkelarmEnv"
VECTOR_ENTRY_POINT = "skelarm_gym.vector:SkelarmVectorEnv"


def register_envs() -> None:
    """Register every id of `ENV_IDS` with Gymnasium (idempotent; imports Gymnasium)."""
    import gymnasium as gym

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


def register_when_imported() -> None:
    """`register_envs` now if Gymnasium is imported, else right after it is.

    skelarm imports this package with its plugins for every command (``skelarm run``
    loads ``skelarm_gym.plugin``), and importing Gymnasium costs ~0.35 s that a run
    never needs. So the ids are registered when the program imports Gymnasium itself:
    ``import skelarm_gym`` before or after ``import gymnasium`` both work, and so does
    ``gymnasium.make("skelarm_gym:skelarm/Reach-v0")``.
    """
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(finder, _AfterGymnasium) for finder in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())


class _AfterGymnasium:
    """An import hook, used once: Gymnasium imports as usual, then `register_envs`."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> ModuleSpec | None:
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)  # the regular finders find it (no recursion)
        spec = importlib.util.find_spec(name)
        loader = spec.loader if spec is not None else None
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        load = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            load(module)
            register_envs()

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec
