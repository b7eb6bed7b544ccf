"""`SkelarmEnv`: one skelarm scenario as a Gymnasium environment.

The spec (action, observation, reward, episode end, starts, options) is the
docstring of `SkelarmEnv` and the page ``docs/gym.md``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from skelarm import Scenario, Skeleton, StateLog, Task
from skelarm.task import Target
from skelarm_gym import kernels
from skelarm_gym.problem import EnvProblem, Start

__all__ = ["RENDER_MODES", "SkelarmEnv", "observation_bounds"]

FloatArray = NDArray[np.float64]
RENDER_MODES = ("rgb_array", "human")


def observation_bounds(problem: EnvProblem) -> tuple[FloatArray, FloatArray]:
    """(low, high) of the observation: cos and sin in [−1, 1], the rest unbounded."""
    n = problem.num_joints
    high = np.full(problem.observation_size, np.inf)
    high[: 2 * n] = 1.0
    return -high, high


class SkelarmEnv(gym.Env[FloatArray, FloatArray]):
    """A skelarm scenario as a Gymnasium env: the arm, its plant and its task.

    **Action** — joint torques τ (N·m), shape (n,), `Box(−tau_max, tau_max)`; a value
    outside the box is clipped. ``tau_max`` defaults to the torque each joint needs to
    hold the stretched-out arm level against 1 g (`skelarm_gym.problem.default_tau_max`).

    **Observation** — float64, shape (3n + 4,), or (3n + 6,) with a moving target:
    cos q (n), sin q (n), q̇ (n, rad/s), target − tip (2, m), target (2, m), and for a
    moving target (a tracking task) its velocity (2, m/s).

    **Step** — one plant step of the scenario's ``[simulator]`` (dt, integrator,
    limits, gravity, friction) under τ: exactly what `skelarm.run_scenario` simulates.

    **Reward** — r = −distance_weight · d − effort_weight · Σ (τ_i / tau_max_i)², with
    d = |target − tip| after the step, plus ``success_bonus`` on the step that succeeds.

    **Episode end** — terminated when d ≤ the task's tolerance (tasks without a
    tolerance never terminate); truncated after the task's duration (round(T / dt)
    steps). The last step's info has ``is_success`` and ``distance``.

    **Reset** — ``reset(seed=…)`` draws the start from ``self.np_random``: joint angles
    = the scenario's start ± ``pose_noise`` degrees (uniform per joint), a fixed target
    = the scenario's target + a uniform point of the disk of radius ``target_radius``
    (m). Both zero: the scenario's own start.

    ``env.log`` is the episode so far as a skelarm `StateLog` that replays in the player
    and re-runs bit for bit with `skelarm.rerun_log`.
    """

    # Gymnasium declares metadata as an instance attribute: a plain class-level default.
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path | Scenario,
        *,
        tau_max: ArrayLike | None = None,
        pose_noise: float = 5.0,
        target_radius: float = 0.1,
        distance_weight: float = 1.0,
        effort_weight: float = 0.1,
        success_bonus: float = 10.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be one of {', '.join(RENDER_MODES)} or None, got {render_mode!r}"
            )
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, int) or value < 16:
                raise ValueError(f"{name} must be an integer >= 16 (pixels), got {value!r}")
        self.problem = EnvProblem.from_scenario(
            scenario,
            tau_max=tau_max,
            pose_noise=pose_noise,
            target_radius=target_radius,
            distance_weight=distance_weight,
            effort_weight=effort_weight,
            success_bonus=success_bonus,
        )
        problem = self.problem
        n = problem.num_joints
        self.action_space = spaces.Box(-problem.tau_max, problem.tau_max, dtype=np.float64)
        low, high = observation_bounds(problem)
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.render_mode = render_mode
        self.width = width
        self.height = height
        self._renderer: Any = None
        if render_mode is not None:
            # Made now, so a missing skelarm-gui or display is reported by make().
            from skelarm_gym.render import Renderer

            self._renderer = Renderer(self, human=render_mode == "human")
        # The compiled step's arrays, made once (a step allocates only the returned copy).
        self._state = np.zeros(3 + 5 * n)
        self._rec = np.zeros((problem.steps + 1, 3 + 3 * n))
        self._obs = np.zeros(problem.observation_size)
        self._targets = problem.path.copy()
        self._start: Start | None = None
        self._live = False
        self._ended: dict[str, Any] = {}
        self._return = 0.0
        self._step = kernels.step_function(problem.cfg)

    # ----------------------------------------------------------------------------------
    # The Gymnasium API
    # ----------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode (see the class docstring for how the start is drawn)."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options are not used by skelarm envs, got {sorted(options)}")
        start = self.problem.sample_start(self.np_random)
        self._begin(start)
        distance = kernels.env_observe(
            self.problem.P, self.problem.cfg, self._targets, self._state, self._rec, self._obs
        )
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), {"distance": distance}

    def _begin(self, start: Start) -> None:
        n = self.problem.num_joints
        self._start = start
        self._state[:] = 0.0
        self._state[1 : 1 + n] = start.q
        self._state[1 + n : 1 + 2 * n] = start.dq
        if start.target is not None:
            self._targets[0, :2] = start.target
        self._live = True
        self._ended = {}
        self._return = 0.0

    def step(
        self, action: ArrayLike
    ) -> tuple[FloatArray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply the torques ``action`` for one plant step."""
        if not self._live:
            raise RuntimeError("the episode is over (or never started): call reset() before step()")
        tau = np.asarray(action, dtype=np.float64)
        if tau.shape != self.action_space.shape:
            raise ValueError(
                f"action needs shape {self.action_space.shape} (one torque per joint), got {tau.shape}"
            )
        reward, code = self._step(
            self.problem.P, self.problem.cfg, self._targets, self._state, tau, self._rec, self._obs
        )
        self._return += reward
        info: dict[str, Any] = {}
        if code:
            self._raise_if_failed(code, tau)
            self._live = False
            distance = float(
                np.hypot(
                    self._obs[3 * self.problem.num_joints],
                    self._obs[3 * self.problem.num_joints + 1],
                )
            )
            info = {"is_success": code == kernels.CODE_TERMINATED, "distance": distance}
            self._ended = {"terminated": code == kernels.CODE_TERMINATED, "return": self._return}
        if self.render_mode == "human":
            self.render()
        return (
            self._obs.copy(),
            reward,
            code == kernels.CODE_TERMINATED,
            code == kernels.CODE_TRUNCATED,
            info,
        )

    def _raise_if_failed(self, code: int, tau: FloatArray) -> None:
        if code == kernels.CODE_BAD_ACTION:
            raise ValueError(f"action must be finite, got {tau.tolist()}")
        if code == kernels.CODE_DIVERGED:
            self._live = False
            raise RuntimeError(
                f"{self.problem.source}: the simulation diverged at t = {self.time:.6g} s "
                f"(step {self.step_index}) under the torques {tau.tolist()}"
            )

    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: the arm and its target as an (height, width, 3) image;
        ``human``: the same in a window (needs a display). Needs ``skelarm-gym[render]``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode (make the env with one)")
            return None
        if self._renderer is None:  # closed: open again
            from skelarm_gym.render import Renderer

            self._renderer = Renderer(self, human=self.render_mode == "human")
        image = self._renderer.render(self)
        return image if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------------------------
    # The episode, for baselines, rendering and the log
    # ----------------------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        """Steps taken in this episode."""
        return int(self._state[0])

    @property
    def time(self) -> float:
        """Episode time k·dt (s)."""
        return self.step_index * self.problem.dt

    @property
    def q(self) -> FloatArray:
        """Joint angles now (rad), a copy."""
        n = self.problem.num_joints
        return self._state[1 : 1 + n].copy()

    @property
    def dq(self) -> FloatArray:
        """Joint velocities now (rad/s), a copy."""
        n = self.problem.num_joints
        return self._state[1 + n : 1 + 2 * n].copy()

    @property
    def target(self) -> FloatArray:
        """The target now (m)."""
        row = min(self.step_index, self._targets.shape[0] - 1)
        return self._targets[row, :2].copy()

    def skeleton(self) -> Skeleton:
        """The arm at its current state (a new `Skeleton`)."""
        skeleton = self.problem.scenario.skeleton.clone()
        skeleton.set_state(self.q, self.dq)
        return skeleton

    def episode_task(self) -> Task:
        """The scenario's task aimed at this episode's target."""
        task = self.problem.scenario.task
        assert task is not None
        start = self._require_start()
        if start.target is None:
            return task
        return task.with_target(Target(start.target, task.label, task.color, task.tolerance))

    def _require_start(self) -> Start:
        if self._start is None:
            raise RuntimeError("no episode yet: call reset() first")
        return self._start

    @property
    def log(self) -> StateLog:
        """This episode so far as a skelarm `StateLog` (see `skelarm_gym.episode`)."""
        from skelarm_gym.episode import episode_log

        return episode_log(
            self.problem, self._require_start(), self._rec, self.step_index, self._ended
        )
