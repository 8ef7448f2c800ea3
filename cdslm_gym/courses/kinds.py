"""The course designers, one per kind, each registered with
:func:`~cdslm_gym.courses.course.course_kind` (the order here is :data:`COURSE_KINDS`'s):

* ``"pipe"``: a pipe bend around a :func:`~cdslm_gym.courses.paths.bend_path`, its bore
  just wide enough for the reference body;
* ``"plates"``: walls with holes across a random smooth path;
* ``"forest"``: posts scattered around a random smooth path.

Each designs against the swept reference body (:mod:`cdslm_gym.courses.sweeps`);
:func:`~cdslm_gym.courses.make_obstacle_course` checks the result in MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.courses import kernels as _ck
from cdslm_gym.courses.course import course_kind
from cdslm_gym.courses.paths import (
    bend_path,
    perpendicular_unit,
    random_smooth_path,
    spline_spec,
    unit_vector,
)
from cdslm_gym.courses.sweeps import (
    Sweep,
    design_gap,
    design_sweeps,
    radial_need,
    tabulate_reference,
)
from cdslm_gym.sim import Cylinder, PipeSection, PlateWithHole
from cdslm_gym.sim.scene import to_plain

__all__ = ["MIN_OBSTACLE_X", "pipe_course", "plates_course", "forest_course"]

#: Every obstacle of a course lies at x > MIN_OBSTACLE_X (m): clear of the arm's start
#: configuration (x <= 0) and of the guide tube behind the port.
MIN_OBSTACLE_X = 0.02
#: Obstacles start this far along +x (m), beyond MIN_OBSTACLE_X.
_PORT_GAP = 0.03


@course_kind("pipe")
def pipe_course(rng, robot: RobotConfig, clearance: float, max_feed: float, *, n_obstacles,
                lead_in, also_clear):
    """Kind ``"pipe"`` (``n_obstacles`` and ``lead_in`` unused: the bend path has its own
    lead-in): :func:`~cdslm_gym.courses.make_obstacle_course`'s pipe bend."""
    L = robot.link_length
    lead_in = float(rng.uniform(L, 2 * L))
    radius = float(rng.uniform(0.25, 0.6))
    angle = float(rng.uniform(math.radians(30.0), math.radians(120.0)))
    psi = float(rng.uniform(0.0, 2 * math.pi))
    toward = np.array([0.0, math.cos(psi), math.sin(psi)])
    after = max(0.1, max_feed + 0.1 - lead_in - radius * angle)
    spec = {"type": "bend", "lead_in": lead_in, "radius": radius, "angle": angle,
            "after": after, "toward": toward}
    spec = to_plain(spec)
    path = bend_path(lead_in, radius, angle, after, toward=toward)
    try:
        reference = tabulate_reference(path, robot, max_feed)
    except ValueError as exc:
        return f"pipe reference: {exc}"
    made = design_sweeps(path, reference, robot, max_feed, also_clear)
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


def _pipe_bore(centre: np.ndarray, sweeps: tuple[Sweep, ...], clearance: float,
               wall: float, n_staves: int) -> float:
    """Smallest bore radius keeping the staves (as :class:`PipeSection` builds them) at
    ``clearance`` (plus margins) from every swept capsule.

    The staves of centre-line segment i lie where its axial coordinate is within
    ``[-ext, len + ext]`` (``ext = (r + wall) tan(turn / 2)`` at an inner point) and the
    distance from its axis within ``[r, (r + wall) / cos(pi / n_staves)]``
    (:func:`radial_need`). The extensions grow with r: iterate until r covers what it needs.
    """
    extra = design_gap(sweeps, clearance)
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
            need = max(need, radial_need(sweeps, centre[i], dirs[i], -e0, lengths[i] + e1,
                                          extra, r_out))
        if need <= r:
            break
        r = need + 1e-4  # the extensions change slowly with r: a little more settles it
    return r + 1e-6


# --------------------------------------------------------------------------- plates


def _smooth_path_sweeps(rng, robot, clearance, max_feed, lead_in, also_clear):
    """The start of the plates and forest designs: a random smooth path, its exact
    tip-following reference, the swept capsules (:func:`design_sweeps`) and the extra
    room that keeps ``clearance`` to them. Returns ``(path, reference, sweeps, extra,
    extra_configs)``, or a string saying why ``also_clear`` gave no configurations."""
    path = random_smooth_path(rng, robot=robot, max_feed=max_feed, lead_in=lead_in)
    reference = tabulate_reference(path, robot, max_feed)
    made = design_sweeps(path, reference, robot, max_feed, also_clear)
    if isinstance(made, str):
        return made
    sweeps, extra_configs = made
    return path, reference, sweeps, design_gap(sweeps, clearance), extra_configs


def _around_smooth_path(name: str, n_obstacles: int):
    """Decorator: register ``place(rng, max_feed, n_obstacles, path, sweeps, extra) ->
    obstacles (list) or a string saying why not`` as course kind ``name``, designed around
    :func:`_smooth_path_sweeps`'s random smooth path (the designer's signature and
    result as :func:`~cdslm_gym.courses.course.course_kind` says)."""

    def register(place):
        def design(rng, robot, clearance, max_feed, *, n_obstacles, lead_in, also_clear):
            made = _smooth_path_sweeps(rng, robot, clearance, max_feed, lead_in, also_clear)
            if isinstance(made, str):
                return made
            path, reference, sweeps, extra, extra_configs = made
            obstacles = place(rng, max_feed, n_obstacles, path, sweeps, extra)
            if isinstance(obstacles, str):
                return obstacles
            return path, spline_spec(path), obstacles, reference, extra_configs

        design.__name__, design.__qualname__ = place.__name__, place.__qualname__
        design.__doc__ = place.__doc__
        return course_kind(name, n_obstacles=n_obstacles)(design)

    return register


@_around_smooth_path("plates", n_obstacles=3)
def plates_course(rng, max_feed, n_obstacles, path, sweeps, extra):
    """Kind ``"plates"``: ``n_obstacles`` plates with holes across a random smooth path."""
    n_plates = n_obstacles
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
    return plates


def _plate_frame(normal: np.ndarray) -> np.ndarray:
    """Columns: width axis, height axis, normal, as :class:`PlateWithHole` builds them."""
    up = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    v = unit_vector(up - np.dot(up, normal) * normal)
    return np.stack([np.cross(v, normal), v, normal], axis=1)


def _plate_at(path: Path, sweeps: tuple[Sweep, ...], s: float, extra: float,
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
    hole = radial_need(sweeps, centre, n, -thickness / 2, thickness / 2, extra, 0.2)
    n_seg = 24
    ring = hole * math.sqrt(2.0) / math.cos(math.pi / n_seg)
    size = max(0.3, 2.0 * ring + 0.06)
    # with the whole plate (out to its half-diagonal) the body must not need a larger hole:
    # it would cross the plate somewhere else
    if radial_need(sweeps, centre, n, -thickness / 2, thickness / 2, extra,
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


@_around_smooth_path("forest", n_obstacles=10)
def forest_course(rng, max_feed, n_obstacles, path, sweeps, extra):
    """Kind ``"forest"``: ``n_obstacles`` posts beside a random smooth path."""
    n_posts = n_obstacles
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
            u = perpendicular_unit(t, rng)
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
    return posts
