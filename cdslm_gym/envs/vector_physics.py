"""The batched MuJoCo-backend vector env: ``num_envs`` single envs whose steps run on a
persistent pool of threads, one per core, so that the MuJoCo steps of one control period
of every arm run at once (MuJoCo releases Python's GIL inside ``mj_step``; the envs'
Python and numba parts take turns).

Why not ``mujoco.rollout``. Its threads step their own ``MjData`` (one per thread, not per
arm) from a ``FULLPHYSICS`` state and an initial ``qacc_warmstart``, and return the states
but not the final warmstart. The constraint solver's result depends on the warmstart (on
the spiral, 95-124 of 150 control periods differ in the last bit when a period starts
from a zero warmstart instead of the carried one), so a chain of rollouts is not the
single env's chain of ``mj_step`` calls; and which thread's ``MjData`` ends with which arm
is the pool's choice (about 30% of the arms' final data are overwritten by another arm of
the same thread). Stepping each arm's own ``MjData`` in place is what keeps the batch
equal to single envs to the bit.

Every step equals a :class:`~cdslm_gym.envs.vector.CheckedSyncVectorEnv` of the same single
envs to the bit (each env runs its own ``step``, whatever its action mode, path or
physics), with Gymnasium's ``SAME_STEP`` autoreset done in the main thread in env order.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import concatenate, iterate

from cdslm_gym.core.validation import check_int
from cdslm_gym.envs.vector import CheckedSyncVectorEnv, check_batch

__all__ = ["PhysicsVectorEnv", "default_threads"]


def default_threads() -> int:
    """One thread per core this process may use (``os.sched_getaffinity`` where the OS
    has it, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class PhysicsVectorEnv(CheckedSyncVectorEnv):
    """``num_envs`` single envs (``env_fns``, e.g. of ``cdslm_gym/TipFollow-v0`` with
    ``backend="mujoco"``) stepped together: each thread of a persistent pool steps a
    contiguous block of envs, so that their MuJoCo steps overlap; then the results are
    gathered in env order exactly as Gymnasium's ``SyncVectorEnv`` gathers them
    (``SAME_STEP`` autoreset: ``info["final_obs"]``, ``info["final_info"]``).

    Args:
        env_fns: callables that make the single envs (as ``SyncVectorEnv``).
        nthread: threads of the pool, in [1, num_envs]; None: one per core
            (:func:`default_threads`), at most ``num_envs``. 1 steps in the calling
            thread.

    ``step`` checks the whole batch first (:func:`~cdslm_gym.envs.vector.check_batch`).
    An error raised inside an env's step (a physics divergence with
    ``terminate_on_divergence=False``) is raised after every block has finished; the
    envs of the other blocks have stepped: reset the vector env.
    """

    def __init__(self, env_fns, *, nthread: int | None = None, copy: bool = True):
        super().__init__(env_fns, copy=copy, autoreset_mode=AutoresetMode.SAME_STEP)
        n = self.num_envs
        nthread = min(default_threads(), n) if nthread is None else check_int(
            "nthread", nthread, low=1, high=n)
        self.nthread = nthread
        bounds = np.linspace(0, n, nthread + 1).round().astype(int)
        self._blocks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self._pool = ThreadPoolExecutor(nthread, thread_name_prefix="cdslm-step") \
            if nthread > 1 else None

    def _step_block(self, block: range, actions: list) -> list:
        """Step the envs of one block (in a pool thread): ``[(obs, reward, terminated,
        truncated, info)]`` in env order."""
        return [self.envs[i].step(actions[i]) for i in block]

    def step(self, actions):
        check_batch(actions, self.num_envs, self.single_action_space.shape)
        acts = list(iterate(self.action_space, actions))
        if self._pool is None:
            results = self._step_block(range(self.num_envs), acts)
        else:
            futures = [self._pool.submit(self._step_block, b, acts) for b in self._blocks]
            results = []
            errors = []
            for f in futures:  # wait for every block before raising any error
                try:
                    results += f.result()
                except Exception as exc:  # noqa: BLE001 - re-raised below
                    errors.append(exc)
            if errors:
                raise errors[0]
        infos: dict = {}
        for i, (obs, reward, terminated, truncated, env_info) in enumerate(results):
            self._env_obs[i], self._rewards[i] = obs, reward
            self._terminations[i], self._truncations[i] = terminated, truncated
            if terminated or truncated:  # Gymnasium's SAME_STEP, as SyncVectorEnv.step
                infos = self._add_info(infos, {"final_obs": obs, "final_info": env_info}, i)
                self._env_obs[i], env_info = self.envs[i].reset()
            infos = self._add_info(infos, env_info, i)
        self._observations = concatenate(self.single_observation_space, self._env_obs,
                                         self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        obs = self._observations
        return (obs.copy() if self.copy else obs, np.copy(self._rewards),
                np.copy(self._terminations), np.copy(self._truncations), infos)

    def close_extras(self, **kwargs):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        super().close_extras(**kwargs)
