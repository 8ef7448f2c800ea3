"""The :class:`Course` type (a path, its obstacles and the exact tip-following through
them), its plain-dict round trip, and the registry of course kinds: a kind is one designer
function registered with :func:`course_kind` beside its code (:mod:`cdslm_gym.courses.kinds`),
which :func:`~cdslm_gym.courses.make_obstacle_course` draws and checks.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.courses.paths import course_max_feed, path_from_dict
from cdslm_gym.courses.sweeps import (
    SWEEP_STEP,
    body_sweeps,
    configuration_sweeps,
    grid_feeds,
    sweep_key_points,
    tabulate_reference,
)
from cdslm_gym.sim.scene import Scene, obstacle_from_dict, obstacle_to_dict, to_plain
from cdslm_gym.tipfollow import ReferenceTable, TipFollowResult, follow_feeds

__all__ = ["Course", "CourseKind", "COURSE_DESIGNERS", "course_kind"]


class CourseKind(NamedTuple):
    """A registered course kind: its ``name``, its ``design`` function and the default
    ``n_obstacles`` it is called with (None: the kind has no count)."""

    name: str
    design: Callable
    n_obstacles: int | None


#: The course kinds by name, in the order registered (:func:`course_kind`).
COURSE_DESIGNERS: dict[str, CourseKind] = {}


def course_kind(name: str, *, n_obstacles: int | None = None):
    """Function decorator: register a course designer as kind ``name``.

    The designer is called as ``design(rng, robot, clearance, max_feed, *, n_obstacles,
    lead_in, also_clear)`` (:func:`~cdslm_gym.courses.make_obstacle_course`'s arguments;
    ``n_obstacles`` defaults to the one given here) and returns ``(path, path_spec,
    obstacles, reference_table, extra_configurations)``, or a string saying why this draw
    failed (another is drawn).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"course kind name must be a non-empty str, got {name!r}")

    def register(design: Callable) -> Callable:
        if name in COURSE_DESIGNERS:
            raise ValueError(f"course kind {name!r} is registered twice")
        COURSE_DESIGNERS[name] = CourseKind(name, design, n_obstacles)
        return design

    return register


