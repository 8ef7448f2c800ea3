"""``cdslm_gym/ObstacleCourse-v0``: follow a path through a confined scene generated from
the seed (:func:`~cdslm_gym.courses.make_obstacle_course`), designed around the exact
baseline's body in this env's physics (:meth:`ObstacleCourse.baseline_states`)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections import OrderedDict
from dataclasses import replace

import numpy as np
from gymnasium.utils import EzPickle

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.courses.cache import CourseCache, model_key
from cdslm_gym.envs.base import CDSLMEnv
from cdslm_gym.envs.baseline import baseline_action, baseline_follower
from cdslm_gym.envs.config import (
    PHYSICS_VERSIONS,
    ActionConfig,
    ObservationConfig,
    PhysicsConfig,
    check_bool,
    document_versions,
)
from cdslm_gym.envs.physics import Physics
from cdslm_gym.envs.task import PathTask, register
from cdslm_gym.sim.distance import GEOMETRY_FIELDS
from cdslm_gym.tipfollow import ReferenceTable

__all__ = ["ObstacleCourse", "ObstacleCourseEnv", "CourseBuilder", "DEFAULT_COURSE_MEMORY"]

#: Courses (with their MuJoCo models) an env with an on-disk course cache keeps in memory,
#: the most recently used, unless ``course_memory`` says otherwise.
DEFAULT_COURSE_MEMORY = 64


#: ``course_build``: when the pool's missing cached courses are built: all of them at the
#: first reset, in ``course_workers`` processes, before the episode starts
#: (``"first_reset"``), or by those processes in the background while the env runs, each
#: course the env needs first built on the spot (``"background"``).
COURSE_BUILDS = ("first_reset", "background")


def _check_cache_dir(course_cache):
    """``course_cache`` as a folder (str) or None: False / None off, True the default
    folder (:func:`~cdslm_gym.courses.cache.default_cache_dir`), a str or path-like that
    folder."""
    from cdslm_gym.courses.cache import default_cache_dir

    if course_cache is None or course_cache is False:
        return None
    if course_cache is True:
        return str(default_cache_dir())
    if isinstance(course_cache, bool | np.bool_):
        return str(default_cache_dir()) if course_cache else None
    if not isinstance(course_cache, str | os.PathLike):
        raise TypeError(f"course_cache must be a bool, a folder (str or path-like) or None, "
                        f"got {type(course_cache).__name__} ({course_cache!r})")
    if not str(course_cache):
        raise ValueError("course_cache must be a folder name, True or False, got ''")
    return os.fspath(course_cache)


class CourseBuilder:
    """Makes the courses of an :class:`ObstacleCourse` (picklable: the on-disk cache's
    worker processes run it): ``make(rng)`` is
    :func:`~cdslm_gym.courses.make_obstacle_course` with the env's robot, kind, clearance
    and, where ``physics`` is given (``course_physics=True``), the exact baseline's states
    in that physics (:meth:`baseline_states`) as ``also_clear``; ``builder(k)`` is
    ``make(numpy.random.default_rng(k))``, pool course k.

    Args:
        robot, kind, clearance: the course's.
        physics, action: the env's physics and action settings the baseline runs with (in
            the ``"mujoco"`` backend whatever the env's), or None (both) for courses around
            the kinematic reference only.
    """

    def __init__(self, robot: RobotConfig, kind: str | None, clearance: float,
                 physics: PhysicsConfig | None, action: ActionConfig | None):
        self.robot, self.kind, self.clearance = robot, kind, clearance
        self.physics = None if physics is None else replace(physics, backend="mujoco")
        # the baseline commands plainly: the same courses (and cache keys) whatever the
        # env's residual settings or command_tube
        self.action = None if action is None else action.plain()
        self._baseline: Physics | None = None

    def key_args(self) -> dict:
        """Every argument that shapes a course besides its index (plain values): the
        kind, clearance, robot, and with the baseline's states the physics settings and
        the action settings the baseline reads (feed step, joint step, retraction, plain
        mode)."""
        act = self.action
        return {"task": "ObstacleCourse", "kind": self.kind, "clearance": self.clearance,
                "robot": self.robot.to_dict(),
                "physics": None if self.physics is None else dataclasses.asdict(self.physics),
                "action": None if act is None else {
                    "feed_step": act.feed_step, "max_joint_step": act.max_joint_step,
                    "allow_retraction": act.allow_retraction, "plain_mode": act.plain_mode}}

    def __getstate__(self):
        return {**self.__dict__, "_baseline": None}  # the physics is made where it runs

    def make(self, rng: np.random.Generator):
        """A course from ``rng``."""
        from cdslm_gym.courses import make_obstacle_course

        return make_obstacle_course(
            rng, robot=self.robot, kind=self.kind, clearance=self.clearance,
            also_clear=None if self.physics is None else self.baseline_states)

    def __call__(self, index: int):
        return self.make(np.random.default_rng(index))

    def baseline_states(self, path: Path, reference: ReferenceTable,
                        max_feed: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ObstacleCourse.baseline_states`."""
        if self.physics is None:
            raise ValueError("baseline_states needs the physics settings (course_physics)")
        p = self._baseline
        if p is None:
            # the observation settings do not move the arm: the defaults
            p = self._baseline = Physics(self.robot, self.physics, self.action,
                                         ObservationConfig())
        p.load(path, None, max_feed, reference)
        follower = baseline_follower(p)  # YardstickPolicy(env)'s: the same angles
        limit = 100 * math.ceil(p.max_feed / p.action.feed_step) + 10
        q = p.states_of(lambda phys: baseline_action(phys, follower), limit)
        ix = p.sim.index
        return q[:, ix.feed_qpos], q[:, ix.joint_qpos]

    def close(self) -> None:
        if self._baseline is not None:
            self._baseline.close()
            self._baseline = None


