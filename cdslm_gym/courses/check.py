"""MuJoCo's check of a course (:func:`course_clearance`): the exact tip-following replayed
on the built model, its clearance to the obstacles by ``mujoco.mj_geomDistance``
(:class:`~cdslm_gym.sim.distance.DistanceQuery`) and its contacts."""

from __future__ import annotations

import mujoco
import numpy as np

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_real
from cdslm_gym.courses.paths import course_max_feed, feed_grid
from cdslm_gym.courses.sweeps import as_configurations, grid_rows
from cdslm_gym.sim import ModelIndex, RobotPhysics, Scene, build_model
from cdslm_gym.sim.distance import DistanceQuery
from cdslm_gym.tipfollow import ReferenceTable, TipFollower

__all__ = ["course_clearance", "VERIFY_STEP"]

#: Feed step (m) of the MuJoCo check of a course.
VERIFY_STEP = 0.003


def course_clearance(path: Path, scene: Scene, robot: RobotConfig | None = None, *,
                     max_feed: float | None = None, step: float = VERIFY_STEP,
                     distmax: float = 0.1, reference: ReferenceTable | None = None,
                     extra=None) -> tuple[float, int]:
    """MuJoCo's check of a course: replay the exact tip-following
    (``TipFollower(path, robot, method="exact")``) on the built model over feeds
    ``0, step, ..., max_feed`` (qpos = feed, theta_1..theta_2n; ``mujoco.mj_kinematics``
    and ``mujoco.mj_collision``, the latter only at feeds where a contact is possible: once
    the smallest distance so far is within the contact margin plus 2 mm) and measure the
    robot-obstacle distances with ``mujoco.mj_geomDistance`` (every pair whose lower bound
    is below the best distance so far, :class:`~cdslm_gym.sim.distance.DistanceQuery`).

    Args:
        path, scene, robot: the course (``robot`` default ``RobotConfig()``).
        max_feed: m, default ``0.75 n L``.
        step: feed step of the check (m), in (0, L]; the grid ends at ``max_feed`` exactly.
        distmax: search radius (m), > 0: the distance returned is capped there.
        reference: the exact tip-following of this path tabulated up to ``max_feed``
            (a :class:`~cdslm_gym.tipfollow.ReferenceTable`), whose records to reuse: the
            grid is then every k-th feed of its grid (the largest k with k d <= ``step``)
            and ``max_feed``. Default: a fresh follower on the uniform grid.
        extra: None, or more configurations to check, ``(feeds (M,), joint angles
            (M, 2n))`` (feed m, theta rad; :func:`make_obstacle_course`'s ``also_clear``).

    Returns:
        ``(min_distance, n_contacts)``: the smallest robot-obstacle distance (m) over the
        grid (and ``extra``), and the number of robot-obstacle contacts MuJoCo's collision
        detection made along it (the guide tube is not an obstacle).

    Raises:
        ValueError: bad input, or an obstacle overlapping the arm's start configuration
            (:func:`~cdslm_gym.sim.build_model`).
    """
    robot = as_robot(robot)
    max_feed = course_max_feed(max_feed, robot)
    step = check_real("step", step, low=0.0, high=robot.link_length, low_open=True)
    distmax = check_real("distmax", distmax, low=0.0, high=1e3, low_open=True)
    if extra is not None:
        extra = as_configurations("extra", extra, robot)
    feeds, angles = _check_configurations(path, robot, max_feed, step, reference, extra)
    # dry and with the default drive: the geometry is all the check needs, and the model is
    # then the one the kinematic env builds (build_model keeps it for that second call)
    model = build_model(robot, scene, water=None, physics=RobotPhysics())
    index = ModelIndex.from_model(model, robot, scene)
    return _replay_clearance(model, index, scene, feeds, angles, distmax)


def _check_configurations(path: Path, robot: RobotConfig, max_feed: float, step: float,
                          reference: ReferenceTable | None, extra) -> tuple[list, list]:
    """The configurations :func:`course_clearance` replays: ``(feeds, angles)``, lists of
    feeds (m) and joint-angle arrays ((2n,) rad), the grid's (from ``reference``'s records
    where given, else a fresh exact follower's) then ``extra``'s."""
    if reference is not None:
        if not isinstance(reference, ReferenceTable):
            raise TypeError(f"reference must be a ReferenceTable or None, got "
                            f"{type(reference).__name__}")
        if reference.follower.method != "exact" or reference.robot != robot or \
                reference.max_feed < max_feed - 1e-12:
            raise ValueError(f"reference must be the exact tip-following of this robot up to "
                             f"max_feed = {max_feed} m, got method "
                             f"{reference.follower.method!r} up to {reference.max_feed} m")
        follower = reference.follower
        # the grid rows' angles are the table's (the same records); max_feed's replayed
        rows = grid_rows(reference, max_feed, step)
        feeds = reference.feeds[rows].tolist() + [max_feed]
        angles = list(reference.joint_angles[rows]) + [follower.joint_angles(max_feed)]
    else:
        follower = TipFollower(path, robot, method="exact")
        h, n = feed_grid(max_feed, step)
        feeds = [min(i * h, max_feed) for i in range(n + 1)]
        angles = [follower.joint_angles(f) for f in feeds]
    if extra is not None:
        feeds = list(feeds) + extra[0].tolist()
        angles = list(angles) + list(extra[1])
    return feeds, angles


def _no_contact_above(model: mujoco.MjModel, index: ModelIndex) -> float:
    """Distance (m) above which MuJoCo makes no robot-obstacle contact: the largest margin
    of a robot or obstacle geom (plus ``o_margin`` where the override is on) plus 2 mm."""
    # MuJoCo makes a contact only for a pair nearer than its margin (the collider's
    # distance is within a fraction of a millimetre of mj_geomDistance's): while the
    # smallest distance so far (a lower bound on this feed's) stays above the largest
    # margin plus 2 mm, no robot-obstacle contact can arise and mj_collision is skipped
    pairs = index.robot_geoms, index.world_geoms
    return 2e-3 + max((float(model.geom_margin[g].max()) for g in pairs
                       if g.size), default=0.0) + float(model.opt.o_margin) * \
        bool(model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_OVERRIDE)


def _replay_clearance(model: mujoco.MjModel, index: ModelIndex, scene: Scene, feeds: list,
                      angles: list, distmax: float) -> tuple[float, int]:
    """Replay ``(feeds, angles)`` on ``model``: ``(min_distance m capped at distmax,
    n_contacts)`` as :func:`course_clearance` returns them."""
    data = mujoco.MjData(model)
    query = DistanceQuery.for_scene(model, index, scene)
    is_robot = np.zeros(model.ngeom, dtype=bool)
    is_robot[index.robot_geoms] = True
    is_obstacle = np.zeros(model.ngeom, dtype=bool)
    is_obstacle[index.world_geoms] = True
    no_contact_above = _no_contact_above(model, index)
    best, contacts, hint = distmax, 0, None
    for f, q in zip(feeds, angles, strict=True):
        data.qpos[index.feed_qpos] = f
        data.qpos[index.joint_qpos] = q
        mujoco.mj_kinematics(model, data)
        d, pair = query.nearest(data, None, best, hint)
        if pair is not None:
            best, hint = d, pair
        if best < no_contact_above or model.npair:
            mujoco.mj_collision(model, data)
            if data.ncon:
                g = data.contact.geom[:data.ncon]
                contacts += int(np.count_nonzero((is_robot[g[:, 0]] & is_obstacle[g[:, 1]])
                                                 | (is_robot[g[:, 1]] & is_obstacle[g[:, 0]])))
    return best, contacts
