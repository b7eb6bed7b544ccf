"""`SkelarmVectorEnv`: N copies of a skelarm env stepped in one compiled call.

The arms are stored block-major (blocks of ``block`` arms, the arms innermost within a
block: structure of arrays). Two-joint arms on the default plant advance with
`skelarm_gym.kernels.vector_step2` (the fused step, observation and reward on
`skelarm.batched.step2`), the others with `skelarm_gym.kernels.vector_step` /
``vector_step_any`` (`skelarm.batched.step_soa`, ``plant_step``) — each bit-identical
to the step a single run takes — block by block, on one thread or several
(``threads``, which claim the blocks one at a time; by default one per 2048 sub-envs
up to the cores). Sub-env i behaves exactly as a `SkelarmEnv` seeded with seed + i
(same starts, observations, rewards and episode ends, step for step), with Gymnasium's next-step autoreset: the step after an
episode ends resets that sub-env (its action is ignored; reward 0, not terminated,
not truncated) and returns its first observation.
"""

from __future__ import annotations

import math
import os
import threading
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from skelarm import Scenario
from skelarm.integrators import CLAMP
from skelarm_gym import kernels, starts
from skelarm_gym.env import observation_bounds
from skelarm_gym.problem import EnvProblem

__all__ = ["DEFAULT_BLOCK", "ENVS_PER_THREAD", "SkelarmVectorEnv", "default_threads"]

FloatArray = NDArray[np.float64]

DEFAULT_BLOCK = kernels.STRIDE
"""Arms per block: a block's arrays stay in cache (at most `skelarm_gym.kernels.STRIDE`)."""

ENVS_PER_THREAD = 2048
"""The default ``threads``: one per this many sub-envs, up to the cores this process may
use (fewer arms per thread cost more in hand-offs than they gain)."""