class ObstacleCourse(PathTask):
    """The path-following task through a course per episode: a new one per reset, or one
    of a fixed pool of ``num_courses``, kept in memory or in an on-disk cache
    (``course_cache``; see :class:`ObstacleCourseEnv`)."""

    def __init__(self, env, *, course_kind: str | None = None, course_clearance: float = 0.01,
                 course_physics: bool = True, num_courses: int | None = None,
                 start_course: int = 0, course_cache=False, course_workers: int | None = None,
                 course_memory: int | None = None, course_progress: bool = True,
                 course_build: str = "first_reset", course_reuse: float = 1.0, **kwargs):
        super().__init__(env, **kwargs)
        self.course_physics = check_bool("course_physics", course_physics)
        from cdslm_gym.courses import COURSE_KINDS

        if course_kind is not None and course_kind not in COURSE_KINDS:
            raise ValueError(f"course_kind must be one of {COURSE_KINDS} or None, got "
                             f"{course_kind!r}")
        self.course_kind = course_kind
        self.course_clearance = check_real("course_clearance", course_clearance, low=0.0,
                                           high=0.1, low_open=True)
        self.num_courses = None if num_courses is None else check_int(
            "num_courses", num_courses, low=1, high=1_000_000)
        self.start_course = check_int("start_course", start_course, low=0)
        self.course_progress = check_bool("course_progress", course_progress)
        self.course_cache = _check_cache_dir(course_cache)
        if self.course_cache is not None and self.num_courses is None:
            raise ValueError(f"course_cache={course_cache!r} needs a pool of courses: pass "
                             f"num_courses= (a new course at every reset is drawn from the "
                             f"env's generator and never met again)")
        for name, value, high in (("course_workers", course_workers, 1024),
                                  ("course_memory", course_memory, 1_000_000)):
            if value is not None:
                if self.course_cache is None:
                    raise ValueError(f"{name}={value!r} has no effect without course_cache: "
                                     f"pass course_cache=True (or a folder) or leave it "
                                     f"None")
                check_int(name, value, low=1, high=high)
        self.course_workers = course_workers
        self.course_reuse = check_real("course_reuse", course_reuse, low=1.0,
                                       high=1_000_000.0)
        if self.course_reuse != 1.0 and self.num_courses is None:
            raise ValueError(f"course_reuse={course_reuse!r} needs a pool of courses: pass "
                             f"num_courses= (a new course at every reset is never replayed)")
        if course_build not in COURSE_BUILDS:
            raise ValueError(f"course_build must be one of {COURSE_BUILDS}, got "
                             f"{course_build!r}")
        if course_build != "first_reset" and self.course_cache is None:
            raise ValueError(f"course_build={course_build!r} has no effect without "
                             "course_cache: pass course_cache=True (or a folder)")
        self.course_build = course_build
        self.background = None  # course_build="background": the BackgroundBuild
        self.course_memory = None if self.course_cache is None else (
            min(self.num_courses, DEFAULT_COURSE_MEMORY if course_memory is None
                else course_memory))
        self.courses: OrderedDict[int, object] = OrderedDict()
        # course_reuse: the courses a reset may replay, and the generator they were drawn by
        self._window: OrderedDict[int, None] = OrderedDict()
        self._window_rng = None
        self.course = None
        self.course_index: int | None = None
        self._builder = CourseBuilder(env.robot, course_kind, self.course_clearance,
                                      env.physics_config if self.course_physics else None,
                                      env.action_config if self.course_physics else None)
        self._cache = None if self.course_cache is None else CourseCache(
            self._builder.key_args(), self._builder, robot=env.robot,
            directory=self.course_cache)
        self._ensured = False
        self._model_key: str | None = None  # the env's physics' models' key in the cache

    @property
    def uses_physics_model(self) -> bool:
        """Whether the course is designed in the physics model (``course_physics``): its
        water, current and drive then matter in the kinematic backend too."""
        return self.course_physics

    @property
    def cache_size(self) -> int:
        """Scenes whose models the physics keeps: the pool (or ``course_memory`` of it,
        with an on-disk cache), or one."""
        if self.num_courses is None:
            return 1
        return self.num_courses if self.course_memory is None else self.course_memory

    @property
    def disk_cache(self) -> CourseCache | None:
        """The on-disk :class:`~cdslm_gym.courses.cache.CourseCache` of the pool (None
        without ``course_cache``)."""
        return self._cache

    def course_indices(self) -> range:
        """The pool's course indices, ``start_course .. start_course + num_courses - 1``."""
        if self.num_courses is None:
            raise ValueError("course_indices needs a pool: num_courses is None")
        return range(self.start_course, self.start_course + self.num_courses)

    def ensure_courses(self, *, workers: int | None = None, quiet: bool | None = None,
                       verify: bool = False):
        """Build the pool's missing entries of the on-disk cache (``verify``: also check
        every entry and rebuild stale or corrupted ones) in ``workers`` processes
        (default ``course_workers``, else ``os.cpu_count()``); the
        :class:`~cdslm_gym.courses.cache.BuildReport`. Called at the first reset."""
        if self._cache is None:
            raise ValueError("ensure_courses needs course_cache (an on-disk cache)")
        report = self._cache.ensure(
            self.course_indices(), workers=self.course_workers if workers is None else workers,
            quiet=(not self.course_progress) if quiet is None else quiet, verify=verify)
        self._ensured = True
        return report

    def model_key(self) -> str:
        """The key under which the cache keeps this env's compiled models
        (:func:`~cdslm_gym.courses.cache.model_key` of its physics' :meth:`model_settings
        <cdslm_gym.envs.physics.Physics.model_settings>`; the settings never change)."""
        if self._model_key is None:
            self._model_key = model_key(self.env.physics.model_settings())
        return self._model_key

    def ensure_models(self, *, quiet: bool | None = None, verify: bool = False
                      ) -> tuple[int, int]:
        """Store in the on-disk cache the compiled model of every course of the pool for
        this env's physics (:meth:`Physics.model_settings
        <cdslm_gym.envs.physics.Physics.model_settings>`: backend, water, drive, solver),
        as the env stores each one at its first use; those already stored are kept
        (``verify``: read and checked, else counted by their files). Returns ``(compiled,
        kept)``."""
        if self._cache is None:
            raise ValueError("ensure_models needs course_cache (an on-disk cache)")
        from tqdm.auto import tqdm

        physics, cache = self.env.physics, self._cache
        key = self.model_key()
        compiled = kept = 0
        quiet = (not self.course_progress) if quiet is None else quiet
        for k in tqdm(self.course_indices(), desc=f"compiling {physics.backend} models",
                      unit="model", disable=quiet):
            held = cache.read_model(k, key) is not None if verify else \
                cache.model_path(k, key).is_file()
            if held:
                kept += 1
                continue
            scene = cache.get(k).scene
            model = physics.compile_model(scene)
            cache.store_model(k, key, model, physics.query_geometry(model, scene))
            compiled += 1
        return compiled, kept

    def initialize_episode(self, physics, rng: np.random.Generator) -> None:
        """The next course loaded; with an on-disk cache its compiled model too, read
        from the cache where one was stored for this physics' model settings, else
        compiled and stored there (a reset that meets a course not in memory then skips
        MuJoCo's compiler)."""
        path, scene, max_feed, reference = self.make_world(rng)
        model = key = distance = None
        if self._cache is not None and not physics.holds(scene):
            key = self.model_key()
            model, distance = self._cache.read_model(self.course_index, key, derived=True)
            if model is not None and set(distance) != set(GEOMETRY_FIELDS):
                distance = None  # (made again at load, and stored with the model)
        physics.load(path, scene, max_feed, reference, model=model, distance=distance)
        if key is not None and (model is None or distance is None):
            # compiled here, or its clearance query made here: kept for the next miss
            with contextlib.suppress(OSError):
                self._cache.store_model(self.course_index, key, physics.sim.model,
                                        physics.distance_geometry())

    def make_world(self, rng: np.random.Generator):
        if self.num_courses is None:
            self.course = self._builder.make(rng)
            self.course_index = None
        else:
            k = self._draw_index(rng)
            self.course, self.course_index = self._pool_course(k), k
        c = self.course
        return c.path, c.scene, c.max_feed, self._course_reference(c.path, c.max_feed)

    def _draw_index(self, rng: np.random.Generator) -> int:
        """The next episode's pool index: uniform over the pool; with ``course_reuse`` R > 1
        one of the courses in memory drawn since the env was last seeded (uniform among
        them) with probability 1 - 1/R, so that each course is played R episodes on
        average and a reset reads a course from the disk cache 1/R of the time. A reset
        with a seed forgets the courses drawn before (``rng`` is then a new generator), so
        that it plays the same episodes in any env. R = 1 draws nothing more from
        ``rng``."""
        if self.course_reuse == 1.0:
            return self.start_course + int(rng.integers(self.num_courses))
        window = self._window
        if rng is not self._window_rng:  # a reset with a seed: the episodes start afresh
            window.clear()
            self._window_rng = rng
        if window and rng.random() >= 1.0 / self.course_reuse:
            keys = list(window)
            k = keys[int(rng.integers(len(keys)))]
        else:
            k = self.start_course + int(rng.integers(self.num_courses))
        # the courses drawn since the seeding, last used last: those in memory
        window[k] = None
        window.move_to_end(k)
        while len(window) > self.cache_size:
            window.popitem(last=False)
        return k

    def _pool_course(self, k: int):
        """Course ``k`` of the pool: in memory, else read from the disk cache (built there
        if missing) and kept among the last ``course_memory``, else built and kept."""
        courses = self.courses
        course = courses.get(k)
        if course is not None:
            courses.move_to_end(k)
            return course
        if self._cache is None:
            course = courses[k] = self._builder.make(np.random.default_rng(k))
            return course
        if not self._ensured:
            if self.course_build == "background":  # go on at once, workers fill the set
                self.background = self._cache.build_in_background(
                    self.course_indices(), workers=self.course_workers)
                self._ensured = True
            else:
                self.ensure_courses()
        if self.background is not None:
            self.background.claim(k)  # its queued build taken back, or its running one awaited
        course = courses[k] = self._cache.get(k)
        while len(courses) > self.course_memory:
            courses.popitem(last=False)
        return course

    def _course_reference(self, path: Path, max_feed: float) -> ReferenceTable | None:
        """The course's own table (the follower that designed and checked it), where it is
        the one the physics would build: same path, max_feed and grid. The course's
        follower reached ``max_feed``, so the path's feed limit is no lower."""
        c, robot = self.course, self.env.robot
        table = c.reference_table
        if table is None or table.path is not path or max_feed != c.max_feed:
            return None
        m = max(1, int(round(robot.link_length / self.env.reference_resolution)))
        if table.robot != robot or table.spacing != robot.link_length / m or \
                table.max_feed != max_feed:
            return None
        return table

    def baseline_states(self, path: Path, reference: ReferenceTable,
                        max_feed: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact baseline's states in this env's physics, along ``path`` to
        ``max_feed`` (m) with no obstacles: ``(feeds (M,) m, joint angles (M, 2n) rad)``,
        the start and then every MuJoCo step (``CDSLMSim.trajectory``).

        The baseline is :class:`~cdslm_gym.envs.baseline.YardstickPolicy`'s exact one
        (:func:`~cdslm_gym.envs.baseline.baseline_action` of a fresh exact follower),
        stepped on a second physics of the ``"mujoco"`` backend with this env's physics
        and action settings (kept). ``reference`` is the reward reference of that run.
        Where no robot geom comes near an obstacle MuJoCo makes no contact with it, so the
        same baseline with the course's obstacles passes through the same states: this is
        what :func:`~cdslm_gym.courses.make_obstacle_course` designs the course around
        (``also_clear``).

        Raises:
            ValueError: the physics diverged, or the baseline did not reach ``max_feed``.
        """
        return self._builder.baseline_states(path, reference, max_feed)

    def close(self) -> None:
        if self.background is not None:
            self.background.close()
        self._builder.close()


@document_versions("v1's courses are designed around the exact baseline in v1's physics.")
class ObstacleCourseEnv(CDSLMEnv):
    """``cdslm_gym/ObstacleCourse-v0``: a reference path through a confined scene (a pipe
    bend, plates with holes, or a cylinder forest) generated from the seed, with a tube
    around the reference body kept free of obstacles (``clearance`` m). See
    :class:`~cdslm_gym.envs.CDSLMEnv` for spaces, rewards and arguments.

    The tube is around two bodies: the kinematic reference, and the exact baseline's body
    in this env's physics (``course_physics=True``, the default), which the paper's pair
    drive lets sag off the reference through joint backlash (a key point up to 136 mm off
    it, over 20 new courses). Each course is designed around both
    (:meth:`baseline_states`), and MuJoCo checks both, so the exact baseline clears every
    course in both backends, and both backends see the same course for the same seed and
    arguments. The physics settings it uses are this env's (water, current, drive,
    command_chain, feed_step, max_joint_step), in either backend. With
    ``course_physics=False`` the tube is around the kinematic reference only (a fresh
    course is then made in about half the time), and in the physics with the pair drive
    the baseline collides on most new courses (19 of 20 measured).

    ## Course Arguments

    | argument | default | meaning |
    |----------|---------|---------|
    | course_kind | None | drawn from the seed, or ``"pipe"``, ``"plates"``, ``"forest"`` |
    | course_clearance | 0.01 | m, the tube kept free around the bodies, (0, 0.1] |
    | course_physics | True | design around the exact baseline's body in this physics too |
    | num_courses | None | None: a new course at every reset; N: a fixed pool of N |
    | start_course | 0 | the pool's first course index, >= 0 |
    | course_cache | False | True or a folder: the pool's courses on disk (below) |
    | course_workers | None | processes that build missing cached courses (``os.cpu_count()``) |
    | course_memory | None | courses kept in memory with their models (64) |
    | course_progress | True | a progress bar while cached courses are built |
    | course_build | "first_reset" | ``"background"``: missing cached courses built as it runs |
    | course_reuse | 1.0 | episodes each pool course is played on average, [1, 1e6] (below) |

    ``num_courses=None`` draws a new course at every reset; an int N trains on a fixed set
    instead, as Procgen's ``num_levels``: each reset picks course ``k = start_course + j``,
    j uniform in [0, N) from the env's generator, course k being
    ``make_obstacle_course(numpy.random.default_rng(k), ...)`` (the same k, the same course
    in any env with the same arguments), generated once and kept with its MuJoCo model.
    Evaluate on unseen courses with another ``start_course``.

    ## Course Cache
    Without ``course_cache`` the pool lives in memory (each course built at its first
    reset, about 0.1-0.2 s, and kept with its MuJoCo model: fine for hundreds of courses).
    With ``course_cache=True`` (the folder ``$CDSLM_GYM_CACHE``, else
    ``~/.cache/cdslm_gym/courses``) or ``course_cache="some/folder"``, each course of the
    pool is built once and stored on disk (:mod:`cdslm_gym.courses.cache`), in a set keyed
    by every argument that shapes it (kind, clearance, robot, and with ``course_physics``
    the physics and action settings the baseline runs with) and the cache's format
    version; at the first reset the pool's missing courses are built in ``course_workers``
    processes with a progress bar, and each reset reads its course from disk unless it is
    among the last ``course_memory`` used (kept in memory with its model). A stale or
    corrupted entry is detected by its checksum and header, rebuilt and replaced (with a
    warning), never used. The episodes are the same to the bit as without the cache.
    Prebuild a set, e.g. 10,000 courses, with ``cdslm-gym courses build --num-courses
    10000`` (the same arguments as the env's). Training with ``num_courses=10000,
    course_cache=True`` then needs neither the build time nor the memory of 10,000 models.
    Each course's compiled MuJoCo model is stored beside it for this env's physics and
    backend at its first use (or ahead by ``courses build``), so that a later reset that
    meets the course outside memory skips MuJoCo's compiler.

    With ``course_build="background"`` the first reset does not wait for the set: the
    ``course_workers`` processes build the missing courses while the env runs
    (``env.unwrapped.task.background``: ``built`` of ``total``), and a reset that meets a
    course not built yet builds it on the spot (taking it from the workers' queue; one a
    worker is building is waited for). The episodes are the same as with
    ``"first_reset"``; the workers share the machine with the env until the set is
    complete.

    ## Course Reuse
    A course read from the disk costs about 10 ms (its entry, its model, its simulator),
    against 0.2 ms for one in memory: with 10,000 courses nearly every reset reads one,
    and short episodes then run at a third (kinematic) to two thirds (mujoco) of a small
    pool's rate. ``course_reuse=R`` (R > 1) makes a reset replay one of the courses in
    memory (uniform among the last ``course_memory`` used; every course built so far
    without a cache) with probability 1 - 1/R, else draw from the whole pool as above.
    Each course is then played R episodes on average, a shuffle buffer of
    ``course_memory`` courses over the set, and a reset reads from the disk 1/R of the
    time; with R = 64 a 10,000-course set runs at 0.91-1.01x a 4-course pool's rate
    (0.76-0.91x with R = 16; docs/results.md). What R costs: consecutive episodes of one
    env are less independent (a course stays in memory for about ``course_memory`` x R
    resets), and a run of E episodes reads about E / R distinct courses (R = 64 and
    125-step episodes: about 125 courses a million steps), so a short run sees a small
    part of the set, not all of it; across a batch of arms each arm keeps its own
    memory. A reset with a seed forgets the courses drawn before,
    so that it plays the same episodes in a new env and in a used one. The default, 1,
    draws every episode's course from the whole pool (the same episodes as before this
    option).
    """

    task_class = ObstacleCourse

    def __init__(self, *, course_kind: str | None = None, course_clearance: float = 0.01,
                 course_physics: bool = True, num_courses: int | None = None,
                 start_course: int = 0, course_cache=False, course_workers: int | None = None,
                 course_memory: int | None = None, course_progress: bool = True,
                 course_build: str = "first_reset", course_reuse: float = 1.0, **kwargs):
        _refuse_path_options(kwargs)
        task_kwargs = dict(course_kind=course_kind, course_clearance=course_clearance,
                           course_physics=course_physics, num_courses=num_courses,
                           start_course=start_course, course_cache=course_cache,
                           course_workers=course_workers, course_memory=course_memory,
                           course_progress=course_progress, course_build=course_build,
                           course_reuse=course_reuse)
        super().__init__(task_kwargs=task_kwargs, **kwargs)
        EzPickle.__init__(self, **task_kwargs, **kwargs)

    @property
    def course(self):
        """The current course (:class:`~cdslm_gym.courses.ObstacleCourse`)."""
        return self.task.course

    @property
    def course_index(self) -> int | None:
        """The pool index of the current course (None without a pool)."""
        return self.task.course_index

    def baseline_states(self, path: Path, reference: ReferenceTable,
                        max_feed: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ObstacleCourse.baseline_states`."""
        return self.task.baseline_states(path, reference, max_feed)



