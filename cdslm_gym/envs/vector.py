"""A batched ``TipFollow`` for the kinematic backend: ``num_envs`` arms stepped together (the
forward kinematics of all of them in one numpy call, the single env's compiled kernels row
by row), the vector entry point of ``cdslm_gym/TipFollow-v0``.

``gymnasium.make_vec("cdslm_gym/TipFollow-v0", num_envs=64, backend="kinematic")`` returns a
:class:`TipFollowVectorEnv`; for the MuJoCo backend the vector entry point returns a
:class:`~cdslm_gym.envs.vector_physics.PhysicsVectorEnv` (the arms' steps on a pool of
threads); options neither batches fall back to a ``SyncVectorEnv`` of single envs with a
warning that names them.
:func:`sb3_vec_env` wraps it as a Stable-Baselines3 ``VecEnv``.

Every quantity comes from the same home as in :class:`~cdslm_gym.envs.CDSLMEnv` (the
env's validation, reference table, lookahead table and reward terms; the core's forward
kinematics, Eq. 6; the kernels of :mod:`cdslm_gym.envs.step_kernels` for the foot point, the record,
the reference, the slack and the observation), and each step equals the single env's given
the same actions (a test checks it to 1e-12): the single env places the arm with MuJoCo's
forward kinematics, this one with :func:`kinematics.link_frames`, which equal MuJoCo's
frames to 1e-15 m.

Bad actions and the state after an error. Every vector env :func:`make_vector_env`
returns checks the whole batch before any env steps (:func:`check_batch`: shape
``(num_envs, *single shape)``, real numbers, finite): a bad batch raises ``TypeError``
(not real numbers) or ``ValueError`` (shape; a non-finite entry, naming the env index)
and no env has moved, so the vector env can go on with a good batch. An error raised
*inside* an env's step after the check (a physics divergence with
``terminate_on_divergence=False``) leaves a ``SyncVectorEnv`` with the envs before it
stepped and the others not: reset it. ``make_vector_env(..., asynchronous=True)`` returns
Gymnasium's ``AsyncVectorEnv`` with the same check in the main process before anything is
sent to the workers; an error inside a worker is Gymnasium's case: the async env is then
unusable (every later call fails, e.g. ``'NoneType' object has no attribute 'send'``)
and must be closed and made anew. ``gymnasium.make_vec(..., vectorization_mode="async")``
builds Gymnasium's own ``AsyncVectorEnv`` without our entry point, hence without the check
(the single envs still refuse the bad action, in the worker).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit
from numba.typed import List as TypedList

from cdslm_gym.core.kinematics import link_frames
from cdslm_gym.core.validation import check_int
from cdslm_gym.envs import step_kernels
from cdslm_gym.envs.base import real_array
from cdslm_gym.envs.config import check_bool
from cdslm_gym.envs.step_kernels import Measured, MeasureOut, ModelArrays
from cdslm_gym.envs.task import REWARD_NAMES, total_reward

__all__ = ["TipFollowVectorEnv", "CheckedSyncVectorEnv", "CheckedAsyncVectorEnv",
           "check_batch", "make_vector_env", "sb3_vec_env", "unbatched_options"]

_INFO_KEYS = ("tip_error", "reference_tip_error", "progress", "collision", "clearance", "feed",
              "body_deviation", "action_clipped", "limit_clipped", "diverged", "is_success")
# keyword arguments of CDSLMEnv the batched env cannot take (other values than these)
_UNBATCHED = {"backend": "kinematic", "action_mode": "terminal",
              "allow_retraction": False, "render_mode": None, "observe_body": False,
              "observe_history": 0, "observe_feed_remaining": False,
              "observe_section_exits": False, "randomize": None, "relative_reward": False}


def check_batch(actions, num_envs: int, single_shape: tuple) -> np.ndarray:
    """A batch of actions as a float64 ``(num_envs, *single_shape)`` array, checked
    whole before any env steps: real numbers (:func:`~cdslm_gym.envs.base.real_array`),
    the shape, every entry finite.

    Raises:
        TypeError: not real numbers (e.g. complex).
        ValueError: the wrong shape, or a NaN or inf (naming the first env that has one).
    """
    a = real_array("actions", actions, (num_envs, *single_shape))
    if not np.all(np.isfinite(a)):
        i = int(np.argmax(~np.all(np.isfinite(a.reshape(num_envs, -1)), axis=1)))
        raise ValueError(f"actions must be finite, got {a[i].tolist()} for env {i}; no env "
                         f"has stepped")
    return a


class CheckedSyncVectorEnv(gym.vector.SyncVectorEnv):
    """Gymnasium's ``SyncVectorEnv`` that checks the whole batch (:func:`check_batch`)
    before the first env steps: a bad action of env i leaves every env as it was (the
    plain one would have stepped envs 0..i-1 first). An error raised inside an env's step
    after the check leaves envs 0..i-1 stepped: reset the vector env."""

    def step(self, actions):
        check_batch(actions, self.num_envs, self.single_action_space.shape)
        return super().step(actions)


class CheckedAsyncVectorEnv(gym.vector.AsyncVectorEnv):
    """Gymnasium's ``AsyncVectorEnv`` that checks the whole batch (:func:`check_batch`) in
    the main process before sending it to the workers: a bad batch raises here and the
    env stays usable. An error inside a worker is Gymnasium's: the env must then be closed
    and made anew."""

    def step_async(self, actions):
        check_batch(actions, self.num_envs, self.single_action_space.shape)
        return super().step_async(actions)


def make_vector_env(num_envs: int = 1, *, max_episode_steps: int | None = None,
                    asynchronous: bool = False, nthread: int | None = None,
                    **kwargs) -> VectorEnv:
    """The vector entry point of ``cdslm_gym/TipFollow-v0``: the batched env of the
    backend where the options allow, else (with a warning naming the options) a
    :class:`CheckedSyncVectorEnv` of ``num_envs`` single envs with the same options.

    * ``backend="mujoco"`` (the default): a
      :class:`~cdslm_gym.envs.vector_physics.PhysicsVectorEnv` (every action mode, path
      and physics option; the envs' steps on ``nthread`` threads, default one per core);
      rendering is not batched.
    * ``backend="kinematic"``: :class:`TipFollowVectorEnv` for a fixed or random path,
      terminal actions, no retraction and no rendering.
    * ``asynchronous=True`` (e.g. ``gymnasium.make_vec(id, n,
      vectorization_mode="vector_entry_point", asynchronous=True)``): a
      :class:`CheckedAsyncVectorEnv`, as asked (no warning).

    Each checks the whole batch of actions before any env steps (the module's
    docstring says what state an error leaves)."""
    num_envs = check_int("num_envs", num_envs, low=1)
    asynchronous = check_bool("asynchronous", asynchronous)
    kwargs.setdefault("backend", "mujoco")  # the registered default
    _check_bools(kwargs)
    return _vector_env("TipFollow", num_envs, max_episode_steps, asynchronous, nthread, kwargs,
                       unbatched_options(kwargs),
                       lambda: TipFollowVectorEnv(num_envs, max_episode_steps=max_episode_steps,
                                                  **kwargs))


def _vector_env(name: str, num_envs: int, max_episode_steps, asynchronous: bool, nthread,
                kwargs: dict, unbatched: list[str], batch_kinematic=None) -> VectorEnv:
    """What the vector entry points of task ``name`` share: its single envs (under
    :func:`_single_id`), a :class:`CheckedAsyncVectorEnv` of them if ``asynchronous``;
    else, with no ``unbatched`` option, the batched env (the mujoco backend's
    :class:`~cdslm_gym.envs.vector_physics.PhysicsVectorEnv`, the kinematic one's
    ``batch_kinematic()``); else a :class:`CheckedSyncVectorEnv` with a warning naming
    the ``unbatched`` options."""
    env_id = _single_id(name, kwargs)

    def single():
        return gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)

    singles = [single] * num_envs
    if asynchronous:
        return CheckedAsyncVectorEnv(singles, autoreset_mode=AutoresetMode.SAME_STEP)
    if not unbatched:
        if kwargs["backend"] == "mujoco":
            from cdslm_gym.envs.vector_physics import PhysicsVectorEnv

            return PhysicsVectorEnv(singles, nthread=nthread)
        return batch_kinematic()
    gym.logger.warn(f"cdslm_gym/{name} with {', '.join(unbatched)} is not batched: make_vec "
                    f"returns a SyncVectorEnv of {num_envs} single envs, stepped one after "
                    "another")
    return CheckedSyncVectorEnv(singles, autoreset_mode=AutoresetMode.SAME_STEP)


def _single_id(name: str, kwargs: dict) -> str:
    """The id of task ``name`` (``"TipFollow"``) whose version's physics defaults
    (:data:`~cdslm_gym.envs.config.PHYSICS_VERSIONS`) ``kwargs`` carry, the newest first:
    the vector entry points make their single envs under it (the registration passes the
    version's physics in ``kwargs``; naming v0 for a v1 batch would print v0's
    deprecation warning). Where none matches, v0 (the kwargs set the physics anyway)."""
    from cdslm_gym.envs.config import PHYSICS_VERSIONS

    for version, physics in reversed(PHYSICS_VERSIONS.items()):
        if physics and all(kwargs.get(k) == v for k, v in physics.items()):
            return f"cdslm_gym/{name}-{version}"
    return f"cdslm_gym/{name}-v0"


#: The simulators (one course's MuJoCo model and data each, about 0.8 MB) that the arms of
#: an ObstacleCourse vector env on a small pool keep in all, by default
#: (:func:`vector_course_memory`).
VECTOR_COURSE_SIMULATORS = 256


def vector_course_memory(num_envs: int, num_courses: int | None) -> int:
    """Each arm's default ``course_memory`` in a vector env of ``num_envs`` arms over a set
    of ``num_courses`` cached courses: the whole pool where it has at most
    ``DEFAULT_COURSE_MEMORY`` (64) courses, so long as the arms' simulators number at most
    :data:`VECTOR_COURSE_SIMULATORS` (``min(num_courses, max(1, 256 // num_envs))``; the
    arms share the course objects); else ``max(1, 64 // num_envs)``."""
    from cdslm_gym.envs.tasks.obstacle_course import DEFAULT_COURSE_MEMORY

    if num_courses is not None:  # checked as the env checks it, before it is compared
        num_courses = check_int("num_courses", num_courses, low=1, high=1_000_000)
    if num_courses is not None and num_courses <= DEFAULT_COURSE_MEMORY:
        return max(1, min(num_courses, VECTOR_COURSE_SIMULATORS // num_envs))
    return max(1, DEFAULT_COURSE_MEMORY // num_envs)


def make_obstacle_course_vector_env(num_envs: int = 1, *, max_episode_steps: int | None = None,
                                    asynchronous: bool = False, nthread: int | None = None,
                                    **kwargs) -> VectorEnv:
    """The vector entry point of ``cdslm_gym/ObstacleCourse-v*``: with the mujoco backend
    a :class:`~cdslm_gym.envs.vector_physics.PhysicsVectorEnv` (the single envs' MuJoCo
    steps on ``nthread`` threads, default one per core; every course option, a course
    cache shared by the arms through the disk); with ``asynchronous=True`` a
    :class:`CheckedAsyncVectorEnv`. The kinematic backend and rendering are not batched
    (no numpy batch of the clearance): a :class:`CheckedSyncVectorEnv` of single envs,
    with a warning naming the option.

    With an on-disk course cache each arm keeps its own simulators of the courses in
    memory (a MuJoCo model and data, about 0.8 MB each), and the arms share the courses
    themselves (one object per course read, about 1.7 MB,
    :meth:`CourseCache.get <cdslm_gym.courses.CourseCache.get>`). Unless ``course_memory``
    is given: a pool of at most 64 courses (``num_courses``) is kept whole by every arm
    while the arms' simulators number at most :data:`VECTOR_COURSE_SIMULATORS` (256,
    about 200 MB), ``min(num_courses, max(1, 256 // num_envs))`` each, so that 64 arms
    on a 4-course pool never read from the disk after their first episodes; a larger
    set gives each arm ``max(1, 64 // num_envs)`` (the single env's default of 64
    courses split among the arms, each arm's courses its own)."""
    num_envs = check_int("num_envs", num_envs, low=1)
    asynchronous = check_bool("asynchronous", asynchronous)
    kwargs.setdefault("backend", "mujoco")
    if kwargs.get("course_cache") and kwargs.get("course_memory") is None:
        kwargs["course_memory"] = vector_course_memory(num_envs, kwargs.get("num_courses"))
    unbatched = [f"{k}={kwargs[k]!r}" for k, v in (("backend", "mujoco"), ("render_mode", None))
                 if kwargs.get(k, v) != v]
    return _vector_env("ObstacleCourse", num_envs, max_episode_steps, asynchronous, nthread,
                       kwargs, unbatched)


def unbatched_options(kwargs: dict) -> list[str]:
    """The options among ``kwargs`` (``CDSLMEnv``'s, ``backend`` included) that no batched
    vector env takes, as ``"name=value"`` (empty: batched): rendering for either backend;
    for the kinematic one also ``action_mode="full"`` and retraction."""
    backend = kwargs.get("backend", "mujoco")
    limits = _UNBATCHED if backend == "kinematic" else {"render_mode": None}
    return [f"{k}={kwargs[k]!r}" for k, v in limits.items() if k != "backend"
            and kwargs.get(k, v) != v]


def _check_bools(kwargs: dict) -> None:
    """The batched options that are bools, checked before they are compared with their
    batched values (``"False" != False`` would pick the wrong vector env first)."""
    for key in ("random_path", "allow_retraction"):
        if key in kwargs:
            check_bool(key, kwargs[key])


class TipFollowVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~cdslm_gym.envs.TipFollowEnv` (kinematic backend) in
    one batch: the same spaces (batched), rewards, ``info`` keys and episode ends, with
    Gymnasium's ``SAME_STEP`` autoreset (a finished env starts over within the step; its
    last observation and info are in ``info["final_obs"]`` and ``info["final_info"]``).

    With ``random_path=True`` each arm has its own path, drawn as a single env draws it:
    arm i is a single env's world (its own generator, seeded ``seed + i`` by
    ``reset(seed=seed)`` as Gymnasium's ``SyncVectorEnv`` seeds its envs, or with
    ``seed[i]`` from a list; an autoreset draws the arm's next path from its generator),
    and the step runs the same kernels on each arm's own path, reference and limits.

    Args:
        num_envs: >= 1.
        max_episode_steps: truncation (as the registration's ``TimeLimit``), or None.
        **kwargs: as :class:`~cdslm_gym.envs.CDSLMEnv`, except that ``backend`` must be
            ``"kinematic"`` and ``action_mode="full"``, ``allow_retraction`` and
            rendering are not batched (ValueError naming the argument;
            :func:`make_vector_env` falls back to single envs for them).

    ``step`` checks the whole batch first (:func:`check_batch`): a bad batch raises before
    any env moves, and the vector env is as it was (go on with a good batch).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None, **kwargs):
        self.num_envs = check_int("num_envs", num_envs, low=1)
        self.max_episode_steps = None if max_episode_steps is None else check_int(
            "max_episode_steps", max_episode_steps, low=1)
        kwargs.setdefault("backend", "kinematic")
        _check_bools(kwargs)
        for key, allowed in _UNBATCHED.items():
            if kwargs.get(key, allowed) != allowed:
                raise ValueError(f"TipFollowVectorEnv batches {key}={allowed!r} only, got "
                                 f"{key}={kwargs[key]!r}; use make_vector_env (it falls back "
                                 "to single envs) or gymnasium.make_vec(..., "
                                 "vectorization_mode='sync')")
        # One single env holds the validated options, the reference table and the path's
        # tables: the batch reads them, so each idea keeps one home. With random paths,
        # one single env per arm holds that arm's world (its generator, path, reference).
        from cdslm_gym.envs.tasks.tip_follow import TipFollowEnv

        self.env = env = TipFollowEnv(**kwargs)
        self.random_path = env.task.random_path
        self._arms = [env] + [TipFollowEnv(**kwargs) for _ in range(self.num_envs - 1)] \
            if self.random_path else None
        env.reset(seed=0)
        self.physics = env.physics
        if env.physics.has_obstacles:
            raise ValueError("TipFollowVectorEnv batches scenes without obstacles only")
        self._worlds = None  # random paths: the arms' typed lists (_load_worlds)
        self._path_index = None if env.task.num_paths is None else np.zeros(
            self.num_envs, dtype=np.int64)  # a set of paths: each arm's (_load_worlds)
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, self.num_envs)
        self.action_space = batch_space(env.action_space, self.num_envs)
        self.observation_structure = env.observation_structure
        self.robot, self.path, self.reference = env.robot, env.path, env.reference
        self.max_feed = env.max_feed
        if self.random_path:  # each arm's own: arm i's single env (self._arms[i])
            self.path = self.reference = self.max_feed = None
        self._state_ready = False
        self._bound: dict = {}  # the kernels compiled for this env's argument types
        self._capacity = 0
        self.render_mode = None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """All envs at the start: the arm straight, feed 0 (a fixed path: nothing random;
        random paths: arm i draws its path as a single env reset with seed ``seed + i``,
        or ``seed[i]``). Returns ``(obs (num_envs, dim), info)``."""
        N = self.num_envs
        if self.random_path:
            seeds = list(seed) if isinstance(seed, list | tuple) else (
                [None] * N if seed is None else [int(seed) + i for i in range(N)])
            if len(seeds) != N:
                raise ValueError(f"seed must be an int, None or a list of {N} seeds, got "
                                 f"{len(seeds)} seeds")
            for arm, s in zip(self._arms, seeds, strict=True):
                arm.reset(seed=s, options=options)
            self._load_worlds(range(N))
            seed = seeds[0]
        if isinstance(seed, list | tuple):
            seed = None if seed[0] is None else int(seed[0])
        super().reset(seed=seed)
        self._feed = np.zeros(N)
        self._q = np.zeros((N, self.robot.n_joints))
        self._qdot = np.zeros((N, 2))
        self._foot_arc = np.zeros(N)
        self._steps = np.zeros(N, dtype=np.int64)
        self._grow(64, fresh=True)
        self._n_rec = np.ones(N, dtype=np.int64)
        n1 = self.robot.n_sections + 1
        self._kp, self._ref_kp = np.zeros((N, n1, 3)), np.zeros((N, n1, 3))
        self._rot = np.zeros((N, 3, 3))
        self._tip_error, self._ref_err = np.zeros(N), np.zeros(N)
        self._max_dev, self._mean_dev = np.zeros(N), np.zeros(N)
        self._slack, self._progress = np.zeros((N, 4)), np.zeros(N)
        self._obs = np.zeros((N, self.single_observation_space.shape[0]), dtype=np.float32)
        self._measure()
        self._state_ready = True
        obs = self._observation(np.arange(N))
        info = self._info(np.arange(N), {k: np.zeros(N) for k in REWARD_NAMES},
                          np.zeros(N, dtype=np.int64), np.zeros(N, dtype=np.int64),
                          np.zeros(N, dtype=bool))
        return obs, info

    def step(self, actions):
        if not self._state_ready:
            raise RuntimeError("call reset() before step()")
        N = self.num_envs
        a = check_batch(actions, N, self.single_action_space.shape)  # before any env moves
        env = self.env
        feed, _, q, clipped, limit_hits = self._command(a)
        # the control cost's |a|^2 in numpy's einsum order, as this env summed it before
        # the kernels were shared (within 4.4e-16 of the kernel's sequential sum, which the
        # single env uses): kept so that its rollouts stay bitwise the same
        c = np.clip(a, -1.0, 1.0)
        action_sq = np.einsum("ij,ij->i", c, c)
        prev_arc = self._foot_arc.copy()
        self._qdot = (q[:, -2:] - self._q[:, -2:]) / env.control_period
        self._feed, self._q = feed, q
        self._measure()
        self._steps += 1
        rows = np.arange(N)
        terms = env.reward_terms(self._tip_error, self._mean_dev, self._foot_arc - prev_arc,
                                 np.zeros(N), limit_hits, np.zeros(N), action_sq)
        reward = total_reward(terms)
        at_end = feed >= (self.max_feed if self._worlds is None else
                          self._worlds["max_feed"]) - 1e-12
        success = at_end & (self._tip_error <= env.success_tolerance)
        terminated = at_end.copy()
        # as Gymnasium's TimeLimit: truncated at the limit, whether or not also terminated
        truncated = self._steps >= self.max_episode_steps if self.max_episode_steps \
            is not None else np.zeros(N, dtype=bool)
        obs = self._observation(rows)
        info = self._info(rows, terms, clipped, limit_hits, success)
        done = terminated | truncated
        if done.any():
            info = self._autoreset(np.flatnonzero(done), obs, info)
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs):
        for arm in self._arms or [self.env]:
            arm.close()

    @staticmethod
    def _next_world(arm) -> None:
        """Arm ``arm``'s next world, drawn from its generator as its reset would draw it
        (:meth:`~cdslm_gym.envs.task.PathTask.make_world`; the batch takes no option that
        draws more at reset), with the tables the batch reads
        (:meth:`~cdslm_gym.envs.physics.Physics.load_tables`): the arm's own state is not
        reset, the batch holds it."""
        path, _, max_feed, reference = arm.task.make_world(arm.np_random)
        arm.physics.load_tables(path, max_feed, reference)

    def _load_worlds(self, rows) -> None:
        """Random paths: the arms ``rows``' worlds, as their single envs loaded them (the
        command limits, path arrays and reference arrays of each), into the typed lists
        the row kernels read (:func:`command_rows`, :func:`measure_rows`)."""
        arms = self._arms
        if self._worlds is None:
            p = [arm.physics for arm in arms]
            self._worlds = {"limits": TypedList([x.command_limits for x in p]),
                            "paths": TypedList([x.path_arrays for x in p]),
                            "references": TypedList([x.reference_arrays for x in p]),
                            "max_feed": np.array([x.max_feed for x in p])}
        else:
            w = self._worlds
            for i in rows:
                p = arms[i].physics
                w["limits"][i], w["paths"][i] = p.command_limits, p.path_arrays
                w["references"][i], w["max_feed"][i] = p.reference_arrays, p.max_feed
        if self._path_index is not None:
            for i in rows:
                self._path_index[i] = arms[i].task.path_index

    # ------------------------------------------------------------------ the kernels
    def _run(self, kernel, *args) -> None:
        """``kernel(*args)``, compiled for these argument types at its first call
        (:func:`step_kernels.compiled_for`: numba's dispatch would type the NamedTuple
        arguments on every call, 0.1-0.6 ms each); every call passes the same types
        (C-contiguous float64 and int64 arrays, the physics' structures, floats)."""
        fn = self._bound.get(kernel)
        if fn is None:
            fn = self._bound[kernel] = step_kernels.compiled_for(kernel, *args)
        fn(*args)

    def _grow(self, capacity: int, fresh: bool = False) -> None:
        """Room for ``capacity`` records per env (the rows of ``FeedRecord``'s arrays)."""
        N = self.num_envs
        feeds = np.zeros((N, capacity))
        angles = np.zeros((N, capacity, 2))
        if not fresh:
            feeds[:, :self._capacity] = self._rec_feed
            angles[:, :self._capacity] = self._rec_angles
        self._rec_feed, self._rec_angles, self._capacity = feeds, angles, capacity

    def _command(self, a: np.ndarray):
        """The single env's :func:`step_kernels.command` for every env (row by row,
        :func:`step_kernels.command_many`): the actions (finite, (num_envs, 3)) clipped, the
        feed and terminal joints moved and limited, written to each env's record and the
        body replayed. Returns ``(feed, |clipped action|^2, q (num_envs, 2n), clipped
        entries, joint-limit hits)``."""
        if int(self._n_rec.max()) >= self._capacity:
            self._grow(2 * self._capacity)
        N = self.num_envs
        feed, action_sq = np.empty(N), np.empty(N)
        q = np.empty((N, self.robot.n_joints))
        counts = np.empty((N, 3), dtype=np.int64)
        if self._worlds is None:
            self._run(step_kernels.command_many, np.ascontiguousarray(a), self._feed,
                      self._q, self.physics.command_limits, self._rec_feed, self._rec_angles,
                      self._n_rec, feed, action_sq, q, counts)
        else:
            self._run(command_rows, np.ascontiguousarray(a), self._feed, self._q,
                      self._worlds["limits"], self._rec_feed, self._rec_angles, self._n_rec,
                      feed, action_sq, q, counts)
        self._n_rec = counts[:, 2].copy()
        return feed, action_sq, q, counts[:, 0].copy(), counts[:, 1].copy()

    # ------------------------------------------------------------------ measurement
    def _measure(self, rows: np.ndarray | None = None) -> None:
        """Key points, tip frame, tip error and foot arc, reference and body deviation,
        cable slack, progress and observation of the envs ``rows`` (default all): the
        single env's :func:`step_kernels.measure` row by row
        (:func:`step_kernels.measure_many`), on the frames of the core's forward
        kinematics (Eq. 6)."""
        sel = slice(None) if rows is None else rows
        q, feed = self._q[sel], self._feed[sel]
        frames = link_frames(q, self.robot, feed=feed)
        m, n1 = q.shape[0], self.robot.n_sections + 1
        physics = self.physics
        model = ModelArrays(np.ascontiguousarray(frames[..., :3, 3]), np.arange(n1),
                            np.ascontiguousarray(frames[:, -1, :3, :3]), np.empty(0),
                            np.empty(0), np.zeros(8, dtype=np.int64))
        out = MeasureOut(np.empty((m, n1, 3)), np.empty((m, 3, 3)), np.empty((m, n1, 3)),
                         np.empty((m, self._obs.shape[1]), dtype=np.float32))
        res = Measured(*(np.empty(m) for _ in range(7)), np.empty((m, 4)))
        clear = self.env.clearance_radius
        args = (physics.measure_consts, np.ascontiguousarray(feed),
                np.ascontiguousarray(q[:, -2:]), np.ascontiguousarray(self._qdot[sel]),
                np.ascontiguousarray(self._foot_arc[sel]), float(clear), float(clear), out, res)
        if self._worlds is None:
            self._run(step_kernels.measure_many, model, physics.path_arrays,
                      physics.reference_arrays, *args)
        else:
            index = np.arange(self.num_envs, dtype=np.int64)[sel]
            w = self._worlds
            self._run(measure_rows, model, w["paths"], w["references"], index, *args)
        self._kp[sel], self._rot[sel], self._ref_kp[sel] = (out.key_points, out.tip_rotation,
                                                            out.reference_key_points)
        self._obs[sel] = out.obs
        self._tip_error[sel], self._foot_arc[sel] = res.tip_error, res.foot_arc
        self._ref_err[sel], self._max_dev[sel] = res.reference_tip_error, res.body_deviation
        self._mean_dev[sel], self._slack[sel] = res.mean_body_deviation, res.cable_slack
        self._progress[sel] = res.progress

    def _observation(self, rows: np.ndarray) -> np.ndarray:
        """The observations of the envs ``rows`` (measured by :meth:`_measure`)."""
        return self._obs[rows]

    def _info(self, rows, terms, clipped, limit_hits, success) -> dict[str, Any]:
        """Gymnasium's vector info: one ``(num_envs,)`` array per key of the single env's
        ``info``, each with its all-true ``_key`` mask."""
        N = rows.size
        values = {
            "tip_error": self._tip_error[rows], "reference_tip_error": self._ref_err[rows],
            "progress": self._progress[rows], "collision": np.zeros(N, dtype=bool),
            "clearance": np.full(N, self.env.clearance_radius), "feed": self._feed[rows],
            "body_deviation": self._max_dev[rows], "action_clipped": clipped,
            "limit_clipped": limit_hits, "diverged": np.zeros(N, dtype=bool),
            "is_success": success, "tip_position": self._kp[rows, -1].copy(),
        }
        if self._path_index is not None:  # a set of paths: each arm's path index
            values["path_index"] = self._path_index[rows]
        values.update({k: np.asarray(v, dtype=np.float64) for k, v in terms.items()})
        info: dict[str, Any] = {}
        mask = np.ones(N, dtype=bool)
        for key, value in values.items():
            info[key] = value
            info[f"_{key}"] = mask
        return info

    def _autoreset(self, done: np.ndarray, obs: np.ndarray, info: dict) -> dict:
        """``SAME_STEP`` autoreset of the envs ``done``: their final observation and info
        into ``info["final_obs"]`` / ``info["final_info"]``, then their state, observation
        and info are those of a fresh episode."""
        N = self.num_envs
        final_obs = np.full(N, None, dtype=object)
        for i in done.tolist():
            final_obs[i] = obs[i].copy()
        mask = np.zeros(N, dtype=bool)
        mask[done] = True
        final_info = {}
        for key, value in info.items():
            if key.startswith("_"):
                final_info[key] = mask
            else:
                arr = np.zeros_like(value)
                arr[done] = value[done]
                final_info[key] = arr
        # fresh episodes (random paths: each arm's next world, from its own generator)
        if self._worlds is not None:
            for i in done.tolist():
                self._next_world(self._arms[i])
            self._load_worlds(done.tolist())
        self._feed[done] = 0.0
        self._q[done] = 0.0
        self._qdot[done] = 0.0
        self._foot_arc[done] = 0.0
        self._steps[done] = 0
        self._n_rec[done] = 1
        self._rec_feed[done] = 0.0
        self._rec_angles[done] = 0.0
        self._measure(done)
        obs[done] = self._observation(done)
        zero = {k: np.zeros(done.size) for k in REWARD_NAMES}
        fresh = self._info(done, zero, np.zeros(done.size, dtype=np.int64),
                           np.zeros(done.size, dtype=np.int64), np.zeros(done.size, dtype=bool))
        for key, value in fresh.items():
            if not key.startswith("_"):
                info[key][done] = value
        info["final_obs"], info["_final_obs"] = final_obs, mask
        info["final_info"], info["_final_info"] = final_info, mask
        return info


@njit(cache=True)
def command_rows(action, feed0, q_prev, limits, rec_feeds, rec_angles, rec_n, feed,
                 action_sq, q_out, counts):
    """:func:`~cdslm_gym.envs.step_kernels.command_many` with each row's own
    :class:`~cdslm_gym.envs.step_kernels.CommandLimits` (``limits[i]``, a typed list):
    the arms of random paths."""
    for i in range(feed0.size):
        feed[i], action_sq[i] = step_kernels.command(
            action[i], feed0[i], q_prev[i], limits[i], rec_feeds[i], rec_angles[i],
            rec_n[i], q_out[i], counts[i])


@njit(cache=True)
def measure_rows(model, paths, refs, index, consts, feed, q_term, qdot, foot_hint,
                 clear_tip, clear_body, out, res):
    """:func:`~cdslm_gym.envs.step_kernels.measure_many` with each row's own path and
    reference arrays: row i is arm ``index[i]``, whose arrays are ``paths[index[i]]`` and
    ``refs[index[i]]`` (typed lists)."""
    for i in range(feed.size):
        step_kernels.measure_row(i, model, paths[index[i]], refs[index[i]], consts, feed,
                                 q_term, qdot, foot_hint, clear_tip, clear_body, out, res)

def sb3_vec_env(venv: VectorEnv):
    """A Stable-Baselines3 ``VecEnv`` over a Gymnasium vector env with ``SAME_STEP``
    autoreset (e.g. :class:`TipFollowVectorEnv`): SB3's conventions (done = terminated or
    truncated, ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]``, a
    list of per-env info dicts)."""
    from stable_baselines3.common.vec_env import VecEnv

    class _SB3VecEnv(VecEnv):
        def __init__(self, venv):
            mode = venv.metadata.get("autoreset_mode")
            if mode != AutoresetMode.SAME_STEP:
                raise ValueError(f"venv must autoreset in SAME_STEP mode, got {mode!r}")
            self.venv = venv
            super().__init__(venv.num_envs, venv.single_observation_space,
                             venv.single_action_space)
            self._actions = None
            self._seed = None

        def reset(self):
            obs, _ = self.venv.reset(seed=self._seed)
            self._seed = None
            return obs

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            if hasattr(self.venv, "step_sb3"):  # the per-env infos without the batched dict
                obs, rew, term, trunc, infos = self.venv.step_sb3(self._actions)
                return obs, rew.astype(np.float32), term | trunc, infos
            obs, rew, term, trunc, info = self.venv.step(self._actions)
            dones = term | trunc
            infos = []
            keys = [k for k in info if not k.startswith("_") and k not in
                    ("final_obs", "final_info")]
            final = info.get("final_info", {})
            for i in range(self.num_envs):
                if dones[i]:
                    d = {k: _item_at(final[k], i) for k in keys if k in final}
                    d["terminal_observation"] = info["final_obs"][i]
                    d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                else:
                    d = {k: _item_at(info[k], i) for k in keys}
                infos.append(d)
            return obs, rew.astype(np.float32), dones, infos

        def close(self):
            self.venv.close()

        def seed(self, seed=None):
            self._seed = seed
            return [seed] * self.num_envs

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            result = getattr(self.venv, method_name)(*args, **kwargs)
            return [result] * len(self._get_indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

    return _SB3VecEnv(venv)


def _item(value):
    return value.item() if isinstance(value, np.generic) else value


def _item_at(value, i: int):
    """Env ``i``'s entry of a batched info value: a batched array's, or a nested info dict
    (e.g. the tensioned drive's ``drive_limits``) key by key without its ``_`` masks."""
    if isinstance(value, dict):
        return {k: _item_at(v, i) for k, v in value.items() if not k.startswith("_")}
    return _item(value[i])
