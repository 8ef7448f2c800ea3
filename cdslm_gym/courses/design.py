"""Random reference paths and obstacle courses that the exact tip-following clears.

* :func:`random_smooth_path` - a random smooth 3-D path from the entry port that the exact
  tip-following (:class:`~cdslm_gym.tipfollow.TipFollower`, ``method="exact"``) follows
  within the joint limits, with margin;
* :func:`bend_path` - straight lead-in along the feed axis, circular arc, straight run;
* :func:`make_obstacle_course` - a :class:`Course`: a path, a :class:`~cdslm_gym.sim.Scene`
  of obstacles around it and the reference (exact) tip-following, in one of
  :data:`COURSE_KINDS`:

  - ``"pipe"``: a pipe bend (:meth:`PipeSection.bend <cdslm_gym.sim.PipeSection.bend>`)
    around a :func:`bend_path`, its bore just wide enough for the reference body;
  - ``"plates"``: walls (:class:`~cdslm_gym.sim.PlateWithHole`) across a random smooth path,
    each hole centred on and just wide enough for the reference body's crossings;
  - ``"forest"``: posts (:class:`~cdslm_gym.sim.Cylinder`) scattered around a random smooth
    path, each just outside the body's swept volume.

The guarantee of every course: replayed over feeds ``0..max_feed``, the exact tip-following
keeps every robot geom at least ``clearance`` (m) from every obstacle geom. The obstacles
are designed against the reference body's swept volume (capsules about the links at a fine
feed grid: radius ``disc_diameter / 2`` over the joint-disc zones, ``link_diameter / 2``
over the link tubes, with a margin for the motion between grid feeds), then the built
MuJoCo model is checked: the replayed body on a feed grid, ``mujoco.mj_forward`` and
``mujoco.mj_geomDistance`` between every near robot-obstacle pair (:func:`course_clearance`).
A course that fails is generated anew (bounded, then ``RuntimeError``). With
``also_clear`` the same guarantee covers more configurations of the arm as well (the
environments pass the exact baseline's states in their physics, where the pair drive's
backlash sags the body off the reference): the obstacles are designed around both swept
bodies and the check replays both.

Frames and units as everywhere (DESIGN.md): SI, world = D-H base axes, the entry port at the
origin, which is every path's start; feed along +x; the arm starts straight along -x. Every
obstacle lies at x > 0.02 m, clear of the arm's start configuration and its guide tube.
Randomness only through the ``numpy.random.Generator`` passed in: the same generator state
gives the same path or course.

The exact tip-following bends a section at its joint K_k as soon as the section's far end
K(k+1) has passed the port, while K_k is still up to L behind it (the simulator's guide
tube ends at x = -L for that reason). A path with ``lead_in >= link_length`` (a straight
first stretch along +x) bends no joint behind the port at all; pipe courses always have
such a lead-in.
"""

from __future__ import annotations

import math

import numpy as np

from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.courses import kinds as _kinds  # noqa: F401  (registers the course kinds)
from cdslm_gym.courses.check import course_clearance
from cdslm_gym.courses.course import COURSE_DESIGNERS, Course, CourseKind, course_kind
from cdslm_gym.courses.kinds import MIN_OBSTACLE_X
from cdslm_gym.courses.paths import (
    bend_path,
    check_rng,
    course_max_feed,
    path_from_dict,
    random_smooth_path,
)
from cdslm_gym.sim import Scene
from cdslm_gym.sim.scene import obstacle_to_dict

__all__ = [
    "COURSE_KINDS",
    "Course",
    "random_smooth_path",
    "bend_path",
    "path_from_dict",
    "make_obstacle_course",
    "course_clearance",
    "obstacle_to_dict",
    "MIN_OBSTACLE_X",
    "course_kind",
    "CourseKind",
    "COURSE_DESIGNERS",
]

