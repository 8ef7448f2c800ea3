"""``cdslm_gym/ObstacleCourse-v0``: follow a path through a confined scene generated from
the seed (:func:`~cdslm_gym.courses.make_obstacle_course`), designed around the exact
baseline's body in this env's physics (:meth:`ObstacleCourse.baseline_states`)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from gymnasium.utils import EzPickle

from cdslm_gym.core.paths import Path
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.envs.base import CDSLMEnv
from cdslm_gym.envs.baseline import baseline_action, baseline_follower
from cdslm_gym.envs.config import PHYSICS_VERSIONS, check_bool, document_versions
from cdslm_gym.envs.physics import Physics
from cdslm_gym.envs.task import PathTask, register
from cdslm_gym.tipfollow import ReferenceTable

__all__ = ["ObstacleCourse", "ObstacleCourseEnv"]


class ObstacleCourse(PathTask):
    """The path-following task through a course per episode: a new one per reset, or one
    of a fixed pool of ``num_courses`` (see :class:`ObstacleCourseEnv`)."""

    def __init__(self, env, *, course_kind: str | None = None, course_clearance: float = 0.01,
                 course_physics: bool = True, num_courses: int | None = None,
                 start_course: int = 0, **kwargs):
        super().__init__(env, **kwargs)
        self.course_physics = check_bool("course_physics", course_physics)
        self.course_kind = course_kind
        self.course_clearance = check_real("course_clearance", course_clearance, low=0.0,
                                           high=0.1, low_open=True)
        self.num_courses = None if num_courses is None else check_int(
            "num_courses", num_courses, low=1, high=100_000)
        self.start_course = check_int("start_course", start_course, low=0)
        self.courses: dict[int, object] = {}
        self.course = None
        self.course_index: int | None = None
        self._baseline: Physics | None = None

    @property
    def uses_physics_model(self) -> bool:
        """Whether the course is designed in the physics model (``course_physics``): its
        water, current and drive then matter in the kinematic backend too."""
        return self.course_physics

    @property
    def cache_size(self) -> int:
        """Scenes whose models the physics keeps: the pool, or one."""
        return 1 if self.num_courses is None else self.num_courses

    def make_world(self, rng: np.random.Generator):
        from cdslm_gym.courses import make_obstacle_course

        def make(course_rng):
            return make_obstacle_course(
                course_rng, robot=self.env.robot, kind=self.course_kind,
                clearance=self.course_clearance,
                also_clear=self.baseline_states if self.course_physics else None)

        if self.num_courses is None:
            self.course = make(rng)
            self.course_index = None
        else:
            k = self.start_course + int(rng.integers(self.num_courses))
            course = self.courses.get(k)
            if course is None:
                course = self.courses[k] = make(np.random.default_rng(k))
            self.course, self.course_index = course, k
        c = self.course
        return c.path, c.scene, c.max_feed, self._course_reference(c.path, c.max_feed)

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
        env = self.env
        p = self._baseline
        if p is None:
            cfg = env.physics_config
            # this env's physics settings (drive, its options, period) in the mujoco backend
            p = self._baseline = Physics(env.robot, replace(cfg, backend="mujoco"),
                                         env.action_config, env.observation_config)
        p.load(path, None, max_feed, reference)
        follower = baseline_follower(p)  # YardstickPolicy(env)'s: the same angles
        limit = 100 * math.ceil(p.max_feed / p.action.feed_step) + 10
        q = p.states_of(lambda phys: baseline_action(phys, follower), limit)
        ix = p.sim.index
        return q[:, ix.feed_qpos], q[:, ix.joint_qpos]

    def close(self) -> None:
        if self._baseline is not None:
            self._baseline.close()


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

    Extra arguments: course_kind (None: drawn from the seed, or ``"pipe"``, ``"plates"``,
    ``"forest"``), course_clearance (m), course_physics (bool). num_courses: None (default)
    draws a new course at every reset; an int N trains on a fixed set instead, as
    Procgen's ``num_levels``: each reset picks course ``k = start_course + j``, j uniform in
    [0, N) from the env's generator, course k being
    ``make_obstacle_course(numpy.random.default_rng(k), ...)`` (the same k, the same course
    in any env with the same arguments), generated once and kept with its MuJoCo model;
    ``start_course`` >= 0. Evaluate on unseen courses with another ``start_course``.

    """

    task_class = ObstacleCourse

    def __init__(self, *, course_kind: str | None = None, course_clearance: float = 0.01,
                 course_physics: bool = True, num_courses: int | None = None,
                 start_course: int = 0, **kwargs):
        _refuse_path_options(kwargs)
        task_kwargs = dict(course_kind=course_kind, course_clearance=course_clearance,
                           course_physics=course_physics, num_courses=num_courses,
                           start_course=start_course)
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
              "start_course", "courses"):
    setattr(ObstacleCourseEnv, _name, _task_setting(_name))

for _version, _physics in PHYSICS_VERSIONS.items():  # v0, v1: cdslm_gym.envs.config
    register(f"cdslm_gym/ObstacleCourse-{_version}",
             "cdslm_gym.envs.tasks.obstacle_course:ObstacleCourseEnv", kwargs=dict(_physics),
             backends=("mujoco", "kinematic"), max_episode_steps=400)