def _refuse_path_options(kwargs: dict) -> None:
    """The path options a course sets itself: ``path`` and ``max_feed`` (None or left
    out) and ``random_path`` (True, a new course per reset, or left out) pass; any other
    value has no effect and raises ValueError (``random_path`` a non-bool: TypeError)."""
    random_path = check_bool("random_path", kwargs.setdefault("random_path", True))
    if not random_path:
        raise ValueError("random_path=False has no effect with ObstacleCourse: each course "
                         "draws its own path; for a fixed set of courses pass num_courses=")
    for key in ("path", "max_feed"):
        if kwargs.get(key) is not None:
            raise ValueError(f"{key}={kwargs[key]!r} has no effect with ObstacleCourse: "
                             f"each course sets its own path and max feed")


def _task_setting(name: str) -> property:
    return property(lambda env: getattr(env.task, name),
                    doc=f"The task's ``{name}`` (:class:`ObstacleCourse`).")


for _name in ("course_kind", "course_clearance", "course_physics", "num_courses",
              "start_course", "courses", "course_cache", "course_memory", "course_reuse",
              "disk_cache"):
    setattr(ObstacleCourseEnv, _name, _task_setting(_name))

for _version, _physics in PHYSICS_VERSIONS.items():  # v0, v1: cdslm_gym.envs.config
    register(f"cdslm_gym/ObstacleCourse-{_version}",
             "cdslm_gym.envs.tasks.obstacle_course:ObstacleCourseEnv", kwargs=dict(_physics),
             backends=("mujoco", "kinematic"), max_episode_steps=400,
             vector_entry_point="cdslm_gym.envs.vector:make_obstacle_course_vector_env")
