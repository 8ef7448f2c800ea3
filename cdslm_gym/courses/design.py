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

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.optimize import minimize

from cdslm_gym.core.kinematics import key_points
from cdslm_gym.core.paths import ParametricPath, Path, SplinePath, _with_recipe
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import as_float_array, check_int, check_real
from cdslm_gym.courses import kernels as _ck
from cdslm_gym.sim import (
    Box,
    Cylinder,
    ModelIndex,
    PipeSection,
    PlateWithHole,
    RobotPhysics,
    Scene,
    Sphere,
    build_model,
    obstacle_from_dict,
)
from cdslm_gym.sim.distance import DistanceQuery
from cdslm_gym.tipfollow import (
    PathTooShortError,
    ReferenceTable,
    TipFollower,
    TipFollowResult,
    follow_feeds,
)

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
]

#: The kinds of :func:`make_obstacle_course`.
COURSE_KINDS = ("pipe", "plates", "forest")

#: Every obstacle of a course lies at x > MIN_OBSTACLE_X (m): clear of the arm's start
#: configuration (x <= 0) and of the guide tube behind the port.
MIN_OBSTACLE_X = 0.02

#: Extra distance (m) added to every designed gap: MuJoCo's convex distance accuracy and
#: rounding.
_TOL = 5e-4
#: Feed step (m) of the reference sweep the obstacles are designed against.
_SWEEP_STEP = 0.002
#: Feed step (m) of the check in :func:`random_smooth_path` (the env's usual step).
_PATH_CHECK_STEP = 0.006
#: Feed step (m) of the MuJoCo check of a course.
_VERIFY_STEP = 0.003
#: Search radius (m) of the MuJoCo clearance: ``min_clearance`` is capped at
#: ``clearance + _PROBE``.
_PROBE = 0.05
#: Obstacles start this far along +x (m), beyond MIN_OBSTACLE_X.
_PORT_GAP = 0.03
#: Grid spacing (m) of the course's :class:`~cdslm_gym.tipfollow.ReferenceTable` (the
#: environments' default ``reference_resolution``): the sweep and the MuJoCo check take
#: their feeds from this grid, so one follower's records serve all three.
_TABLE_RESOLUTION = 5e-4

_OBSTACLE_TYPES = {Sphere: "sphere", Box: "box", Cylinder: "cylinder",
                   PlateWithHole: "plate_with_hole", PipeSection: "pipe_section"}


_robot = as_robot


def _rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator (e.g. np.random.default_rng(0)), "
                        f"got {type(rng).__name__}")
    return rng


def _max_feed(max_feed, robot: RobotConfig) -> float:
    if max_feed is None:
        return 0.75 * robot.total_length
    return check_real("max_feed", max_feed, low=0.0, high=robot.total_length, low_open=True)


