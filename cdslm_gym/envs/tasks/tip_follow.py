"""``cdslm_gym/TipFollow-v0``: follow a path (the paper's spiral, Eq. 12, any path, or a
random smooth path per seed) in free water."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from gymnasium.utils import EzPickle

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int
from cdslm_gym.envs.base import CDSLMEnv
from cdslm_gym.envs.config import PHYSICS_VERSIONS
from cdslm_gym.envs.physics import build_reference
from cdslm_gym.envs.suites import RESERVED_SEED_START
from cdslm_gym.envs.task import PathTask, register
from cdslm_gym.tipfollow import ReferenceTable

__all__ = ["TipFollow", "TipFollowEnv", "PathSet", "path_set"]


class PathSet:
    """A set of random smooth paths, each drawn once and kept with its reference: path
    ``k`` is :func:`~cdslm_gym.courses.random_smooth_path` of
    ``numpy.random.default_rng(k)`` for ``robot`` (drawn for its default feeds, as a fresh
    random path is), and its reference the exact tip-following's
    :class:`~cdslm_gym.tipfollow.ReferenceTable` up to the episode's ``max_feed`` at
    ``resolution`` (what a fresh random path's reset builds, about 30 ms per path).

    The most recently used ``memory`` paths are kept (about 1.7 MB each: the spline's
    tables, the reference and the step's path tables); a path let go is drawn again, the
    same to the bit, when it is met again. The envs of one process share one set per
    robot, max feed and resolution (:func:`path_set`), so that the arms of a batch build
    each path once."""

    def __init__(self, robot: RobotConfig, max_feed: float, resolution: float, memory: int,
                 options: dict | None = None):
        self.robot, self.max_feed, self.resolution = robot, float(max_feed), float(resolution)
        self.options = dict(options or {})  # random_smooth_path's shape arguments
        self.memory = int(memory)
        self._worlds: OrderedDict = OrderedDict()  # k -> (path, reference), last used last
        self.built = 0  # paths drawn (again) so far

    def world(self, k: int) -> tuple:
        """``(path, reference)`` of path ``k`` (an int >= 0)."""
        held = self._worlds.get(k)
        if held is not None:
            self._worlds.move_to_end(k)
            return held
        from cdslm_gym.courses import random_smooth_path

        path = random_smooth_path(np.random.default_rng(k), robot=self.robot, **self.options)
        ref = build_reference(path, self.robot, self.max_feed, self.resolution)
        # the same tables without the follower's solved records (1.2 MB of the 3 a path
        # would keep): its fresh follower solves on demand what is asked of it later
        ref = ReferenceTable.from_arrays(path, self.robot, max_feed=ref.max_feed,
                                         spacing=ref.spacing, feeds=ref.feeds,
                                         joint_angles=ref.joint_angles,
                                         key_points=ref.key_points, tip_arcs=ref.tip_arcs)
        held = self._worlds[k] = (path, ref)
        self.built += 1
        while len(self._worlds) > self.memory:
            self._worlds.popitem(last=False)
        return held

    def __len__(self) -> int:
        return len(self._worlds)


_PATH_SETS: dict = {}


def path_set(robot: RobotConfig, max_feed: float, resolution: float, memory: int,
             options: dict | None = None) -> PathSet:
    """The process's :class:`PathSet` for these arguments (``options``: the paths' shape
    arguments, :func:`~cdslm_gym.courses.paths.check_path_options`'s), made at the first
    call; a later call that asks for more ``memory`` raises the set's to it."""
    options = dict(options or {})
    key = (robot, float(max_feed), float(resolution), tuple(sorted(options.items())))
    held = _PATH_SETS.get(key)
    if held is None:
        held = _PATH_SETS[key] = PathSet(robot, max_feed, resolution, memory, options)
    held.memory = max(held.memory, int(memory))
    return held


class TipFollow(PathTask):
    """The path-following task in free water: the env's ``path`` (default the paper's
    spiral), or with ``random_path`` a random smooth path drawn from the seed, which is
    drawn to serve feeds up to ``0.75 n L`` (:func:`~cdslm_gym.courses.random_smooth_path`'s
    default): that is the episode's max feed unless ``max_feed`` is given. With
    ``num_paths`` the random path is path ``start_path + j`` of a fixed set
    (:class:`PathSet`), j uniform in [0, num_paths) from the env's generator.
    ``path_options`` sets the random paths' shape (:func:`random_smooth_path`'s walk and
    check arguments, :data:`~cdslm_gym.courses.paths.PATH_OPTIONS`)."""

    def __init__(self, env, *, num_paths: int | None = None, start_path: int = 0,
                 path_memory: int | None = None, path_options=None, **kwargs):
        super().__init__(env, **kwargs)
        from cdslm_gym.courses.paths import check_path_options

        self.path_options = check_path_options(path_options, env.robot)
        if self.path_options and not self.random_path:
            raise ValueError(f"path_options={path_options!r} needs random_path=True: they "
                             "shape the random paths, not a fixed one")
        self.num_paths = None if num_paths is None else check_int(
            "num_paths", num_paths, low=1, high=1_000_000)
        self.start_path = check_int("start_path", start_path, low=0)
        self.path_memory = None if path_memory is None else check_int(
            "path_memory", path_memory, low=1, high=1_000_000)
        self.path_index: int | None = None
        self.paths: PathSet | None = None
        if self.num_paths is None:
            for name, value, default in (("start_path", start_path, 0),
                                         ("path_memory", path_memory, None)):
                if value != default:
                    raise ValueError(f"{name}={value!r} has no effect without a path set: "
                                     "pass num_paths= (with random_path=True)")
            return
        if not self.random_path:
            raise ValueError(f"num_paths={num_paths!r} needs random_path=True: a set of "
                             "random paths replaces the fixed path")
        stop = self.start_path + self.num_paths
        if stop > RESERVED_SEED_START:
            raise ValueError(f"the path set start_path + num_paths = {stop} reaches the seeds "
                             f"reserved for evaluation (from {RESERVED_SEED_START}): keep "
                             f"start_path + num_paths <= {RESERVED_SEED_START}")
        from cdslm_gym.courses.paths import course_max_feed

        self._set_max_feed = course_max_feed(self.max_feed, env.robot)
        memory = self.num_paths if self.path_memory is None else self.path_memory
        self.paths = path_set(env.robot, self._set_max_feed, env.reference_resolution, memory,
                              self.path_options)

    @property
    def path_indices(self) -> range:
        """The set's path indices, ``start_path .. start_path + num_paths - 1``."""
        if self.num_paths is None:
            raise ValueError("path_indices needs a path set: num_paths is None")
        return range(self.start_path, self.start_path + self.num_paths)

    def ensure_paths(self) -> int:
        """Draw every path of the set not yet in memory (up to the set's ``memory``);
        returns how many were drawn."""
        before = self.paths.built
        for k in self.path_indices[:self.paths.memory]:
            self.paths.world(k)
        return self.paths.built - before

    def make_world(self, rng: np.random.Generator):
        max_feed = self.max_feed
        if self.paths is not None:
            k = self.start_path + int(rng.integers(self.num_paths))
            path, reference = self.paths.world(k)
            self.path_index = k
            return path, None, self._set_max_feed, reference
        if self.random_path:
            from cdslm_gym.courses import random_smooth_path
            from cdslm_gym.courses.paths import course_max_feed

            path = random_smooth_path(rng, robot=self.env.robot, **self.path_options)
            if max_feed is None:  # the feeds the path was drawn (and checked) for
                max_feed = course_max_feed(None, self.env.robot)
        else:
            path = self.fixed_path
        return path, None, max_feed, None

    def extra_info(self, physics) -> dict:
        info = super().extra_info(physics)
        if self.paths is not None:
            info["path_index"] = self.path_index
        return info


class TipFollowEnv(CDSLMEnv):
    """``cdslm_gym/TipFollow-v0``: follow a reference path (default the paper's spiral,
    Eq. 12; or any ``path=``, waypoints, or ``random_path=True``) in free water. See
    :class:`~cdslm_gym.envs.CDSLMEnv` for spaces, rewards, arguments and the Version
    History (v0, v1).

    ## Path Set Arguments

    | argument | default | meaning |
    |----------|---------|---------|
    | num_paths | None | None: a new random path at every reset; N: a fixed set of N |
    | start_path | 0 | the set's first path index, >= 0 |
    | path_memory | None | paths kept in memory (None: all N, about 1.7 MB each) |
    | path_options | None | the random paths' shape: a dict of ``random_smooth_path`` arguments |

    With ``random_path=True, num_paths=N`` each reset picks path ``k = start_path + j``, j
    uniform in [0, N) from the env's generator, path k being
    ``random_smooth_path(numpy.random.default_rng(k), ...)``: drawn and checked once, at
    its first reset, and kept with its reference (:class:`PathSet`; the envs of one
    process, the arms of a batch too, share it), so that a reset that meets a path again
    costs no tip-following (about 30 ms a fresh random path costs). Procgen's
    ``num_levels`` in short. ``info["path_index"]`` is k. The set stays below the seeds
    reserved for evaluation (``start_path + num_paths <= 10_000_000``, else ValueError).

    ``path_options`` (with ``random_path=True``, a set or not) widens or narrows the
    random paths: any of ``length``, ``lead_in``, ``segment``, ``max_turn``,
    ``max_initial_angle``, ``max_heading``, ``max_joint_angle`` of
    :func:`~cdslm_gym.courses.random_smooth_path` (m and rad; its defaults otherwise),
    checked at construction. The default paths start within 35 deg of +x and keep within
    70 deg of it, turning at most 30 deg per 0.1 m; the paper's spiral leaves at 51 deg,
    turns 39 deg in its first 0.1 m and reaches 75 deg: ``{"max_initial_angle": 1.0,
    "max_heading": 1.4, "max_turn": 0.7}`` (57, 80, 40 deg) covers it
    (``configs/tipfollow_residual_v1_wide.yaml``). The held-out suite's random paths keep
    the defaults whatever a training run set.
    """

    task_class = TipFollow

    def __init__(self, path=None, *, num_paths: int | None = None, start_path: int = 0,
                 path_memory: int | None = None, path_options=None, **kwargs):
        task_kwargs = dict(num_paths=num_paths, start_path=start_path,
                           path_memory=path_memory, path_options=path_options)
        super().__init__(path, task_kwargs=task_kwargs, **kwargs)
        EzPickle.__init__(self, path, **task_kwargs, **kwargs)

    @property
    def path_index(self) -> int | None:
        """The set index of the current path (None without a path set)."""
        return self.task.path_index


# max_feed 0.75 m: the paper's Sect. 4 experiment (125 steps of 6 mm).
# the vector entry point batches the kinematic backend (cdslm_gym.envs.vector)
# one id per version of the physics defaults (v0 pair drive at 20 ms, v1 tensioned at 0.16 s)
for _version, _physics in PHYSICS_VERSIONS.items():
    register(f"cdslm_gym/TipFollow-{_version}", "cdslm_gym.envs.tasks.tip_follow:TipFollowEnv",
             backends=("mujoco", "kinematic"),
             vector_entry_point="cdslm_gym.envs.vector:make_vector_env",
             kwargs={"max_feed": 0.75, **_physics}, max_episode_steps=400)
