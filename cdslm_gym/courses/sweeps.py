"""The reference body's swept volume, the geometry the course designers build around:
capsules about the links over a fine feed grid (:class:`Sweep`, :func:`body_sweeps`), the
inner radius a group of staves or a plate needs to keep a gap to them
(:func:`radial_need`), and the feed grids shared with the MuJoCo check. Points ``(M, 3)``
m; the per-segment formulas are the compiled kernels of :mod:`cdslm_gym.courses.kernels`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cdslm_gym.core.kinematics import key_points
from cdslm_gym.core.paths import Path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import as_float_array
from cdslm_gym.courses import kernels as _ck
from cdslm_gym.tipfollow import ReferenceTable

#: Extra distance (m) added to every designed gap: MuJoCo's convex distance accuracy and
#: rounding.
DESIGN_TOL = 5e-4
#: Feed step (m) of the reference sweep the obstacles are designed against.
SWEEP_STEP = 0.002
#: Grid spacing (m) of the course's :class:`~cdslm_gym.tipfollow.ReferenceTable` (the
#: environments' default ``reference_resolution``): the sweep and the MuJoCo check take
#: their feeds from this grid, so one follower's records serve all three.
TABLE_RESOLUTION = 5e-4


def radial_need(sweeps: tuple[Sweep, ...], origin: np.ndarray, direction: np.ndarray,
                 lo: float, hi: float, extra: float, outer: float, bands: int = 6) -> float:
    """Smallest inner radius r such that every swept capsule stays ``extra`` (m) from the
    region ``{lo <= z <= hi, r <= rho <= outer}`` about the line ``origin + z direction``
    (a pipe's staves, a plate around its hole); 0 if nothing is near it.

    With ``gap = capsule radius + extra``, a piece of a capsule's axis whose axial
    coordinate lies in ``[lo, hi]`` must keep ``rho <= r - gap``; beyond the ends, at axial
    distance ``dz`` in ``(0, gap)``, it needs only ``r - rho >= sqrt(gap^2 - dz^2)`` (taken on
    ``bands`` sub-windows, each with its nearer ``dz``); a piece whose smallest ``rho`` is at
    least ``outer +`` its gap is clear on the outside. All ``2 bands + 1`` windows of a
    sweep are measured in one pass (:func:`kernels.radial_need`, which computes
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


#: Segments per bounding sphere of a sweep (:func:`kernels.blocks`): one link's
#: pieces over this many consecutive sweep feeds.
_BLOCK = 16


@dataclass(frozen=True)
class Sweep:
    """Part of the reference body as capsules of ``radius`` about segments ``[a, b]``
    (``(M, 3)`` each) over the reference feeds; ``grid_margin`` (m) covers the motion
    between the grid's feeds. ``order`` ``(M,)`` lists the segments one link (or piece)
    at a time over consecutive feeds, in blocks of ``_BLOCK`` with bounding spheres
    ``block_centre`` ``(K, 3)`` m and ``block_radius`` ``(K,)`` m. ``reach`` (m) is how
    far from the axes the design keeps its common distance (:func:`design_gap`, which holds the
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
             base_margin: float | None = None) -> Sweep:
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


def body_sweeps(kp: np.ndarray, robot: RobotConfig, *,
            base_margin: float | None = None) -> tuple[Sweep, ...]:
    """The reference body, key points ``kp`` ``(F, n+1, 3)`` m over the sweep's feeds
    (:func:`sweep_key_points`; or any sequence of configurations, each near the one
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
    # one link at a time over consecutive feeds: the blocks of Sweep are compact
    n_f, n = kp.shape[0], kp.shape[1] - 1
    by_link = np.arange(n_f * n).reshape(n_f, n).T.reshape(-1)
    disc_order = np.concatenate([by_link, n_f * n + by_link, 2 * n_f * n + np.arange(n_f)])
    discs = Sweep.make(disc_a, disc_b, robot.disc_diameter / 2, margin, L / 2, disc_order,
                        base_margin=base_margin)
    tube = Sweep.make(m0, m1, robot.link_diameter / 2, margin, L / 2 - zone, by_link,
                       base_margin=base_margin)
    return discs, tube


def design_gap(sweeps: tuple[Sweep, ...], clearance: float) -> float:
    """The distance (m) to keep between the capsules (out to each sweep's ``reach``) and an
    obstacle."""
    return clearance + sweeps[0].grid_margin + DESIGN_TOL


def grid_rows(table: ReferenceTable, max_feed: float, step: float) -> np.ndarray:
    """Every k-th row of ``table``'s grid below ``max_feed`` (k d <= ``step`` at the
    largest k), from row 0."""
    k = max(1, int(math.floor(step / table.spacing + 1e-9)))
    rows = np.arange(0, len(table.feeds), k)
    return rows[table.feeds[rows] < max_feed - 1e-12]


def grid_feeds(table: ReferenceTable, max_feed: float, step: float) -> np.ndarray:
    """The feeds of :func:`grid_rows` and ``max_feed`` itself: ``(F,)`` m, from 0."""
    return np.append(table.feeds[grid_rows(table, max_feed, step)], max_feed)


def tabulate_reference(path: Path, robot: RobotConfig, max_feed: float) -> ReferenceTable:
    """The exact tip-following of a course tabulated to ``max_feed``: its follower also
    serves the sweep (:func:`sweep_key_points`), the MuJoCo check and
    :attr:`Course.reference`."""
    return ReferenceTable(path, robot, max_feed=max_feed, resolution=TABLE_RESOLUTION)


def sweep_key_points(table: ReferenceTable, max_feed: float) -> np.ndarray:
    """Key points ``(F, n+1, 3)`` m of the exact tip-following at the sweep's feeds
    (``grid_feeds(table, max_feed, SWEEP_STEP)``), read off ``table`` (the same records
    :func:`~cdslm_gym.tipfollow.follow_feeds` replays): the body the obstacles are
    designed against, without the metrics of a :class:`TipFollowResult`."""
    rows = grid_rows(table, max_feed, SWEEP_STEP)
    if table.feeds[-1] == max_feed:
        last = table.key_points[-1]
    else:
        last = table.follower.key_points(max_feed)
    return np.concatenate([table.key_points[rows], last[None]])


# ---------------------------------------------------------------------------------------------


def design_sweeps(path, reference, robot, max_feed, also_clear):
    """The swept capsules a course is designed against: the reference body's
    (:func:`sweep_key_points`) and, with ``also_clear``, those of the configurations it
    returns (:func:`make_obstacle_course`). Returns ``(sweeps, (feeds, angles) or None)``,
    or a string saying why ``also_clear`` gave none."""
    sweeps = body_sweeps(sweep_key_points(reference, max_feed), robot)
    if also_clear is None:
        return sweeps, None
    try:  # a ValueError from also_clear fails this draw; a bad return value raises
        value = also_clear(path, reference, max_feed)
    except ValueError as exc:
        return f"also_clear: {exc}"
    configs = as_configurations("also_clear's return value", value, robot)
    return sweeps + configuration_sweeps(configs, robot, sweeps[0].grid_margin), configs


def configuration_sweeps(configs, robot, base_margin: float | None = None):
    """:func:`body_sweeps` of the configurations ``(feeds (M,), angles (M, 2n))``, placed by
    forward kinematics."""
    feeds, angles = configs
    return body_sweeps(key_points(angles, robot, feed=feeds), robot, base_margin=base_margin)


def as_configurations(name: str, value, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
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