def _feed_grid(max_feed: float, step: float) -> tuple[float, int]:
    """A step no larger than ``step`` that divides ``max_feed``, and the number of steps."""
    n = max(1, math.ceil(max_feed / step - 1e-9))
    return max_feed / n, n


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _perpendicular_unit(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random unit vector perpendicular to the unit vector ``t``."""
    while True:
        v = rng.normal(size=3)
        v -= np.dot(v, t) * t
        n = np.linalg.norm(v)
        if n > 1e-6:
            return v / n


def _angle_to_x(d: np.ndarray) -> np.ndarray:
    d = np.asarray(d)
    return np.arccos(np.clip(d[..., 0] / np.linalg.norm(d, axis=-1), -1.0, 1.0))


# ---------------------------------------------------------------------------------------------
# Paths
# ---------------------------------------------------------------------------------------------


def _spline(waypoints: np.ndarray, start_tangent: np.ndarray, resolution: float) -> SplinePath:
    """C2 spline through ``waypoints`` with the given unit start tangent and a natural end."""
    bc = ((1, np.asarray(start_tangent, dtype=float)), (2, np.zeros(3)))
    return SplinePath(waypoints, bc_type=bc, resolution=resolution, name="random smooth path")


def random_smooth_path(rng: np.random.Generator, *, robot: RobotConfig | None = None,
                       length: float | None = None, max_feed: float | None = None,
                       lead_in: float = 0.0, segment: float = 0.1,
                       max_turn: float = math.radians(30.0),
                       max_initial_angle: float = math.radians(35.0),
                       max_heading: float = math.radians(70.0),
                       max_joint_angle: float = math.radians(50.0),
                       resolution: float = 2.5e-4, max_tries: int = 100) -> SplinePath:
    """A random smooth path from the entry port that the exact tip-following can follow.

    Waypoints come from a random walk of bounded, correlated turning: ``segment`` metres
    per step, the heading turned by at most ``max_turn`` per step (the turn of the step
    before carried on at half its size plus a fresh random part), the initial heading
    uniform within ``max_initial_angle`` of +x, and the heading kept within
    ``max_heading`` of +x (so x grows along the path: it cannot turn back into the guide
    tube or cross itself). A C2 cubic spline (:class:`~cdslm_gym.core.paths.SplinePath`, start
    tangent = initial heading, natural end) runs through them. A candidate is kept when

    * every tangent of the spline is within ``max_heading`` of +x, and
    * ``follow_path(path, robot, method="exact", step=0.006 m)`` over feeds
      ``0..max_feed`` keeps every joint within ``max_joint_angle`` (10 deg inside the
      paper's 60 deg limit by default);

    otherwise the walk is drawn again, up to ``max_tries`` times.

    Args:
        rng: the only source of randomness; the same state gives the same path.
        robot: the arm; default ``RobotConfig()``.
        length: length of the waypoint polyline (m; the spline is up to a few per cent
            longer). Default ``max_feed + 0.15`` (0.9375 m for the paper's arm). Must be at
            least ``max_feed + 0.05``: tip-following needs path ahead of the tip.
        max_feed: largest feed the path must serve (m), in (0, n L]. Default ``0.75 n L``
            (0.7875 m for the paper's arm).
        lead_in: a straight first stretch along +x (m), in [0, length / 2]. With ``lead_in
            >= link_length`` no joint bends behind the port (see the module docstring); the
            walk then starts along +x and ``max_initial_angle`` is not used.
        segment: waypoint spacing (m), in [0.02, 0.5].
        max_turn: largest heading change per segment (rad), in (0, pi/4].
        max_initial_angle: largest angle of the initial heading from +x (rad), in [0, pi/3].
        max_heading: largest angle of any tangent from +x (rad), in (max_initial_angle, pi/2).
        max_joint_angle: largest joint angle allowed along the reference (rad), in
            (0, joint_limit].
        resolution: dense-polyline spacing of the path (m).
        max_tries: candidates drawn before giving up, 1..10000.

    Returns:
        A :class:`~cdslm_gym.core.paths.SplinePath` starting at the origin; its ``waypoints``
        and ``start_tangent`` (an attribute added here, (3,) unit) rebuild it
        (:func:`path_from_dict` of ``{"type": "spline", "waypoints": ..., "start_tangent":
        ...}``).

    Raises:
        ValueError: an argument out of range.
        RuntimeError: no candidate passed in ``max_tries`` draws.
    """
    rng = _rng(rng)
    robot = _robot(robot)
    max_feed = _max_feed(max_feed, robot)
    if length is None:
        length = max_feed + 0.15
    length = check_real("length", length, low=max_feed + 0.05, high=100.0)
    lead_in = check_real("lead_in", lead_in, low=0.0, high=length / 2)
    segment = check_real("segment", segment, low=0.02, high=0.5)
    max_turn = check_real("max_turn", max_turn, low=0.0, high=math.pi / 4, low_open=True)
    max_initial_angle = check_real("max_initial_angle", max_initial_angle, low=0.0,
                                   high=math.pi / 3)
    max_heading = check_real("max_heading", max_heading, low=max_initial_angle,
                             high=math.pi / 2, low_open=True, high_open=True)
    max_joint_angle = check_real("max_joint_angle", max_joint_angle, low=0.0,
                                 high=robot.joint_limit, low_open=True)
    resolution = check_real("resolution", resolution, low=0.0, high=0.05, low_open=True)
    max_tries = check_int("max_tries", max_tries, low=1, high=10000)

    step, n_steps = _feed_grid(max_feed, _PATH_CHECK_STEP)
    reasons: dict[str, int] = {}
    for _ in range(max_tries):
        waypoints, h0 = _random_walk(rng, length=length, lead_in=lead_in, segment=segment,
                                     max_turn=max_turn, max_initial_angle=max_initial_angle,
                                     max_heading=max_heading)
        path = _spline(waypoints, h0, resolution)
        path.start_tangent = h0
        why = _path_rejection(path, robot, step=step, n_steps=n_steps,
                              max_heading=max_heading, max_joint_angle=max_joint_angle)
        if why is None:
            return path
        reasons[why] = reasons.get(why, 0) + 1
    raise RuntimeError(
        f"random_smooth_path found no followable path in max_tries={max_tries} draws "
        f"(rejections: {reasons}); raise max_joint_angle or max_tries, or lower max_turn")


def _random_walk(rng, *, length, lead_in, segment, max_turn, max_initial_angle, max_heading):
    """Waypoints ``(m, 3)`` of the bounded-turning walk and the initial heading (unit)."""
    x = np.array([1.0, 0.0, 0.0])
    if lead_in > 0.0:
        h = x.copy()
    else:
        # uniform on the spherical cap of half-angle max_initial_angle about +x
        cos_a = 1.0 - rng.uniform() * (1.0 - math.cos(max_initial_angle))
        phi = rng.uniform(0.0, 2.0 * math.pi)
        sin_a = math.sqrt(max(0.0, 1.0 - cos_a * cos_a))
        h = np.array([cos_a, sin_a * math.cos(phi), sin_a * math.sin(phi)])
    h0 = h.copy()
    n_lead = math.ceil(lead_in / segment - 1e-9) if lead_in > 0.0 else 0
    pts = [np.zeros(3)]
    if n_lead:
        pts.extend(x * lead_in * (i + 1) / n_lead for i in range(n_lead))
    rest = length - lead_in
    n_seg = max(2, math.ceil(rest / segment - 1e-9))
    ds = rest / n_seg
    omega = np.zeros(3)  # turn of the previous step: axis-angle, perpendicular to h
    walk_limit = 0.85 * max_heading  # the spline overshoots the walk a little
    for _ in range(n_seg):
        pts.append(pts[-1] + ds * h)
        xi = rng.normal(size=3) * (0.6 * max_turn)
        omega = 0.5 * (omega - np.dot(omega, h) * h) + 0.75 * (xi - np.dot(xi, h) * h)
        a = float(np.linalg.norm(omega))
        if a > max_turn:
            omega *= max_turn / a
            a = max_turn
        if a > 1e-12:
            k = omega / a  # direction the heading turns towards (perpendicular to h)
            h_new = math.cos(a) * h + math.sin(a) * k
        else:
            h_new = h
        if _angle_to_x(h_new) > walk_limit:
            # steer back towards +x by max_turn / 2
            k = x - np.dot(x, h) * h
            if np.linalg.norm(k) > 1e-12:
                k = _unit(k)
                a = 0.5 * max_turn
                h_new = math.cos(a) * h + math.sin(a) * k
                omega = a * k
        h = _unit(h_new)
    return np.asarray(pts), h0


def _path_rejection(path: Path, robot: RobotConfig, *, step: float, n_steps: int,
                    max_heading: float, max_joint_angle: float) -> str | None:
    """Why ``path`` fails the checks of :func:`random_smooth_path`, or None."""
    s = np.linspace(0.0, path.length, max(16, math.ceil(path.length / 0.01)))
    if _angle_to_x(path.tangent_at(s)).max() > max_heading:
        return "heading"
    if n_steps * step > path.length:
        return "too short"
    # follow_path(path, robot, method="exact", step=step, n_steps=n_steps,
    # check_limits=False)'s joint angles, without the result's metrics (tip error and body
    # deviation cost more than the solves)
    follower = TipFollower(path, robot, method="exact", check_limits=False)
    largest = 0.0
    feeds = [i * step for i in range(1, n_steps + 1)]
    try:
        follower._solve_many(feeds)  # the records f, f - L, .. in blocks of a link length
        for f in feeds:
            largest = max(largest, float(np.abs(follower._replay(f)).max()))
    except PathTooShortError:
        return "too short"
    if largest > max_joint_angle:
        return "joint angle"
    return None


def bend_path(lead_in: float, radius: float, angle: float, after: float, *,
              toward=(0.0, 1.0, 0.0), resolution: float = 2.5e-4) -> ParametricPath:
    """A pipe-bend centre line from the origin: ``lead_in`` m straight along +x, a circular
    arc of ``radius`` m through ``angle`` rad turning toward ``toward`` (its part across +x),
    then ``after`` m straight. Tangent-continuous; parametrised by arc length.

    (:func:`~cdslm_gym.core.paths.arc_path` is the planar case without the straight run after.)

    Args:
        lead_in: m, >= 0. radius: m, > 0. angle: rad, in (0, pi]. after: m, >= 0.
        toward: (3,) the side the bend turns to; must not be parallel to +x.
    """
    lead_in = check_real("lead_in", lead_in, low=0.0, high=100.0)
    radius = check_real("radius", radius, low=0.0, high=100.0, low_open=True)
    angle = check_real("angle", angle, low=0.0, high=math.pi, low_open=True)
    after = check_real("after", after, low=0.0, high=100.0)
    t = as_float_array("toward", toward, last_dim=3, min_ndim=1)
    if t.shape != (3,):
        raise ValueError(f"toward must have shape (3,), got {t.shape}")
    t = t - np.array([t[0], 0.0, 0.0])
    if np.linalg.norm(t) < 1e-9:
        raise ValueError(f"toward must not be parallel to +x, got {np.asarray(toward).tolist()}")
    t = _unit(t)
    x = np.array([1.0, 0.0, 0.0])
    s_arc = radius * angle
    total = lead_in + s_arc + after
    d_end = math.cos(angle) * x + math.sin(angle) * t

    def f(s):
        s = np.asarray(s, dtype=float)
        phi = np.clip(s - lead_in, 0.0, s_arc) / radius
        on_line = np.minimum(s, lead_in)
        past = np.clip(s - lead_in - s_arc, 0.0, None)
        out = (on_line[:, None] * x + radius * np.sin(phi)[:, None] * x
               + radius * (1.0 - np.cos(phi))[:, None] * t)
        return out + past[:, None] * d_end

    def df(s):
        s = np.asarray(s, dtype=float)
        phi = np.clip(s - lead_in, 0.0, s_arc) / radius
        d = np.cos(phi)[:, None] * x + np.sin(phi)[:, None] * t
        d[s <= lead_in] = x
        return d

    path = ParametricPath(f, (0.0, total), derivative=df, resolution=resolution,
                          name=f"bend R={radius:.3g} angle={math.degrees(angle):.0f} deg")
    # pickles as this call (its curve functions are closures), like paths.py's constructors
    return _with_recipe(path, bend_path, lead_in=lead_in, radius=radius, angle=angle,
                        after=after, toward=tuple(t.tolist()), resolution=resolution)


def path_from_dict(spec: Mapping, *, resolution: float = 2.5e-4) -> Path:
    """Rebuild a course path from :meth:`Course.to_dict`'s ``"path"`` entry:
    ``{"type": "spline", "waypoints": (m, 3), "start_tangent": (3,)}`` or
    ``{"type": "bend", "lead_in", "radius", "angle", "after", "toward": (3,)}`` (SI units)."""
    if not isinstance(spec, Mapping):
        raise TypeError(f"spec must be a mapping, got {type(spec).__name__}")
    kind = spec.get("type")
    if kind == "spline":
        w = as_float_array("spec['waypoints']", spec["waypoints"], last_dim=3, min_ndim=2)
        h0 = as_float_array("spec['start_tangent']", spec["start_tangent"], last_dim=3)
        path = _spline(w, h0, resolution)
        path.start_tangent = h0
    elif kind == "bend":
        path = bend_path(spec["lead_in"], spec["radius"], spec["angle"], spec["after"],
                         toward=spec["toward"], resolution=resolution)
    else:
        raise ValueError(f"spec['type'] must be 'spline' or 'bend', got {kind!r}")
    return path


def _spline_spec(path: SplinePath) -> dict:
    return _plain({"type": "spline", "waypoints": path.waypoints,
                   "start_tangent": path.start_tangent})


# ---------------------------------------------------------------------------------------------
# Geometry of the swept volume (vectorised)
# ---------------------------------------------------------------------------------------------


def _segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Distance between segments ``[p0, p1]`` and ``[q0, q1]``, arrays broadcasting over
    ``(..., 3)`` -> ``(...)`` (closest points of two segments, Ericson 2005, Sect. 5.1.9)."""
    p0, p1, q0, q1 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (p0, p1, q0, q1)))
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    eps = 1e-18
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > eps * np.maximum(a * e, eps),
                     np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > eps, (b * s + f) / e, 0.0)
        s = np.where(t < 0.0, np.where(a > eps, np.clip(-c / a, 0.0, 1.0), 0.0), s)
        s = np.where(t > 1.0, np.where(a > eps, np.clip((b - c) / a, 0.0, 1.0), 0.0), s)
    t = np.clip(t, 0.0, 1.0)
    diff = (p0 + s[..., None] * d1) - (q0 + t[..., None] * d2)
    return np.linalg.norm(diff, axis=-1)


def _line_window(a: np.ndarray, b: np.ndarray, origin: np.ndarray, direction: np.ndarray,
                 lo, hi):
    """Radial extent of segments ``[a, b]`` (``(M, 3)``) about the line ``origin + z d``
    where their axial coordinate z lies in ``[lo, hi]``, for W windows at once.

    Args:
        lo, hi: window bounds (m), floats or ``(W,)`` arrays.

    Returns ``(inside, rho_max, rho_min)``, each ``(M,)`` (float windows) or ``(W, M)``:
    whether any part of the segment lies in the window, and the largest and smallest
    distance of that part from the line (the distance is convex along a segment, so its
    largest value is at an end of the part).
    """
    lo = np.asarray(lo, dtype=float)[..., None]
    hi = np.asarray(hi, dtype=float)[..., None]
    za = (a - origin) @ direction
    zb = (b - origin) @ direction
    dz = zb - za
    flat = np.abs(dz) > 1e-15
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = np.where(flat, (lo - za) / dz, np.where(za >= lo, -np.inf, np.inf))
        t_hi = np.where(flat, (hi - za) / dz, np.where(za <= hi, np.inf, -np.inf))
    t0 = np.maximum(np.minimum(t_lo, t_hi), 0.0)
    t1 = np.minimum(np.maximum(t_lo, t_hi), 1.0)
    inside = t0 <= t1
    t0 = np.where(inside, t0, 0.0)
    t1 = np.where(inside, t1, 0.0)
    # perpendicular components
    wa = (a - origin) - za[:, None] * direction
    wd = (b - a) - dz[:, None] * direction
    rho0 = np.linalg.norm(wa + t0[..., None] * wd, axis=-1)
    rho1 = np.linalg.norm(wa + t1[..., None] * wd, axis=-1)
    ww = np.einsum("ij,ij->i", wd, wd)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(ww > 1e-18, -np.einsum("ij,ij->i", wa, wd) / ww, t0)
    ts = np.clip(ts, t0, t1)
    rho_s = np.linalg.norm(wa + ts[..., None] * wd, axis=-1)
    return inside, np.maximum(rho0, rho1), np.minimum(np.minimum(rho0, rho1), rho_s)


def _radial_need(sweeps: tuple[_Sweep, ...], origin: np.ndarray, direction: np.ndarray,
                 lo: float, hi: float, extra: float, outer: float, bands: int = 6) -> float:
    """Smallest inner radius r such that every swept capsule stays ``extra`` (m) from the
    region ``{lo <= z <= hi, r <= rho <= outer}`` about the line ``origin + z direction``
    (a pipe's staves, a plate around its hole); 0 if nothing is near it.

    With ``gap = capsule radius + extra``, a piece of a capsule's axis whose axial
    coordinate lies in ``[lo, hi]`` must keep ``rho <= r - gap``; beyond the ends, at axial
    distance ``dz`` in ``(0, gap)``, it needs only ``r - rho >= sqrt(gap^2 - dz^2)`` (taken on
    ``bands`` sub-windows, each with its nearer ``dz``); a piece whose smallest ``rho`` is at
    least ``outer +`` its gap is clear on the outside. All ``2 bands + 1`` windows of a
    sweep are measured in one pass (:func:`_course_kernels.radial_need`, which computes
    :func:`_line_window` segment by segment).
    """
    need = 0.0
    for sw in sweeps:
        gap = sw.reach + extra
        windows = [(lo, hi, gap)]
        for k in range(bands):
            dz0, dz1 = gap * k / bands, gap * (k + 1) / bands
            g = math.sqrt(max(gap * gap - dz0 * dz0, 0.0))
            windows += [(hi + dz0, hi + dz1, g), (lo - dz1, lo - dz0, g)]
        w_lo, w_hi, g = (np.array(v) for v in zip(*windows, strict=True))
        need = max(need, float(_ck.radial_need(sw.a, sw.b, origin, direction, lo - gap,
                                               hi + gap, w_lo, w_hi, g, float(outer))))
    return need


#: Segments per bounding sphere of a sweep (:func:`_course_kernels.blocks`): one link's
#: pieces over this many consecutive sweep feeds.
_BLOCK = 16


@dataclass(frozen=True)
class _Sweep:
    """Part of the reference body as capsules of ``radius`` about segments ``[a, b]``
    (``(M, 3)`` each) over the reference feeds; ``grid_margin`` (m) covers the motion
    between the grid's feeds. ``order`` ``(M,)`` lists the segments one link (or piece)
    at a time over consecutive feeds, in blocks of ``_BLOCK`` with bounding spheres
    ``block_centre`` ``(K, 3)`` m and ``block_radius`` ``(K,)`` m. ``reach`` (m) is how
    far from the axes the design keeps its common distance (:func:`_extra`, which holds the
    first sweep's ``grid_margin``): ``radius``, plus what this sweep's ``grid_margin``
    exceeds the first one's by."""

    a: np.ndarray
    b: np.ndarray
    radius: float
    grid_margin: float
    half_length: float
    order: np.ndarray = field(repr=False)
    block_centre: np.ndarray = field(repr=False)
    block_radius: np.ndarray = field(repr=False)
    reach: float = 0.0

    @classmethod
    def make(cls, a, b, radius, grid_margin, half_length, order, *,
             base_margin: float | None = None) -> _Sweep:
        a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
        order = np.ascontiguousarray(order, dtype=np.int64)
        centre, rad = _ck.blocks(a, b, order, _BLOCK)
        excess = 0.0 if base_margin is None else max(grid_margin - base_margin, 0.0)
        return cls(a, b, radius, grid_margin, half_length, order, centre, rad,
                   radius + excess)

    def axis_distance(self, p0: np.ndarray, p1: np.ndarray, bound: float) -> float:
        """Smallest distance from the segment ``[p0, p1]`` to the swept segments' axes, or
        ``bound`` if none is nearer than ``bound`` (blocks whose bounding sphere is no
        nearer than the best so far are skipped: exact)."""
        return float(_ck.axis_distance(np.asarray(p0, dtype=float), np.asarray(p1, dtype=float),
                                       self.a, self.b, self.order, _BLOCK, self.block_centre,
                                       self.block_radius, float(bound)))


def _sweeps(kp: np.ndarray, robot: RobotConfig, *,
            base_margin: float | None = None) -> tuple[_Sweep, ...]:
    """The reference body, key points ``kp`` ``(F, n+1, 3)`` m over the sweep's feeds
    (:func:`_sweep_key_points`; or any sequence of configurations, each near the one
    before), as two families of capsules, as the simulator builds each link:
    the disc zones (``[0, h/2 + t/2]`` and ``[L - h/2 - t/2, L]`` along the link: the
    universal joint's cross, a joint disc, the end effector) of radius ``disc_diameter / 2``,
    with the carriage behind K1; and the link tube between them, of radius
    ``link_diameter / 2``. The MuJoCo check of every course confirms the geometry.
    ``base_margin``: the ``grid_margin`` of the sweeps these join (their ``reach`` then
    covers their own margin beyond it); None for the first sweeps of a design."""
    k0 = kp[:, :-1].reshape(-1, 3)
    k1 = kp[:, 1:].reshape(-1, 3)
    L = robot.link_length
    u = (k1 - k0) / L
    zone = robot.disc_spacing / 2 + robot.disc_thickness / 2
    m0, m1 = k0 + zone * u, k1 - zone * u
    # the carriage and base disc behind K1 on the feed line (within one link length)
    back = kp[:, 0] - np.array([L, 0.0, 0.0])
    disc_a = np.concatenate([k0, m1, back])
    disc_b = np.concatenate([m0, k1, kp[:, 0]])
    # every body point moves at most as far as the farther of its link's ends between two
    # grid feeds; any feed in between is within about half of that of a grid configuration
    move = np.linalg.norm(np.diff(kp, axis=0), axis=-1).max() if len(kp) > 1 else 0.0
    margin = 0.6 * float(move)
    # one link at a time over consecutive feeds: the blocks of _Sweep are compact
    n_f, n = kp.shape[0], kp.shape[1] - 1
    by_link = np.arange(n_f * n).reshape(n_f, n).T.reshape(-1)
    disc_order = np.concatenate([by_link, n_f * n + by_link, 2 * n_f * n + np.arange(n_f)])
    discs = _Sweep.make(disc_a, disc_b, robot.disc_diameter / 2, margin, L / 2, disc_order,
                        base_margin=base_margin)
    tube = _Sweep.make(m0, m1, robot.link_diameter / 2, margin, L / 2 - zone, by_link,
                       base_margin=base_margin)
    return discs, tube


def _extra(sweeps: tuple[_Sweep, ...], clearance: float) -> float:
    """The distance (m) to keep between the capsules (out to each sweep's ``reach``) and an
    obstacle."""
    return clearance + sweeps[0].grid_margin + _TOL


def _grid_rows(table: ReferenceTable, max_feed: float, step: float) -> np.ndarray:
    """Every k-th row of ``table``'s grid below ``max_feed`` (k d <= ``step`` at the
    largest k), from row 0."""
    k = max(1, int(math.floor(step / table.spacing + 1e-9)))
    rows = np.arange(0, len(table.feeds), k)
    return rows[table.feeds[rows] < max_feed - 1e-12]


def _grid_feeds(table: ReferenceTable, max_feed: float, step: float) -> np.ndarray:
    """The feeds of :func:`_grid_rows` and ``max_feed`` itself: ``(F,)`` m, from 0."""
    return np.append(table.feeds[_grid_rows(table, max_feed, step)], max_feed)


def _reference(path: Path, robot: RobotConfig, max_feed: float) -> ReferenceTable:
    """The exact tip-following of a course tabulated to ``max_feed``: its follower also
    serves the sweep (:func:`_sweep_key_points`), the MuJoCo check and
    :attr:`Course.reference`."""
    return ReferenceTable(path, robot, max_feed=max_feed, resolution=_TABLE_RESOLUTION)


def _sweep_key_points(table: ReferenceTable, max_feed: float) -> np.ndarray:
    """Key points ``(F, n+1, 3)`` m of the exact tip-following at the sweep's feeds
    (``_grid_feeds(table, max_feed, _SWEEP_STEP)``), read off ``table`` (the same records
    :func:`~cdslm_gym.tipfollow.follow_feeds` replays): the body the obstacles are
    designed against, without the metrics of a :class:`TipFollowResult`."""
    rows = _grid_rows(table, max_feed, _SWEEP_STEP)
    if table.feeds[-1] == max_feed:
        last = table.key_points[-1]
    else:
        last = table.follower.key_points(max_feed)
    return np.concatenate([table.key_points[rows], last[None]])


# ---------------------------------------------------------------------------------------------
# Courses
# ---------------------------------------------------------------------------------------------


def _plain(obj):
    """Tuples -> lists and numpy scalars/arrays -> Python floats/lists, recursively."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def obstacle_to_dict(obstacle) -> dict:
    """An obstacle as a plain YAML-friendly dict with a ``"type"`` key, the inverse of
    :func:`cdslm_gym.sim.obstacle_from_dict`."""
    for cls, name in _OBSTACLE_TYPES.items():
        if isinstance(obstacle, cls):
            return {"type": name, **_plain(dataclasses.asdict(obstacle))}
    raise TypeError(f"obstacle must be one of {[c.__name__ for c in _OBSTACLE_TYPES]}, "
                    f"got {type(obstacle).__name__}")


@dataclass(frozen=True, eq=False)
class Course:
    """A reference path, the obstacles around it and the exact tip-following through them.

    Attributes:
        kind: one of :data:`COURSE_KINDS`.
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
            _sweep_key_points(self.reference_table, self.max_feed)
        sweeps = _sweeps(kp, self.robot)
        if self.extra_configurations is not None:
            sweeps += _configuration_sweeps(self.extra_configurations, self.robot)
        return [(np.stack([sw.a, sw.b], axis=1), sw.radius) for sw in sweeps]

    def to_dict(self) -> dict:
        """Plain, YAML-friendly description (SI units): kind, max_feed, clearance,
        min_clearance, the robot's fields, the path's parameters and the obstacles."""
        return {
            "kind": self.kind,
            "max_feed": float(self.max_feed),
            "clearance": float(self.clearance),
            "min_clearance": float(self.min_clearance),
            "robot": _plain(self.robot.to_dict()),
            "path": _plain(self.path_spec),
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
        robot = _robot(robot)
        kind = data["kind"]
        if kind not in COURSE_KINDS:
            raise ValueError(f"data['kind'] must be one of {COURSE_KINDS}, got {kind!r}")
        max_feed = _max_feed(data["max_feed"], robot)
        spec = _plain(dict(data["path"]))
        path = path_from_dict(spec)
        obstacles = [obstacle_from_dict(dict(o)) if isinstance(o, Mapping) else o
                     for o in data["obstacles"]]
        scene = Scene(obstacles=tuple(obstacles))
        table = _reference(path, robot, max_feed)
        return cls(kind, path, scene, max_feed, float(data["clearance"]), robot, None,
                   spec, float(data.get("min_clearance", math.nan)), table)


def _course_reference(course: Course) -> TipFollowResult:
    """:attr:`Course.reference` made from the course's table: its follower already holds
    every record, so this costs the result's metrics only."""
    table = course.reference_table
    feeds = _grid_feeds(table, course.max_feed, _SWEEP_STEP)
    return follow_feeds(table.follower, feeds, step=float(feeds[1] - feeds[0]))


# a Course made with reference=None drops the field from its __dict__ (__post_init__):
# the attribute then falls through to this cached property, computed once on first access
Course.reference = functools.cached_property(_course_reference)
Course.reference.__set_name__(Course, "reference")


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
    rng = _rng(rng)
    robot = _robot(robot)
    if kind is not None and kind not in COURSE_KINDS:
        raise ValueError(f"kind must be one of {COURSE_KINDS} or None, got {kind!r}")
    clearance = check_real("clearance", clearance, low=0.0, high=0.1, low_open=True)
    max_feed = _max_feed(max_feed, robot)
    if n_obstacles is not None:
        n_obstacles = check_int("n_obstacles", n_obstacles, low=1, high=50)
    lead_in = check_real("lead_in", lead_in, low=0.0, high=0.5 * max_feed)
    max_tries = check_int("max_tries", max_tries, low=1, high=100)
    if not isinstance(verify, bool):
        raise TypeError(f"verify must be a bool, got {verify!r}")
    if kind is None:
        kind = COURSE_KINDS[int(rng.integers(len(COURSE_KINDS)))]

    failures = []
    for _ in range(max_tries):
        if kind == "pipe":
            made = _pipe_course(rng, robot, clearance, max_feed, also_clear)
        elif kind == "plates":
            made = _plates_course(rng, robot, clearance, max_feed,
                                  3 if n_obstacles is None else n_obstacles, lead_in,
                                  also_clear)
        else:
            made = _forest_course(rng, robot, clearance, max_feed,
                                  10 if n_obstacles is None else n_obstacles, lead_in,
                                  also_clear)
        if isinstance(made, str):
            failures.append(made)
            continue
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
            failures.append(f"build_model: {exc}")
            continue
        if contacts == 0 and dist >= clearance:
            return Course(kind, path, scene, max_feed, clearance, robot, None, spec, dist,
                          table, extra)
        failures.append(f"MuJoCo clearance {dist:.6f} m with {contacts} contacts")
    raise RuntimeError(f"make_obstacle_course(kind={kind!r}) found no valid course in "
                       f"max_tries={max_tries} draws: {failures}")


def course_clearance(path: Path, scene: Scene, robot: RobotConfig | None = None, *,
                     max_feed: float | None = None, step: float = _VERIFY_STEP,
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
    robot = _robot(robot)
    max_feed = _max_feed(max_feed, robot)
    step = check_real("step", step, low=0.0, high=robot.link_length, low_open=True)
    distmax = check_real("distmax", distmax, low=0.0, high=1e3, low_open=True)
    if extra is not None:
        extra = _configurations("extra", extra, robot)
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
        rows = _grid_rows(reference, max_feed, step)
        feeds = reference.feeds[rows].tolist() + [max_feed]
        angles = list(reference.joint_angles[rows]) + [follower.joint_angles(max_feed)]
    else:
        follower = TipFollower(path, robot, method="exact")
        h, n = _feed_grid(max_feed, step)
        feeds = [min(i * h, max_feed) for i in range(n + 1)]
        angles = [follower.joint_angles(f) for f in feeds]
    if extra is not None:
        feeds = list(feeds) + extra[0].tolist()
        angles = list(angles) + list(extra[1])
    # dry and with the default drive: the geometry is all the check needs, and the model is
    # then the one the kinematic env builds (build_model keeps it for that second call)
    model = build_model(robot, scene, water=None, physics=RobotPhysics())
    index = ModelIndex.from_model(model, robot, scene)
    data = mujoco.MjData(model)
    query = DistanceQuery.for_scene(model, index, scene)
    is_robot = np.zeros(model.ngeom, dtype=bool)
    is_robot[index.robot_geoms] = True
    is_obstacle = np.zeros(model.ngeom, dtype=bool)
    is_obstacle[index.world_geoms] = True
    # MuJoCo makes a contact only for a pair nearer than its margin (the collider's
    # distance is within a fraction of a millimetre of mj_geomDistance's): while the
    # smallest distance so far (a lower bound on this feed's) stays above the largest
    # margin plus 2 mm, no robot-obstacle contact can arise and mj_collision is skipped
    pairs = index.robot_geoms, index.world_geoms
    no_contact_above = 2e-3 + max((float(model.geom_margin[g].max()) for g in pairs
                                   if g.size), default=0.0) + float(model.opt.o_margin) * \
        bool(model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_OVERRIDE)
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


# --------------------------------------------------------------------------- pipe


def _pipe_course(rng, robot: RobotConfig, clearance: float, max_feed: float, also_clear):
    L = robot.link_length
    lead_in = float(rng.uniform(L, 2 * L))
    radius = float(rng.uniform(0.25, 0.6))
    angle = float(rng.uniform(math.radians(30.0), math.radians(120.0)))
    psi = float(rng.uniform(0.0, 2 * math.pi))
    toward = np.array([0.0, math.cos(psi), math.sin(psi)])
    after = max(0.1, max_feed + 0.1 - lead_in - radius * angle)
    spec = {"type": "bend", "lead_in": lead_in, "radius": radius, "angle": angle,
            "after": after, "toward": toward}
    spec = _plain(spec)
    path = bend_path(lead_in, radius, angle, after, toward=toward)
    try:
        reference = _reference(path, robot, max_feed)
    except ValueError as exc:
        return f"pipe reference: {exc}"
    made = _design_sweeps(path, reference, robot, max_feed, also_clear)
    if isinstance(made, str):
        return made
    sweeps, extra_configs = made
    wall, n_staves = 0.005, 16
    n_seg = max(2, math.ceil(angle / math.radians(5.0)))
    kwargs = dict(bend_radius=radius, bend_angle=angle, wall_thickness=wall,
                  before=lead_in - _PORT_GAP, after=after, n_segments=n_seg, n_staves=n_staves)
    start, direction = (_PORT_GAP, 0.0, 0.0), (1.0, 0.0, 0.0)
    centre = np.asarray(PipeSection.bend(start, direction, toward, inner_radius=0.01,
                                         **kwargs).centerline)
    bore = _pipe_bore(centre, sweeps, clearance, wall, n_staves)
    if bore + wall >= radius:
        return f"pipe bore {bore:.4f} m too wide for bend radius {radius:.4f} m"
    pipe = PipeSection.bend(start, direction, toward, inner_radius=bore, name="pipe", **kwargs)
    return path, spec, [pipe], reference, extra_configs


def _pipe_bore(centre: np.ndarray, sweeps: tuple[_Sweep, ...], clearance: float,
               wall: float, n_staves: int) -> float:
    """Smallest bore radius keeping the staves (as :class:`PipeSection` builds them) at
    ``clearance`` (plus margins) from every swept capsule.

    The staves of centre-line segment i lie where its axial coordinate is within
    ``[-ext, len + ext]`` (``ext = (r + wall) tan(turn / 2)`` at an inner point) and the
    distance from its axis within ``[r, (r + wall) / cos(pi / n_staves)]``
    (:func:`_radial_need`). The extensions grow with r: iterate until r covers what it needs.
    """
    extra = _extra(sweeps, clearance)
    seg = np.diff(centre, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    dirs = seg / lengths[:, None]
    cos_turn = np.clip(np.sum(dirs[1:] * dirs[:-1], axis=1), -1.0, 1.0)
    half_turn = np.arccos(cos_turn) / 2
    r = max(sw.reach for sw in sweeps) + extra
    for _ in range(20):
        ext_at = (r + wall) * np.tan(half_turn)
        r_out = (r + wall) / math.cos(math.pi / n_staves)
        need = 0.0
        for i in range(len(dirs)):
            e0 = ext_at[i - 1] if i > 0 else 0.0
            e1 = ext_at[i] if i < len(dirs) - 1 else 0.0
            need = max(need, _radial_need(sweeps, centre[i], dirs[i], -e0, lengths[i] + e1,
                                          extra, r_out))
        if need <= r:
            break
        r = need + 1e-4  # the extensions change slowly with r: a little more settles it
    return r + 1e-6


# --------------------------------------------------------------------------- plates


def _design_sweeps(path, reference, robot, max_feed, also_clear):
    """The swept capsules a course is designed against: the reference body's
    (:func:`_sweep_key_points`) and, with ``also_clear``, those of the configurations it
    returns (:func:`make_obstacle_course`). Returns ``(sweeps, (feeds, angles) or None)``,
    or a string saying why ``also_clear`` gave none."""
    sweeps = _sweeps(_sweep_key_points(reference, max_feed), robot)
    if also_clear is None:
        return sweeps, None
    try:  # a ValueError from also_clear fails this draw; a bad return value raises
        value = also_clear(path, reference, max_feed)
    except ValueError as exc:
        return f"also_clear: {exc}"
    configs = _configurations("also_clear's return value", value, robot)
    return sweeps + _configuration_sweeps(configs, robot, sweeps[0].grid_margin), configs


def _configuration_sweeps(configs, robot, base_margin: float | None = None):
    """:func:`_sweeps` of the configurations ``(feeds (M,), angles (M, 2n))``, placed by
    forward kinematics."""
    feeds, angles = configs
    return _sweeps(key_points(angles, robot, feed=feeds), robot, base_margin=base_margin)


def _configurations(name: str, value, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """``value`` as ``(feeds (M,), angles (M, 2n))`` float arrays, finite, M >= 1, the
    feeds within [0, n L]: else ValueError (TypeError for what is not numbers) naming
    ``name``."""
    try:
        feeds, angles = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (feeds (M,), joint angles (M, "
                         f"{robot.n_joints})), got {type(value).__name__}") from None
    feeds = as_float_array(f"{name}[0] (feeds)", feeds)
    angles = as_float_array(f"{name}[1] (joint angles)", angles)
    if feeds.ndim != 1 or feeds.size == 0 or angles.shape != (feeds.size, robot.n_joints):
        raise ValueError(f"{name} must be feeds (M,) with M >= 1 and joint angles (M, "
                         f"{robot.n_joints}), got shapes {feeds.shape} and {angles.shape}")
    if feeds.min() < 0.0 or feeds.max() > robot.total_length:
        raise ValueError(f"{name}: feeds must be within [0, {robot.total_length}] m, got "
                         f"[{feeds.min()}, {feeds.max()}]")
    return feeds, angles


def _smooth_path_sweeps(rng, robot, clearance, max_feed, lead_in, also_clear):
    """The start of the plates and forest designs: a random smooth path, its exact
    tip-following reference, the swept capsules (:func:`_design_sweeps`) and the extra
    room that keeps ``clearance`` to them. Returns ``(path, reference, sweeps, extra,
    extra_configs)``, or a string saying why ``also_clear`` gave no configurations."""
    path = random_smooth_path(rng, robot=robot, max_feed=max_feed, lead_in=lead_in)
    reference = _reference(path, robot, max_feed)
    made = _design_sweeps(path, reference, robot, max_feed, also_clear)
    if isinstance(made, str):
        return made
    sweeps, extra_configs = made
    return path, reference, sweeps, _extra(sweeps, clearance), extra_configs


def _plates_course(rng, robot, clearance, max_feed, n_plates, lead_in, also_clear):
    made = _smooth_path_sweeps(rng, robot, clearance, max_feed, lead_in, also_clear)
    if isinstance(made, str):
        return made
    path, reference, sweeps, extra, extra_configs = made
    thickness = 0.01
    s_lo, s_hi = 0.15, max_feed - 0.05
    if s_hi <= s_lo:
        return f"max_feed {max_feed} m leaves no room for plates"
    width = (s_hi - s_lo) / n_plates
    plates = []
    for k in range(n_plates):
        for _ in range(20):
            s = s_lo + width * (k + rng.uniform(0.2, 0.8))
            plate = _plate_at(path, sweeps, s, extra, thickness, name=f"plate_{k}")
            if plate is not None:
                plates.append(plate)
                break
        else:
            return f"no room for plate {k}"
    return path, _spline_spec(path), plates, reference, extra_configs


def _plate_frame(normal: np.ndarray) -> np.ndarray:
    """Columns: width axis, height axis, normal, as :class:`PlateWithHole` builds them."""
    up = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    v = _unit(up - np.dot(up, normal) * normal)
    return np.stack([np.cross(v, normal), v, normal], axis=1)


def _plate_at(path: Path, sweeps: tuple[_Sweep, ...], s: float, extra: float,
              thickness: float, name: str) -> PlateWithHole | None:
    """A plate across the path at arc ``s`` whose hole clears the sweep by ``extra``, or
    None where there is no room for one."""
    c0 = path.point_at(s)
    n = path.tangent_at(s)
    frame = _plate_frame(n)
    # the ends of the capsules' axis pieces within their gap of the plate's slab, near this
    # crossing of the path: the hole goes round them
    ends = []
    for sw in sweeps:
        gap = sw.reach + extra
        lo, hi = -thickness / 2 - gap, thickness / 2 + gap
        za, zb = (sw.a - c0) @ n, (sw.b - c0) @ n
        keep = (np.maximum(za, zb) >= lo) & (np.minimum(za, zb) <= hi)
        a, b, za, zb = sw.a[keep], sw.b[keep], za[keep], zb[keep]
        dz = zb - za
        with np.errstate(divide="ignore", invalid="ignore"):
            t_lo = np.where(np.abs(dz) > 1e-15, (lo - za) / dz, -np.inf)
            t_hi = np.where(np.abs(dz) > 1e-15, (hi - za) / dz, np.inf)
        t0 = np.clip(np.minimum(t_lo, t_hi), 0.0, 1.0)
        t1 = np.clip(np.maximum(t_lo, t_hi), 0.0, 1.0)
        ends += [a + t0[:, None] * (b - a), a + t1[:, None] * (b - a)]
    uv = (np.concatenate(ends) - c0) @ frame[:, :2]
    uv = uv[np.linalg.norm(uv, axis=1) < 0.2]
    if len(uv) == 0:
        return None
    centre = c0 + frame[:, :2] @ _enclosing_centre(uv)
    hole = _radial_need(sweeps, centre, n, -thickness / 2, thickness / 2, extra, 0.2)
    n_seg = 24
    ring = hole * math.sqrt(2.0) / math.cos(math.pi / n_seg)
    size = max(0.3, 2.0 * ring + 0.06)
    # with the whole plate (out to its half-diagonal) the body must not need a larger hole:
    # it would cross the plate somewhere else
    if _radial_need(sweeps, centre, n, -thickness / 2, thickness / 2, extra,
                    size / math.sqrt(2.0)) > hole + 1e-12:
        return None
    corners = np.array([[su * size / 2, sv * size / 2, sn * thickness / 2]
                        for su in (-1, 1) for sv in (-1, 1) for sn in (-1, 1)]) @ frame.T
    if (centre[0] + corners[:, 0]).min() <= MIN_OBSTACLE_X:
        return None
    return PlateWithHole(tuple(centre), size, size, thickness, hole + 1e-6, normal=tuple(n),
                         n_segments=n_seg, name=name)


def _enclosing_centre(pts: np.ndarray) -> np.ndarray:
    """Centre of (nearly) the smallest circle around 2-D points ``(m, 2)``."""
    c0 = 0.5 * (pts.min(axis=0) + pts.max(axis=0))

    def radius(c):
        return float(np.sqrt(((pts - c) ** 2).sum(axis=1).max()))

    res = minimize(radius, c0, method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-7, "maxiter": 400})
    return res.x if radius(res.x) <= radius(c0) else c0


# --------------------------------------------------------------------------- forest


def _forest_course(rng, robot, clearance, max_feed, n_posts, lead_in, also_clear):
    made = _smooth_path_sweeps(rng, robot, clearance, max_feed, lead_in, also_clear)
    if isinstance(made, str):
        return made
    path, reference, sweeps, extra, extra_configs = made
    max_offset = 0.3
    posts: list[Cylinder] = []
    axes: list[tuple[np.ndarray, np.ndarray, float]] = []
    for k in range(n_posts):
        for _ in range(10):
            s = float(rng.uniform(0.05, max_feed))
            r_c = float(rng.uniform(0.01, 0.03))
            length = float(rng.uniform(0.2, 0.5))
            beta = float(rng.uniform(-math.pi / 4, math.pi / 4))
            slack = float(rng.uniform(0.0, 0.03))
            p, t = path.point_at(s), path.tangent_at(s)
            u = _perpendicular_unit(t, rng)
            axis = math.cos(beta) * np.cross(t, u) + math.sin(beta) * t
            half = 0.5 * length * axis
            # the axis slides out along u from the path point until it is far enough from
            # the swept axes; the distance is 1-Lipschitz in the offset, so stepping by the
            # shortfall never passes the first offset that is far enough (sphere tracing)
            d = 0.0
            for _ in range(100):
                c = p + d * u
                short = 0.0
                for sw in sweeps:
                    need = r_c + sw.reach + extra + slack
                    short = max(short, need - sw.axis_distance(c - half, c + half, need))
                if short <= 0.0:
                    break
                d += short + 1e-6
                if d > max_offset:
                    break
            else:
                continue
            if d > max_offset:
                continue
            a0, a1 = c - half, c + half
            if min(a0[0], a1[0]) - r_c <= MIN_OBSTACLE_X:
                continue
            if any(_ck.segment_distance(a0, a1, b0, b1) <= r_c + rb + 0.005
                   for b0, b1, rb in axes):
                continue
            axes.append((a0, a1, r_c))
            posts.append(Cylinder(tuple(c), r_c, length, axis=tuple(axis), name=f"post_{k}"))
            break
    if len(posts) < max(1, n_posts // 2):
        return f"only {len(posts)} of {n_posts} posts fit"
    return path, _spline_spec(path), posts, reference, extra_configs