#: The kinds of :func:`make_obstacle_course`, in the order registered
#: (:func:`~cdslm_gym.courses.course.course_kind`, :mod:`cdslm_gym.courses.kinds`).
COURSE_KINDS = tuple(COURSE_DESIGNERS)

#: Search radius (m) of the MuJoCo clearance: ``min_clearance`` is capped at
#: ``clearance + _PROBE``.
_PROBE = 0.05


def make_obstacle_course(rng: np.random.Generator, *, robot: RobotConfig | None = None,
                         kind: str | None = None, clearance: float = 0.01,
                         max_feed: float | None = None, n_obstacles: int | None = None,
                         lead_in: float = 0.0, verify: bool = True,
                         max_tries: int = 5, also_clear=None) -> Course:
    """A random obstacle course that the exact tip-following clears by ``clearance``.

    Kinds (the path, then the obstacles):

    * ``"pipe"``: :func:`bend_path` - a lead-in along +x of L..2L, an arc of radius
      0.25..0.6 m through 30..120 deg in a random plane through the feed axis, then a
      straight run to ``max_feed + 0.1`` m of path; one
      :meth:`PipeSection.bend <cdslm_gym.sim.PipeSection.bend>` (16 staves, 5 mm wall, one
      chord per 5 deg) from x = 0.03 m around the same centre line, whose bore is the
      smallest that keeps every stave ``clearance`` (plus margins) from the reference
      body (the chord sag of the links, the joint discs, the link tubes);
    * ``"plates"``: :func:`random_smooth_path`; ``n_obstacles`` (default 3)
      :class:`~cdslm_gym.sim.PlateWithHole` walls, 10 mm thick, across the path at
      stratified random arc lengths in [0.15 m, max_feed - 0.05 m], each normal to the
      path's tangent there, with its hole centred on the smallest circle around all of the
      reference body's crossings of the plate and just large enough for them plus the disc
      radius and ``clearance``;
    * ``"forest"``: :func:`random_smooth_path`; ``n_obstacles`` (default 10) posts
      (:class:`~cdslm_gym.sim.Cylinder`, radius 10..30 mm, length 0.2..0.5 m) beside the
      path, each axis across the local tangent (tilted up to 45 deg), placed as near as the
      swept volume allows plus a random 0..30 mm; posts do not touch each other. A post that
      fits nowhere is drawn again; the course keeps at least half of ``n_obstacles``.

    Every obstacle lies at x > :data:`MIN_OBSTACLE_X`. The course is checked in MuJoCo
    (:func:`course_clearance`) and drawn anew if it fails (``max_tries`` times). The design
    alone already keeps ``clearance`` plus margins (no check has failed in the tests); with
    ``verify=False`` the check is skipped (about half the time of a pipe course) and
    ``min_clearance`` is NaN.

    Args:
        rng: the only source of randomness (``kind=None`` draws the kind from it first).
        robot: default ``RobotConfig()``.
        kind: one of :data:`COURSE_KINDS`, or None for one drawn uniformly.
        clearance: smallest robot-obstacle distance along the reference (m), in (0, 0.1].
        max_feed: m, in (0, n L]; default ``0.75 n L``.
        n_obstacles: plates or posts (ignored for ``"pipe"``), 1..50.
        lead_in: straight lead-in of the random smooth path (m), see
            :func:`random_smooth_path` (ignored for ``"pipe"``).
        verify: run the MuJoCo check (default True).
        max_tries: courses drawn before giving up, 1..100.
        also_clear: None, or a callable ``(path, reference_table, max_feed) -> (feeds (M,),
            joint angles (M, 2n))`` giving more configurations of the arm (feed, theta) that
            the course must also keep ``clearance`` from, each near the one before: the
            obstacles are designed around both swept bodies and the check covers both. The
            environments pass the exact baseline's states in their physics without
            obstacles, at every MuJoCo step (:meth:`ObstacleCourseEnv.baseline_states
            <cdslm_gym.envs.ObstacleCourseEnv.baseline_states>`), which the body's sag
            takes off the reference. A ValueError it raises fails that draw. It is called
            after the path is drawn, and takes nothing from ``rng``: the same ``rng`` gives
            the same path with or without it.

    Returns:
        :class:`Course`.

    Raises:
        ValueError: an argument out of range or an unknown kind.
        RuntimeError: no course passed the MuJoCo check in ``max_tries`` draws.
    """
    rng = check_rng(rng)
    robot = as_robot(robot)
    clearance, max_feed, n_obstacles, lead_in, max_tries = _course_arguments(
        robot, kind, clearance, max_feed, n_obstacles, lead_in, verify, max_tries)
    if kind is None:  # drawn uniformly
        kind = tuple(COURSE_DESIGNERS)[int(rng.integers(len(COURSE_DESIGNERS)))]
    designer = COURSE_DESIGNERS[kind]
    count = designer.n_obstacles if n_obstacles is None else n_obstacles
    failures = []
    for _ in range(max_tries):
        made = _draw_course(rng, designer, kind, robot, clearance, max_feed, count, lead_in,
                            verify, also_clear)
        if isinstance(made, Course):
            return made
        failures.append(made)
    raise RuntimeError(f"make_obstacle_course(kind={kind!r}) found no valid course in "
                       f"max_tries={max_tries} draws: {failures}")