def default_threads(num_envs: int) -> int:
    """Threads for ``num_envs`` sub-envs when the caller does not say (see ENVS_PER_THREAD)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, num_envs // ENVS_PER_THREAD))


class SkelarmVectorEnv(VectorEnv[FloatArray, FloatArray, NDArray[Any]]):
    """``num_envs`` sub-envs of one scenario (the options are those of `SkelarmEnv`,
    without rendering); ``block`` arms per block (1 … 256); ``threads`` threads sharing
    each step's blocks out (the results do not depend on it; None: `default_threads`);
    ``copy=False`` returns the env's own observation and reward arrays, which the next
    step overwrites (as ``copy`` of Gymnasium's ``SyncVectorEnv``; default new arrays).

    Observations (num_envs, obs size), rewards (num_envs,), terminations and
    truncations (num_envs,) bool, as `SkelarmEnv` gives them per sub-env. On a step
    where episodes end, ``infos`` has ``is_success`` (num_envs,) with the mask
    ``_is_success`` marking the sub-envs that ended; otherwise it is empty. ``reset(seed=s)`` seeds sub-env i with s + i (a list gives one seed each).
    The vector env keeps no episode logs (make a `SkelarmEnv` to record one).
    """

    # Gymnasium declares metadata as an instance attribute: a plain class-level default.
    metadata = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        num_envs: int,
        scenario: str | Path | Scenario,
        *,
        tau_max: ArrayLike | None = None,
        pose_noise: float = 5.0,
        target_radius: float = 0.1,
        distance_weight: float = 1.0,
        effort_weight: float = 0.1,
        success_bonus: float = 10.0,
        block: int = DEFAULT_BLOCK,
        threads: int | None = None,
        copy: bool = True,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not isinstance(block, int) or not 1 <= block <= kernels.STRIDE:
            raise ValueError(f"block must be an integer in 1 … {kernels.STRIDE}, got {block!r}")
        if threads is None:
            threads = default_threads(num_envs)
        if not isinstance(threads, int) or threads < 1:
            raise ValueError(
                f"threads must be an integer >= 1 (or None: automatic), got {threads!r}"
            )
        self.problem = problem = EnvProblem.from_scenario(
            scenario,
            tau_max=tau_max,
            pose_noise=pose_noise,
            target_radius=target_radius,
            distance_weight=distance_weight,
            effort_weight=effort_weight,
            success_bonus=success_bonus,
        )
        n = problem.num_joints
        self.num_envs = num_envs
        self.single_action_space = spaces.Box(-problem.tau_max, problem.tau_max, dtype=np.float64)
        low, high = observation_bounds(problem)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.render_mode = None

        per_block = min(block, num_envs)
        blocks = math.ceil(num_envs / per_block)
        self._per_block = per_block
        self._counts = np.full(blocks, per_block, dtype=np.int64)
        self._counts[-1] = num_envs - (blocks - 1) * per_block
        self._copy = copy
        cfg = problem.cfg
        # Two-joint arms on the default plant take the fused step (`vector_step2`),
        # whose block arrays are STRIDE columns wide; the others one column per arm.
        self._fused = n == 2 and kernels.step_function(cfg, vector=True) is kernels.vector_step
        width = kernels.STRIDE if self._fused else per_block
        self._P = np.ascontiguousarray(
            np.broadcast_to(problem.P[None, :, :, None], (blocks, n, 7, width))
        )
        self._K = np.zeros((blocks, width))
        self._Q = np.zeros((blocks, n, width))
        self._DQ = np.zeros((blocks, n, width))
        self._C = np.ones((blocks, n, width))
        self._S = np.zeros((blocks, n, width))
        self._dt = np.full((blocks, width), problem.dt)
        self._g = np.ascontiguousarray(
            np.broadcast_to(cfg[kernels.C_GX : kernels.C_GY + 1][None, :, None], (blocks, 2, width))
        )
        self._f_tip = np.zeros((blocks, 2, width))
        friction = cfg[kernels.C_HEAD + n : kernels.C_HEAD + 2 * n]
        self._friction = np.ascontiguousarray(
            np.broadcast_to(friction[None, :, None], (blocks, n, width))
        )
        self._enforce = np.full((blocks, width), int(cfg[kernels.C_LIMITS]) == CLAMP)
        self._goal = np.zeros((blocks, 2, width))
        self._obs = np.zeros((num_envs, problem.observation_size))
        self._rewards = np.zeros(num_envs)
        self._codes = np.zeros(num_envs, dtype=np.int8)
        self._ends = np.zeros((3, num_envs), dtype=np.bool_)  # terminated, truncated, either
        self._flags = np.zeros(blocks, dtype=np.int8)  # each block's highest code
        self._restart = np.zeros(num_envs, dtype=np.bool_)
        self._last_ends = self._ends
        self._any_ended = False
        self._restarting = False
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._rng_functions = np.zeros(num_envs, dtype=np.uintp)
        self._rng_states = np.zeros(num_envs, dtype=np.uintp)
        self._started = False
        if self._fused:
            self._arrays: tuple[Any, ...] = (
                problem.P, cfg, problem.path, self._goal, self._K, self._Q, self._DQ, self._C,
                self._S, self._counts, per_block,
            )  # fmt: skip
            self._step: Any = kernels.vector_step2
        else:
            self._arrays = (
                self._P, cfg, problem.path, self._goal, self._K, self._Q, self._DQ, self._C,
                self._S, self._dt, self._g, self._f_tip, self._friction, self._enforce,
                self._counts, per_block,
            )  # fmt: skip
            self._step = kernels.step_function(cfg, vector=True)
        # Threads share each step's blocks out (the compiled step releases the GIL):
        # this one claims them from the front, the pool's from the back.
        self._counters = np.zeros(3, dtype=np.int64)
        self._threads = threads = min(threads, blocks)
        self._helpers = [_Helper() for _ in range(threads - 1)]
        for helper in self._helpers:  # stopped by close(), or when the env is collected
            weakref.finalize(self, helper.stop)

    # ----------------------------------------------------------------------------------
    def _restart_arms(self, arms: NDArray[np.intp]) -> None:
        """Put the sub-envs ``arms`` at new starts drawn with their generators (one
        compiled call, `skelarm_gym.starts.restart_arms`)."""
        problem = self.problem
        starts.restart_arms(
            self._rng_functions, self._rng_states, arms, problem.start_spec,
            problem.start_joints, self._per_block, self._Q, self._DQ, self._K, self._goal,
        )  # fmt: skip

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start every sub-env; ``seed`` s seeds sub-env i with s + i (as Gymnasium's
        synchronous vector env does). ``options={"reset_mask": m}`` (a boolean array, one
        per sub-env, at least one True) restarts only the sub-envs of m, as Gymnasium's
        `SyncVectorEnv` does: the others keep their state (and a pending autoreset), their
        rows of the observation are their current ones, and their seeds are unused."""
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask")) if "reset_mask" in options else None
        if options:
            raise ValueError(f"reset options are not used by skelarm envs, got {sorted(options)}")
        if mask is not None and not self._started:
            raise RuntimeError("call reset() without a reset_mask before resetting some sub-envs")
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset needs {self.num_envs} seeds, got {len(seeds)}")
        arms = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        for i in arms:
            s = seeds[i]
            if s is not None or self._rngs[i] is None:
                rng, _ = seeding.np_random(s)
                self._rngs[i] = rng  # kept: the compiled draws use its bit generator
                self._rng_functions[i], self._rng_states[i] = starts.bit_generator_addresses(rng)
        self._restart_arms(arms)
        kernels.vector_observe(
            self._P, self.problem.cfg, self.problem.path, self._goal, self._K, self._Q,
            self._DQ, self._C, self._S, self._counts, self._per_block, self._obs,
        )  # fmt: skip
        if mask is None:
            self._restart[:] = False
            self._any_ended = self._restarting = False
        else:  # the restarted sub-envs' episode ends no longer trigger an autoreset
            self._last_ends = self._last_ends.copy()
            self._last_ends[2][mask] = False
            self._any_ended = bool(self._last_ends[2].any())
        self._started = True
        return self._obs.copy(), {}

    def _reset_mask(self, mask: Any) -> NDArray[np.bool_]:
        # The checks (and errors) of Gymnasium's SyncVectorEnv.reset.
        if not isinstance(mask, np.ndarray):
            raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask)}")
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}"
            )
        if mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must have at least one True value")
        return mask

    def step(
        self, actions: ArrayLike
    ) -> tuple[FloatArray, NDArray[Any], NDArray[Any], NDArray[Any], dict[str, Any]]:
        """One step of every sub-env (sub-envs whose episode ended last step restart)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        tau = np.asarray(actions, dtype=np.float64)
        if tau.shape != self.action_space.shape:
            raise ValueError(
                f"actions need shape {self.action_space.shape} (one row of torques per sub-env), got {tau.shape}"
            )
        # Sub-envs whose episode ended last step restart (next-step autoreset).
        restart = self._restart
        if self._any_ended:
            np.copyto(restart, self._last_ends[2])
            self._restart_arms(np.flatnonzero(restart))
        elif self._restarting:
            restart[:] = False
        self._restarting = self._any_ended
        # The outputs: new arrays each step unless copy=False (then the env's own, which
        # the next step overwrites), written by the compiled step directly.
        if self._copy:
            obs, rewards = np.empty_like(self._obs), np.empty_like(self._rewards)
            ends = np.empty_like(self._ends)
        else:
            obs, rewards, ends = self._obs, self._rewards, self._ends
        self._counters[:] = 0
        arrays = (
            *self._arrays, np.ascontiguousarray(tau), restart, obs, rewards, self._codes, ends,
            self._flags, self._counters,
        )  # fmt: skip
        step: Callable[..., None] = self._step
        for helper in self._helpers:  # they claim blocks from the back, this thread
            helper.start(step, arrays)  # from the front
        try:
            step(*arrays, False)
        finally:  # (a step never overlaps the next)
            for helper in self._helpers:
                helper.wait()
        worst = self._flags.max()
        if worst >= kernels.CODE_DIVERGED:
            self._raise_failure()
        self._any_ended = bool(worst > kernels.CODE_RUNNING)
        self._last_ends = ends
        infos: dict[str, Any] = {}
        if self._any_ended:  # Gymnasium's vector info layout: values and a mask
            infos = {"is_success": ends[0].copy(), "_is_success": ends[2].copy()}
        return obs, rewards, ends[0], ends[1], infos

    def close(self, **kwargs: Any) -> None:
        """Stop the stepping threads (if any)."""
        for helper in self._helpers:
            helper.stop()
        self._helpers = []
        super().close(**kwargs)

    def _raise_failure(self) -> None:
        bad = np.flatnonzero(self._codes == kernels.CODE_BAD_ACTION)
        if bad.size:
            raise ValueError(
                f"actions must be finite: sub-envs {bad.tolist()[:10]} got non-finite torques"
            )
        diverged = np.flatnonzero(self._codes == kernels.CODE_DIVERGED)
        raise RuntimeError(
            f"{self.problem.source}: the simulation diverged in sub-envs {diverged.tolist()[:10]}"
        )

    @property
    def q(self) -> FloatArray:
        """Joint angles of every sub-env (num_envs, n), a copy."""
        return self._soa_rows(self._Q)

    @property
    def dq(self) -> FloatArray:
        """Joint velocities of every sub-env (num_envs, n), a copy."""
        return self._soa_rows(self._DQ)

    def _soa_rows(self, array: FloatArray) -> FloatArray:
        used = array[:, :, : self._per_block]
        rows = used.transpose(0, 2, 1).reshape(-1, array.shape[1])
        return rows[: self.num_envs].copy()


class _Helper:
    """A thread that runs ``step(*arrays, True)`` each time it is started: the vector
    env's other threads. Two locks used as semaphores hand the work over and back —
    far less Python per step than a thread pool's futures and queue."""

    def __init__(self) -> None:
        self._go = threading.Lock()
        self._done = threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._work: tuple[Callable[..., None], tuple[Any, ...]] | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="skelarm-gym-step", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._go.acquire()
            work = self._work
            if work is None:
                return
            try:
                work[0](*work[1], True)
            except BaseException as exc:  # handed to the env's thread by wait()
                self._error = exc
            self._done.release()

    def start(self, step: Callable[..., None], arrays: tuple[Any, ...]) -> None:
        self._work = (step, arrays)
        self._go.release()

    def wait(self) -> None:
        self._done.acquire()
        error, self._error = self._error, None
        if error is not None:
            raise error

    def stop(self) -> None:
        if self._thread.is_alive():
            self._work = None
            self._go.release()
            self._thread.join()
