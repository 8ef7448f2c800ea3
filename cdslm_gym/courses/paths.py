"""Random reference paths of the courses: :func:`random_smooth_path` (a random walk of
bounded turning, splined, kept where the exact tip-following follows it within the joint
limits) and :func:`bend_path` (a pipe bend's centre line); :func:`path_from_dict` rebuilds
either from a course's dict. Units SI, frames as DESIGN.md (the entry port at the origin,
feed along +x). Randomness only through the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping

import numpy as np

from cdslm_gym.core.paths import ParametricPath, Path, SplinePath, with_recipe
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import as_float_array, check_int, check_real
from cdslm_gym.sim.scene import to_plain
from cdslm_gym.tipfollow import PathTooShortError, TipFollower

__all__ = ["random_smooth_path", "check_path_options", "PATH_OPTIONS", "bend_path",
           "path_from_dict"]

#: Feed step (m) of the check in :func:`random_smooth_path` (the env's usual step).
_PATH_CHECK_STEP = 0.006


#: The shape arguments of :func:`random_smooth_path` an env's ``path_options`` may set.
PATH_OPTIONS = ("length", "lead_in", "segment", "max_turn", "max_initial_angle",
                "max_heading", "max_joint_angle")


def check_path_options(options, robot: RobotConfig | None = None,
                       max_feed: float | None = None) -> dict[str, float]:
    """``options`` (a mapping of :data:`PATH_OPTIONS` names to values, or None) checked
    as :func:`random_smooth_path` checks its arguments, before any path is drawn: a
    plain ``{name: float}`` in the order of :data:`PATH_OPTIONS` (empty for None).

    Raises:
        TypeError: ``options`` is not a mapping.
        ValueError: a name not in :data:`PATH_OPTIONS`, or a value out of its range.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"path_options must be a mapping of random_smooth_path's shape "
                        f"arguments {PATH_OPTIONS}, got {type(options).__name__}")
    unknown = sorted(set(options) - set(PATH_OPTIONS))
    if unknown:
        raise ValueError(f"path_options has unknown names {unknown}: allowed {PATH_OPTIONS}")
    robot = as_robot(robot)
    max_feed = course_max_feed(max_feed, robot)
    defaults = {name: p.default for name, p in
                inspect.signature(random_smooth_path).parameters.items()}
    shape = _shape_arguments(max_feed, robot, **{name: options.get(name, defaults[name])
                                                 for name in PATH_OPTIONS})
    return {name: float(shape[name]) for name in PATH_OPTIONS if name in options}


def check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator (e.g. np.random.default_rng(0)), "
                        f"got {type(rng).__name__}")
    return rng


def course_max_feed(max_feed, robot: RobotConfig) -> float:
    if max_feed is None:
        return 0.75 * robot.total_length
    return check_real("max_feed", max_feed, low=0.0, high=robot.total_length, low_open=True)


def feed_grid(max_feed: float, step: float) -> tuple[float, int]:
    """A step no larger than ``step`` that divides ``max_feed``, and the number of steps."""
    n = max(1, math.ceil(max_feed / step - 1e-9))
    return max_feed / n, n


