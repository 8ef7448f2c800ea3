"""The batched MuJoCo-backend vector env: ``num_envs`` single envs whose steps run on a
persistent pool of threads, one per core, so that the MuJoCo steps of one control period
of every arm run at once (MuJoCo releases Python's GIL inside ``mj_step``).

The workers' Python parts take turns under one lock, the *baton*
(:data:`~cdslm_gym.sim.simulator.STEP_BATON`): a worker holds it while it runs an env's
Python and numba code and lets it go only around ``mj_step``
(:meth:`CDSLMSim.step <cdslm_gym.sim.CDSLMSim.step>`), so that one worker's MuJoCo steps
run beside another's Python. Without it the workers fought over the GIL at every small
C call that releases it (each a hand-off between threads): 64 arms of TipFollow-v0 on 2
threads ran 1.15x one thread, and 1.6x with the baton. The vector ``info`` is built key by
key (:func:`merge_infos`, equal to Gymnasium's ``_add_info`` env by env, in about half
its time).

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

import operator
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import concatenate, iterate

from cdslm_gym.core.validation import check_int
from cdslm_gym.envs.vector import CheckedSyncVectorEnv, _item, check_batch
from cdslm_gym.sim.simulator import STEP_BATON

__all__ = ["PhysicsVectorEnv", "default_threads", "merge_infos"]


def default_threads() -> int:
    """One thread per core this process may use (``os.sched_getaffinity`` where the OS
    has it, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _is_number(kind: type) -> bool:
    """Whether ``_add_info`` stores values of type ``kind`` in a numeric array of that
    type (Python's int, float and bool, numpy's number types)."""
    return kind in (int, float, bool) or issubclass(kind, np.number)


def _info_array(num_envs: int, value):
    """The batch array Gymnasium's ``VectorEnv._add_info`` makes for a key whose first
    value (in env order) is ``value``: zeros of its type (a number), of its dtype and
    shape (an array), else an object array of None."""
    kind = type(value)
    if _is_number(kind):
        return np.zeros(num_envs, dtype=kind)
    if isinstance(value, np.ndarray):
        return np.zeros((num_envs, *value.shape), dtype=value.dtype)
    return np.full(num_envs, fill_value=None, dtype=object)


def _stacked(values: tuple):
    """The batch array of ``values`` (one per env, all envs) in one call where that is
    what ``_info_array`` and element-wise assignment would build to the bit: numbers all
    of one type (``numpy.array`` of that dtype), or arrays all of one dtype and shape;
    else None (nested dicts, objects, or mixed types, which the cast of element-wise
    assignment decides)."""
    first = values[0]
    kind = type(first)
    if len(set(map(type, values))) != 1:
        return None
    if _is_number(kind):
        return np.array(values, dtype=kind)
    if kind is np.ndarray and len({(v.dtype, v.shape) for v in values}) == 1:
        return np.array(values, dtype=first.dtype)
    return None


def _merged_uniform(num_envs: int, infos: list, rows: list, out: dict) -> dict | None:
    """:func:`_merge_level`'s entries where every env has the same keys (the usual step),
    none of them already in ``out``, and each key's values make one array
    (:func:`_stacked`): the values read key by key in C (``operator.itemgetter``,
    ``zip``), each key's array made in one call; else None."""
    keys = list(infos[0]) if infos else []
    n_keys = len(keys)
    if len(rows) != num_envs or not keys or any(k in out for k in keys) or any(
            len(info) != n_keys for info in infos):
        return None
    try:  # every env has the first env's keys, and as many: the same keys
        get = operator.itemgetter(*keys)  # a tuple of n_keys values per env
        columns = list(zip(*map(get, infos), strict=True)) if n_keys > 1 \
            else [tuple(info[keys[0]] for info in infos)]
    except KeyError:
        return None
    merged = {}
    for key, values in zip(keys, columns, strict=True):
        array = _stacked(values)
        if array is None:
            return None
        merged[key] = array
        merged[f"_{key}"] = np.ones(num_envs, dtype=np.bool_)
    return merged


def _merge_level(num_envs: int, infos: list, rows: list, out: dict) -> dict:
    """Key by key, what ``_add_info`` builds env by env: for each key (in order of first
    appearance) its array filled at the envs that have it, and its ``_key`` mask. Where
    every env has the same keys each key's array is made in one call
    (:func:`_merged_uniform`), in about half the time."""
    uniform = _merged_uniform(num_envs, infos, rows, out)
    if uniform is not None:
        out.update(uniform)
        return out
    present: dict = {}
    for i, info in zip(rows, infos, strict=True):
        for key in info:
            present.setdefault(key, []).append(i)
    position = None  # row -> its place in infos, for keys some envs lack
    for key, where in present.items():
        if len(where) == len(rows):
            values = [info[key] for info in infos]
        else:
            if position is None:
                position = {r: j for j, r in enumerate(rows)}
            values = [infos[position[i]][key] for i in where]
        if isinstance(values[0], dict):
            if not all(isinstance(v, dict) for v in values):
                raise TypeError(f"info[{key!r}] is a dict in some envs only")
            array = _merge_level(num_envs, values, where, out.get(key, {}))
        else:
            if any(isinstance(v, dict) for v in values):
                raise TypeError(f"info[{key!r}] is a dict in some envs only")
            array = out.get(key)
            if array is None:
                array = _info_array(num_envs, values[0])
            for i, v in zip(where, values, strict=True):
                array[i] = v
        mask = out.get(f"_{key}", np.zeros(num_envs, dtype=np.bool_))
        mask[where] = True
        out[key], out[f"_{key}"] = array, mask
    return out


def merge_infos(num_envs: int, infos: list[dict], start: dict | None = None) -> dict:
    """Gymnasium's vector ``info`` of ``num_envs`` envs whose own infos are ``infos`` (one
    dict per env, in env order), on top of ``start`` (e.g. the ``final_obs`` and
    ``final_info`` entries of the envs that ended): the same arrays, dtypes and ``_key``
    masks as folding ``VectorEnv._add_info`` over the envs, built key by key (one array
    per key, each filled once) instead of env by env. A key whose value is a dict in some
    envs and not in others raises ``TypeError``."""
    out = dict(start or {})
    if any("final_obs" in info or "final_info" in info for info in infos):
        raise ValueError("an env's own info may not hold final_obs or final_info")
    return _merge_level(num_envs, infos, list(range(len(infos))), out)


def _sb3_keys(infos: list[dict]) -> list:
    """The keys of the envs' infos, in order of first appearance (no ``_`` masks)."""
    keys: dict = {}
    for info in infos:
        for k in info:
            if not k.startswith("_"):
                keys[k] = None
    return list(keys)


def _sb3_value(info: dict, key, infos: list[dict]):
    """An env's ``info[key]`` as :func:`~cdslm_gym.envs.vector.sb3_vec_env` reads it out of
    the batched info: numpy scalars as Python's, nested dicts key by key, and for an env
    without the key the batched array's filler (zero of the first value's type, or None)."""
    if key in info:
        value = info[key]
        if isinstance(value, dict):
            return {k: _sb3_value(value, k, [value]) for k in _sb3_keys([value])}
        return _item(value)
    return _sb3_filler(next(x[key] for x in infos if key in x))


def _sb3_filler(first):
    """The batched info's filler for an env without a key whose first value is ``first``."""
    if isinstance(first, dict):
        return {k: _sb3_filler(first[k]) for k in _sb3_keys([first])}
    return _item(_info_array(1, first)[0])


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
    ``terminate_on_divergence=False``) is raised after every other env has stepped (the
    first such error in env order, where several envs failed): reset the vector env.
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
        self._baton = threading.Lock() if nthread > 1 else None

    def _step_block(self, block: range, actions: list, results: list, errors: dict) -> None:
        """Step the envs of one block (in a pool thread), each env's
        ``(obs, reward, terminated, truncated, info)`` into ``results[i]`` and an error of
        its step into ``errors[i]`` (the block goes on with its next env). The worker
        holds the pool's baton while it runs Python; :meth:`CDSLMSim.step
        <cdslm_gym.sim.CDSLMSim.step>` lets it go around ``mj_step`` only
        (:data:`~cdslm_gym.sim.simulator.STEP_BATON`). (Threads taking the envs one at a
        time from a shared queue instead of a block each, which evens out the blocks'
        finishing times, ran no faster: 64 TipFollow-v0 arms, three alternating process
        pairs, 6448-6574 against 6508-6791 steps/s.)"""
        baton = self._baton
        if baton is not None:
            STEP_BATON.lock = baton
            baton.acquire()
        try:
            for i in block:
                try:
                    results[i] = self.envs[i].step(actions[i])
                except Exception as exc:  # noqa: BLE001 - raised by _step_all after every env
                    errors[i] = exc
        finally:
            if baton is not None:
                baton.release()
                STEP_BATON.lock = None

    def _step_all(self, actions) -> tuple[list, list]:
        """Every env stepped (on the pool) and the ended ones reset (Gymnasium's
        ``SAME_STEP``, in the main thread in env order): each env's own info (the reset's
        for an env that ended) and, per env, ``(final_obs, final_info)`` or None."""
        check_batch(actions, self.num_envs, self.single_action_space.shape)
        acts = list(iterate(self.action_space, actions))
        results: list = [None] * self.num_envs
        errors: dict = {}
        if self._pool is None:
            self._step_block(range(self.num_envs), acts, results, errors)
        else:
            futures = [self._pool.submit(self._step_block, b, acts, results, errors)
                       for b in self._blocks]
            for f in futures:  # every env has stepped (or failed) before any error is raised
                f.result()
        if errors:
            raise errors[min(errors)]
        env_infos, finals = [], []
        for i, (obs, reward, terminated, truncated, env_info) in enumerate(results):
            self._env_obs[i], self._rewards[i] = obs, reward
            self._terminations[i], self._truncations[i] = terminated, truncated
            final = None
            if terminated or truncated:  # as SyncVectorEnv.step
                final = (obs, env_info)
                self._env_obs[i], env_info = self.envs[i].reset()
            env_infos.append(env_info)
            finals.append(final)
        self._observations = concatenate(self.single_observation_space, self._env_obs,
                                         self._observations)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return env_infos, finals

    def _returns(self):
        obs = self._observations
        return (obs.copy() if self.copy else obs, np.copy(self._rewards),
                np.copy(self._terminations), np.copy(self._truncations))

    def step(self, actions):
        env_infos, finals = self._step_all(actions)
        start: dict = {}
        for i, final in enumerate(finals):
            if final is not None:
                start = self._add_info(start, {"final_obs": final[0], "final_info": final[1]},
                                       i)
        return (*self._returns(), merge_infos(self.num_envs, env_infos, start))

    def step_sb3(self, actions):
        """:meth:`step` with Stable-Baselines3's infos (what
        :func:`~cdslm_gym.envs.vector.sb3_vec_env` makes of :meth:`step`'s, built from
        each env's own info without the batched dict between): ``(obs, rewards,
        terminated, truncated, infos)``, ``infos`` a list of one dict per env, an ended
        env's its last step's info with ``terminal_observation`` and
        ``TimeLimit.truncated``."""
        env_infos, finals = self._step_all(actions)
        keys = _sb3_keys(env_infos)
        done = [f[1] for f in finals if f is not None]  # the ended envs' last infos
        final_keys = set(_sb3_keys(done))
        infos = []
        for i, (info, final) in enumerate(zip(env_infos, finals, strict=True)):
            if final is None:
                d = {k: _sb3_value(info, k, env_infos) for k in keys}
            else:
                d = {k: _sb3_value(final[1], k, done) for k in keys if k in final_keys}
                d["terminal_observation"] = final[0]
                d["TimeLimit.truncated"] = bool(self._truncations[i] and
                                                not self._terminations[i])
            infos.append(d)
        return (*self._returns(), infos)

    def close_extras(self, **kwargs):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        super().close_extras(**kwargs)