@dataclass(frozen=True, eq=False)
class Course:
    """A reference path, the obstacles around it and the exact tip-following through them.

    Attributes:
        kind: one of :data:`~cdslm_gym.courses.COURSE_KINDS`.
        path: the reference path, from the origin (:class:`~cdslm_gym.core.paths.Path`).
        scene: the obstacles (:class:`~cdslm_gym.sim.Scene`, no floor).
        max_feed: the feed (m) up to which the guarantee holds.
        clearance: the designed smallest distance (m) between the reference body (and the
            ``extra_configurations``) and any obstacle.
        robot: the arm it was designed for.
        reference: exact tip-following (:func:`~cdslm_gym.tipfollow.follow_feeds`) over
            feeds ``0..max_feed`` at the sweep step the obstacles were designed on: every
            2 mm of the 0.5 mm grid of ``reference_table``, and ``max_feed``. Pass None
            (with a ``reference_table``) to have it made from the table's follower on
            first access: its metrics (tip error, body deviation) cost more than the
            design itself needs.
        path_spec: the path's parameters (:func:`path_from_dict` rebuilds it).
        min_clearance: the smallest robot-obstacle distance (m) MuJoCo measured on the built
            model over the check's feed grid (about 3 mm); capped at ``clearance + 0.05``;
            NaN where the course was made with ``verify=False`` or read without it.
        reference_table: the same exact tip-following tabulated every 0.5 mm of feed up to
            ``max_feed`` (:class:`~cdslm_gym.tipfollow.ReferenceTable`, from the follower
            that made ``reference``): the environment's reward reference, not recomputed.
        extra_configurations: ``(feeds (M,) m, joint angles (M, 2n) rad)`` that the course
            was also designed around and checked on (:func:`make_obstacle_course`'s
            ``also_clear``: in the environments, the exact baseline's states in the
            physics), or None.
    """

    kind: str
    path: Path = field(repr=False)
    scene: Scene = field(repr=False)
    max_feed: float
    clearance: float
    robot: RobotConfig = field(repr=False)
    reference: TipFollowResult | None = field(repr=False)
    path_spec: dict = field(repr=False)
    min_clearance: float
    reference_table: ReferenceTable | None = field(default=None, repr=False)
    extra_configurations: tuple[np.ndarray, np.ndarray] | None = field(default=None,
                                                                       repr=False)

    def __post_init__(self):
        if self.__dict__.get("reference") is None:
            if self.reference_table is None:
                raise ValueError("Course needs a reference or a reference_table, got neither")
            # made on first access by the class's cached property (_course_reference)
            del self.__dict__["reference"]

    def swept_capsules(self) -> list[tuple[np.ndarray, float]]:
        """The reference body over the reference feeds as capsules: a list of
        ``(segments (M, 2, 3) m, radius m)``, the joint-disc zones of every link (and the
        carriage) with ``disc_diameter / 2`` and the link tubes with ``link_diameter / 2``;
        then the same two for the ``extra_configurations``, where there are any."""
        kp = self.reference.key_points if self.reference_table is None else \
            sweep_key_points(self.reference_table, self.max_feed)
        sweeps = body_sweeps(kp, self.robot)
        if self.extra_configurations is not None:
            sweeps += configuration_sweeps(self.extra_configurations, self.robot)
        return [(np.stack([sw.a, sw.b], axis=1), sw.radius) for sw in sweeps]

    def to_dict(self) -> dict:
        """Plain, YAML-friendly description (SI units): kind, max_feed, clearance,
        min_clearance, the robot's fields, the path's parameters and the obstacles."""
        return {
            "kind": self.kind,
            "max_feed": float(self.max_feed),
            "clearance": float(self.clearance),
            "min_clearance": float(self.min_clearance),
            "robot": to_plain(self.robot.to_dict()),
            "path": to_plain(self.path_spec),
            "obstacles": [obstacle_to_dict(o) for o in self.scene.obstacles],
        }

    @classmethod
    def from_dict(cls, data: Mapping, *, robot: RobotConfig | None = None) -> Course:
        """Rebuild a course from :meth:`to_dict` (the reference is recomputed; the course is
        not checked again). ``robot`` overrides ``data["robot"]``."""
        if not isinstance(data, Mapping):
            raise TypeError(f"data must be a mapping, got {type(data).__name__}")
        if robot is None:
            robot = RobotConfig(**data["robot"]) if "robot" in data else RobotConfig()
        robot = as_robot(robot)
        kind = data["kind"]
        if kind not in COURSE_DESIGNERS:
            raise ValueError(f"data['kind'] must be one of {tuple(COURSE_DESIGNERS)}, got "
                             f"{kind!r}")
        max_feed = course_max_feed(data["max_feed"], robot)
        spec = to_plain(dict(data["path"]))
        path = path_from_dict(spec)
        obstacles = [obstacle_from_dict(dict(o)) if isinstance(o, Mapping) else o
                     for o in data["obstacles"]]
        scene = Scene(obstacles=tuple(obstacles))
        table = tabulate_reference(path, robot, max_feed)
        return cls(kind, path, scene, max_feed, float(data["clearance"]), robot, None,
                   spec, float(data.get("min_clearance", math.nan)), table)


def _course_reference(course: Course) -> TipFollowResult:
    """:attr:`Course.reference` made from the course's table: its follower already holds
    every record, so this costs the result's metrics only."""
    table = course.reference_table
    feeds = grid_feeds(table, course.max_feed, SWEEP_STEP)
    return follow_feeds(table.follower, feeds, step=float(feeds[1] - feeds[0]))


# a Course made with reference=None drops the field from its __dict__ (__post_init__):
# the attribute then falls through to this cached property, computed once on first access
Course.reference = functools.cached_property(_course_reference)
Course.reference.__set_name__(Course, "reference")