def unit_vector(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def perpendicular_unit(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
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


def _spline(waypoints: np.ndarray, start_tangent: np.ndarray, resolution: float,
            tabulation=None) -> SplinePath:
    """C2 spline through ``waypoints`` with the given unit start tangent and a natural end
    (``tabulation``: its dense grid from an earlier construction, as SplinePath's)."""
    bc = ((1, np.asarray(start_tangent, dtype=float)), (2, np.zeros(3)))
    return SplinePath(waypoints, bc_type=bc, resolution=resolution, name="random smooth path",
                      tabulation=tabulation)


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
    rng = check_rng(rng)
    robot = as_robot(robot)
    max_feed = course_max_feed(max_feed, robot)
    walk = _shape_arguments(max_feed, robot, length=length, lead_in=lead_in, segment=segment,
                            max_turn=max_turn, max_initial_angle=max_initial_angle,
                            max_heading=max_heading, max_joint_angle=max_joint_angle)
    max_joint_angle = walk.pop("max_joint_angle")
    resolution = check_real("resolution", resolution, low=0.0, high=0.05, low_open=True)
    max_tries = check_int("max_tries", max_tries, low=1, high=10000)

    step, n_steps = feed_grid(max_feed, _PATH_CHECK_STEP)
    reasons: dict[str, int] = {}
    for _ in range(max_tries):
        waypoints, h0 = _random_walk(rng, **walk)
        path = _spline(waypoints, h0, resolution)
        path.start_tangent = h0
        why = _path_rejection(path, robot, step=step, n_steps=n_steps,
                              max_heading=walk["max_heading"], max_joint_angle=max_joint_angle)
        if why is None:
            return path
        reasons[why] = reasons.get(why, 0) + 1
    raise RuntimeError(
        f"random_smooth_path found no followable path in max_tries={max_tries} draws "
        f"(rejections: {reasons}); raise max_joint_angle or max_tries, or lower max_turn")


def _shape_arguments(max_feed: float, robot: RobotConfig, *, max_joint_angle,
                     **walk) -> dict[str, float]:
    """:func:`random_smooth_path`'s shape arguments (:data:`PATH_OPTIONS`) checked: the
    walk's (:func:`_walk_arguments`) and ``max_joint_angle``, in (0, joint_limit]."""
    out = _walk_arguments(max_feed, **walk)
    out["max_joint_angle"] = check_real("max_joint_angle", max_joint_angle, low=0.0,
                                        high=robot.joint_limit, low_open=True)
    return out


def _walk_arguments(max_feed: float, *, length, lead_in, segment, max_turn, max_initial_angle,
                    max_heading) -> dict[str, float]:
    """:func:`random_smooth_path`'s walk arguments checked (``length`` default
    ``max_feed + 0.15`` m), as :func:`_random_walk`'s keyword arguments."""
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
    return dict(length=length, lead_in=lead_in, segment=segment, max_turn=max_turn,
                max_initial_angle=max_initial_angle, max_heading=max_heading)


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
                k = unit_vector(k)
                a = 0.5 * max_turn
                h_new = math.cos(a) * h + math.sin(a) * k
                omega = a * k
        h = unit_vector(h_new)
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
        follower.solve_many(feeds)  # the records f, f - L, .. in blocks of a link length
        for f in feeds:
            # joint_angles = check_real (f is a float <= max_feed + 1e-9) + the replay: bitwise
            largest = max(largest, float(np.abs(follower.joint_angles(f)).max()))
    except PathTooShortError:
        return "too short"
    if largest > max_joint_angle:
        return "joint angle"
    return None


def bend_path(lead_in: float, radius: float, angle: float, after: float, *,
              toward=(0.0, 1.0, 0.0), resolution: float = 2.5e-4,
              tabulation=None) -> ParametricPath:
    """A pipe-bend centre line from the origin: ``lead_in`` m straight along +x, a circular
    arc of ``radius`` m through ``angle`` rad turning toward ``toward`` (its part across +x),
    then ``after`` m straight. Tangent-continuous; parametrised by arc length.

    (:func:`~cdslm_gym.core.paths.arc_path` is the planar case without the straight run after.)

    Args:
        lead_in: m, >= 0. radius: m, > 0. angle: rad, in (0, pi]. after: m, >= 0.
        toward: (3,) the side the bend turns to; must not be parallel to +x.
        tabulation: the dense grid of an earlier construction of the same bend
            (:attr:`Path.tabulation <cdslm_gym.core.path_base.Path.tabulation>`), taken
            instead of recomputed (a course cache stores it).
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
    t = unit_vector(t)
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
                          name=f"bend R={radius:.3g} angle={math.degrees(angle):.0f} deg",
                          tabulation=tabulation)
    # pickles as this call (its curve functions are closures), like paths.py's constructors
    return with_recipe(path, bend_path, lead_in=lead_in, radius=radius, angle=angle,
                       after=after, toward=tuple(t.tolist()), resolution=resolution)


def path_from_dict(spec: Mapping, *, resolution: float = 2.5e-4, tabulation=None) -> Path:
    """Rebuild a course path from :meth:`Course.to_dict`'s ``"path"`` entry:
    ``{"type": "spline", "waypoints": (m, 3), "start_tangent": (3,)}`` or
    ``{"type": "bend", "lead_in", "radius", "angle", "after", "toward": (3,)}`` (SI units).
    ``tabulation``: a spline's dense grid from its first construction
    (:attr:`Path.tabulation <cdslm_gym.core.path_base.Path.tabulation>`), taken instead of
    recomputed (the same path, about 3-10 ms sooner)."""
    if not isinstance(spec, Mapping):
        raise TypeError(f"spec must be a mapping, got {type(spec).__name__}")
    kind = spec.get("type")
    if kind == "spline":
        w = as_float_array("spec['waypoints']", spec["waypoints"], last_dim=3, min_ndim=2)
        h0 = as_float_array("spec['start_tangent']", spec["start_tangent"], last_dim=3)
        path = _spline(w, h0, resolution, tabulation)
        path.start_tangent = h0
    elif kind == "bend":
        path = bend_path(spec["lead_in"], spec["radius"], spec["angle"], spec["after"],
                         toward=spec["toward"], resolution=resolution, tabulation=tabulation)
    else:
        raise ValueError(f"spec['type'] must be 'spline' or 'bend', got {kind!r}")
    return path


def spline_spec(path: SplinePath) -> dict:
    return to_plain({"type": "spline", "waypoints": path.waypoints,
                   "start_tangent": path.start_tangent})