def _course_arguments(robot: RobotConfig, kind, clearance, max_feed, n_obstacles, lead_in,
                      verify, max_tries) -> tuple[float, float, int | None, float, int]:
    """:func:`make_obstacle_course`'s arguments checked: ``(clearance, max_feed,
    n_obstacles, lead_in, max_tries)`` (``max_feed`` default ``0.75 n L`` m)."""
    if kind is not None and kind not in COURSE_DESIGNERS:
        raise ValueError(f"kind must be one of {tuple(COURSE_DESIGNERS)} or None, got "
                         f"{kind!r}")
    clearance = check_real("clearance", clearance, low=0.0, high=0.1, low_open=True)
    max_feed = course_max_feed(max_feed, robot)
    if n_obstacles is not None:
        n_obstacles = check_int("n_obstacles", n_obstacles, low=1, high=50)
    lead_in = check_real("lead_in", lead_in, low=0.0, high=0.5 * max_feed)
    max_tries = check_int("max_tries", max_tries, low=1, high=100)
    if not isinstance(verify, bool):
        raise TypeError(f"verify must be a bool, got {verify!r}")
    return clearance, max_feed, n_obstacles, lead_in, max_tries


def _draw_course(rng: np.random.Generator, designer: CourseKind, kind: str,
                 robot: RobotConfig, clearance: float, max_feed: float, count: int,
                 lead_in: float, verify: bool, also_clear) -> Course | str:
    """One draw of :func:`make_obstacle_course`: the designed :class:`Course` (checked in
    MuJoCo where ``verify``), or why the draw failed (a str)."""
    made = designer.design(rng, robot, clearance, max_feed, n_obstacles=count,
                           lead_in=lead_in, also_clear=also_clear)
    if isinstance(made, str):
        return made
    path, spec, obstacles, table, extra = made
    scene = Scene(obstacles=tuple(obstacles))
    if not verify:
        return Course(kind, path, scene, max_feed, clearance, robot, None, spec,
                      math.nan, table, extra)
    try:
        dist, contacts = course_clearance(path, scene, robot, max_feed=max_feed,
                                          distmax=clearance + _PROBE, reference=table,
                                          extra=extra)
    except ValueError as exc:  # build_model: overlap with the start configuration
        return f"build_model: {exc}"
    if contacts == 0 and dist >= clearance:
        return Course(kind, path, scene, max_feed, clearance, robot, None, spec, dist,
                      table, extra)
    return f"MuJoCo clearance {dist:.6f} m with {contacts} contacts"
