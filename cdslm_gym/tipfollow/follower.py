"""The tip-following algorithm (Sect. 3) and its peers.

Convention (DESIGN.md and Sect. 3.2): the entry port is the path's start, at
the origin; the arm starts straight along -x with its tip there; feeding by f
moves the D-H base to ``(f - n L, 0, 0)``. At feed f the key points that have
not entered lie on the feed line; the first key point on the path is at chord
distance L from the last key point on the feed line, and each next key point
at chord distance L further along the path (the first forward crossing of the
sphere of radius L: near the spiral's start its radius of curvature is below
L, so the sphere cuts the path more than once).

Only the terminal section is solved per feed step ("like the snake game"):
its target point on the path is found from the sphere about K_n, its two
joint angles follow from Eq. 10-11, and they are recorded by feed position.
Section k at feed f replays the terminal section's record at feed
``f - (n - k) L``, because K_n at feed f is where the tip was at feed f - L.

Target finders (``method=``):

* ``"yardstick"`` - the paper's discrete search over equal-arc-length points (Fig. 8);
* ``"yardstick-interp"`` - the same plus the interpolation of Eq. 8-9;
* ``"exact"`` - the sphere-path intersection on the continuous path: a closed-form
  sphere-segment root on the path's dense polyline, polished by safeguarded Newton
  on the path itself (chord error below ``tol``);
* ``"bisection"`` - bracketing by marching along the path and bisection on the curve
  parameter to ``tol`` (in the manner of Niu et al. 2014 / Andersson 2008);
* ``"optimization"`` - SQP (scipy SLSQP) over all 2n joint variables per feed step,
  minimising the squared distances of the key points to the path with an analytic
  gradient (in the manner of Palmer et al. 2014). It records nothing and replays nothing.
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize

from cdslm_gym.core.kinematics import (
    cable_lengths,
    dh_frames,
    key_points,
)
from cdslm_gym.core.paths import Path, as_path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_int, check_real
from cdslm_gym.tipfollow import record_kernels

__all__ = [
    "METHODS",
    "TerminalRecord",
    "TipFollower",
    "TipFollowResult",
    "follow_path",
    "extended_path_distance",
    "body_deviation",
    "PathTooShortError",
    "FeedRecord",
    "ReferenceTable",
    "follow_feeds",
    "FEED_QUANTUM",
]

METHODS = ("yardstick", "yardstick-interp", "exact", "bisection", "optimization")

FEED_QUANTUM = 1e-12  # m: feeds closer than this share one record
_EYE3 = np.eye(3)
_ZERO2 = np.zeros(2)


class PathTooShortError(ValueError):
    """The path ends before the tip can reach chord distance L from K_n."""


def _feed_key(feed: float) -> int:
    return int(round(feed / FEED_QUANTUM))


class TerminalRecord(NamedTuple):
    """What is recorded for the terminal section at one feed position.

    Attributes:
        feed: feed position (m).
        angles: ``(2,)`` rad, theta_(2n-1) and theta_(2n) of the terminal section.
        rotation: ``(3, 3)`` world rotation of the terminal link's frame.
        tip: ``(3,)`` m, the tip by forward kinematics.
        target: ``(3,)`` m, the point the solver aimed the terminal link at.
        chord_error: ``| |target - K_n| - L |`` (m); the tip lies this far from the target.
        arc: arc length of the target on the path (m), or -1 while on the feed line.
        index: discrete-point index of the target (yardstick methods), else -1.
    """

    feed: float
    angles: np.ndarray
    rotation: np.ndarray
    tip: np.ndarray
    target: np.ndarray
    chord_error: float
    arc: float
    index: int


class TipFollower:
    """Online tip-following: solve the terminal section at a feed, record it, replay it.

    Feeds can be asked for in any order; every record needed (the one at ``feed - L``
    for the sphere's centre, and so on back to the feed line) is solved once and kept.

    Args:
        path: a :class:`~cdslm_gym.core.paths.Path` starting at the origin (or ``(m, 3)``
            waypoints).
        robot: the arm; default ``RobotConfig()``.
        method: one of ``"yardstick"``, ``"yardstick-interp"``, ``"exact"``, ``"bisection"``.
        spacing: spacing (m) of the yardstick's equal-arc-length points (Sect. 3.1).
            The paper does not state it; default 1 mm.
        tol: chord tolerance (m) of ``"exact"`` and ``"bisection"``; default 1e-9 m.
        check_limits: raise ``ValueError`` when a joint would leave +-joint_limit;
            with False the record is kept and :meth:`limit_violations` reports it.
    """

    def __init__(self, path, robot: RobotConfig | None = None, *, method: str = "exact",
                 spacing: float = 1e-3, tol: float = 1e-9, check_limits: bool = True):
        self.path: Path = as_path(path)
        self.robot = as_robot(robot)
        followers = tuple(m for m in METHODS if m != "optimization")
        if method not in followers:
            raise ValueError(f"method must be one of {followers}, got {method!r}")
        self.method = method
        self.tol = check_real("tol", tol, low=1e-15, high=1e-2)
        self.spacing = check_real("spacing", spacing, low=1e-6, high=self.robot.link_length / 2)
        self.check_limits = bool(check_limits)
        start = self.path.start
        if np.linalg.norm(start) > 1e-9:
            raise ValueError(
                f"path must start at the entry port (the origin), got start {start.tolist()} m; "
                "use path.shifted(-path.start)")
        self._L = self.robot.link_length
        self._key_L = _feed_key(self._L)
        self._records: dict[int, TerminalRecord] = {}
        #: Wall time (s) spent finding target points on the path so far: the quantity of
        #: the paper's Table 2 ("finding the discrete points").
        self.finder_time = 0.0
        if method.startswith("yardstick"):
            self._disc, self._disc_arc = self.path.discretize(self.spacing)
            self._disc_list = self._disc.tolist()
            if len(self._disc) < 3:
                raise ValueError(f"spacing={self.spacing} m leaves fewer than 3 discrete points "
                                 f"on a path of length {self.path.length} m")

    # ------------------------------------------------------------------ records
    @property
    def max_feed(self) -> float:
        """Largest feed (m): the base K1 reaches the port at ``n L``."""
        return self.robot.total_length

    def solve(self, feed: float) -> TerminalRecord:
        """The terminal section's record at ``feed`` (m, in [0, n L]), solving it if needed."""
        feed = check_real("feed", feed, low=0.0, high=self.max_feed + FEED_QUANTUM)
        return self._solve(feed)

    def _solve(self, feed: float) -> TerminalRecord:
        return self._solve_key(_feed_key(feed))

    def _solve_key(self, key: int) -> TerminalRecord:
        """Records are keyed by the feed in units of ``FEED_QUANTUM``: integer keys make
        ``feed - L`` the same record however the feed was reached."""
        rec = self._records.get(key)
        if rec is not None:
            return rec
        feed = key * FEED_QUANTUM
        if key <= 0:
            tip = np.array([feed, 0.0, 0.0])
            rec = TerminalRecord(feed, np.zeros(2), np.eye(3), tip, tip, 0.0, -1.0, -1)
        else:
            rec = self._solve_terminal(key, feed)
        self._records[key] = rec
        return rec

    def _solve_terminal(self, key: int, feed: float) -> TerminalRecord:
        L = self._L
        prev_key = key - self._key_L
        if prev_key <= 0:
            centre = np.array([prev_key * FEED_QUANTUM, 0.0, 0.0])  # K_n on the feed line
            r_prev = _EYE3
            arc_lo, prev_index = feed, -1  # chord <= arc + (L - f) < L before arc f
        else:
            prev = self._solve_key(prev_key)
            centre, r_prev = prev.tip, prev.rotation
            arc_lo, prev_index = prev.arc + L, prev.index  # chord <= arc < L before
        t0 = time.perf_counter()
        if self.method == "exact":
            target, arc, index = self._exact(centre, arc_lo, feed)
        elif self.method == "bisection":
            target, arc, index = self._bisection(centre, arc_lo, feed)
        else:
            target, arc, index = self._yardstick(centre, prev_index, feed)
        self.finder_time += time.perf_counter() - t0
        # Eq. 10-11 for one section, in scalar form (kinematics.section_angles is the
        # batched twin): u = R_prev^T (target - K_n) / |target - K_n|.
        cx, cy, cz = centre.tolist()
        tx, ty, tz = target.tolist()
        dx, dy, dz = tx - cx, ty - cy, tz - cz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r_prev.tolist()
        ux = (r00 * dx + r10 * dy + r20 * dz) / dist
        uy = (r01 * dx + r11 * dy + r21 * dz) / dist
        uz = (r02 * dx + r12 * dy + r22 * dz) / dist
        t1, t2 = math.atan2(uy, ux), math.asin(min(max(uz, -1.0), 1.0))
        if self.check_limits:
            lim = self.robot.joint_limit
            if abs(t1) > lim or abs(t2) > lim:
                j = 2 * self.robot.n_sections - (1 if abs(t1) > lim else 0)
                bad = t1 if abs(t1) > lim else t2
                raise ValueError(
                    f"the path cannot be followed within the joint limits: at feed {feed:.6f} m "
                    f"theta_{j} would be {math.degrees(bad):.2f} deg, outside "
                    f"+-{math.degrees(lim):.2f} deg (pass check_limits=False to get the "
                    "violations reported instead)")
        c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
        # R = R_prev Q with Q = section_rotation(t1, t2), in floats.
        q0, q1, q2 = (c1 * c2, -s1, -c1 * s2), (s1 * c2, c1, -s1 * s2), (s2, 0.0, c2)
        rot = [[r[0] * q0[j] + r[1] * q1[j] + r[2] * q2[j] for j in range(3)]
               for r in ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))]
        tip = np.array([cx + L * rot[0][0], cy + L * rot[1][0], cz + L * rot[2][0]])
        return TerminalRecord(feed, np.array([t1, t2]), np.array(rot), tip, target,
                              abs(dist - L), arc, index)

    def _solve_many(self, feeds) -> list[TerminalRecord]:
        """The records at ``feeds`` (m, each in [0, n L]), in their order, solving those not
        held yet. ``"exact"`` solves the missing ones in blocks of one link length of feed
        (:meth:`_solve_block`): a record at feed f needs only the one at f - L, so every
        feed of ``[f0, f0 + L)`` is solved at once, in numpy, once those below f0 are
        known; the other methods solve one at a time. The records equal :meth:`solve`'s."""
        keys = [_feed_key(f) for f in feeds]
        records = self._records
        if self.method == "exact":
            # every record the feeds need (the chains f - L, f - 2 L, .. down to the feed
            # line), in increasing feed
            need, key_l = set(), self._key_L
            for k in keys:
                while k > 0 and k not in records and k not in need:
                    need.add(k)
                    k -= key_l
            todo = sorted(need)
            i = 0
            while i < len(todo):
                j = bisect.bisect_left(todo, todo[i] + key_l, lo=i)
                self._solve_block(todo[i:j])
                i = j
        return [records.get(k) or self._solve_key(k) for k in keys]

    def _solve_block(self, keys: list[int]) -> None:
        """Solve the terminal records at ``keys`` (increasing, within one link length of
        feed of each other, so each one's record at f - L is held or on the feed line) as
        one batch: the sphere tracing and secant iteration of :meth:`_exact` and Eq. 10-11
        of :meth:`_solve_terminal`, elementwise in numpy, the same operations as the scalar
        solver's. A block with a joint beyond its limit (with ``check_limits``) or past the
        path's end is solved one at a time instead, which raises as :meth:`solve` does."""
        t_start = time.perf_counter()
        path, L = self.path, self._L
        L2 = L * L
        records = self._records
        n_k = len(keys)
        feed = np.array(keys, dtype=float) * FEED_QUANTUM
        centre = np.zeros((n_k, 3))
        r_prev = np.broadcast_to(_EYE3, (n_k, 3, 3)).copy()
        arc_lo = feed.copy()  # on the feed line: chord <= arc + (L - f) < L before arc f
        for row, key in enumerate(keys):
            prev_key = key - self._key_L
            if prev_key <= 0:
                centre[row, 0] = prev_key * FEED_QUANTUM
            else:
                prev = records[prev_key]
                centre[row], r_prev[row] = prev.tip, prev.rotation
                arc_lo[row] = prev.arc + L
        arcs, params, verts = path._s, path._t, path._v
        n_v = len(arcs)
        # sphere tracing (see _exact), every row at once until each has its first vertex
        # outside the sphere
        i = np.maximum(np.searchsorted(arcs, arc_lo - 1e-6, side="left") - 1, 0)
        j = np.zeros(n_k, dtype=np.int64)
        active = np.arange(n_k)
        while active.size:
            ia = i[active]
            d = verts[ia] - centre[active]
            gap = L - np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)
            out = gap <= 0.0
            j[active[out]] = ia[out]
            active, ia, gap = active[~out], ia[~out], gap[~out]
            k = np.searchsorted(arcs, arcs[ia] + gap, side="right") - 1
            i[active] = np.where(k > ia, k, ia + 1)
            if np.any(i[active] >= n_v):
                self.finder_time += time.perf_counter() - t_start
                for key in keys:  # raises PathTooShortError at the first such feed
                    self._solve_key(key)
                return
        j = np.maximum(j, 1)
        # closed-form sphere-segment root on [V_(j-1), V_j], then the secant iteration
        a, b = verts[j - 1], verts[j]
        e, w = b - a, a - centre
        qa = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
        qb = e[:, 0] * w[:, 0] + e[:, 1] * w[:, 1] + e[:, 2] * w[:, 2]
        ga = w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1] + w[:, 2] * w[:, 2] - L2
        db = b - centre
        gb = db[:, 0] ** 2 + db[:, 1] ** 2 + db[:, 2] ** 2 - L2
        u = np.minimum(np.maximum((-qb + np.sqrt(np.maximum(qb * qb - qa * ga, 0.0))) / qa,
                                  0.0), 1.0)
        ta, tb = params[j - 1], params[j]
        t = ta + u * (tb - ta)
        low = u < 0.5
        t_prev, g_prev = np.where(low, ta, tb), np.where(low, ga, gb)
        target = np.empty((n_k, 3))
        t_final = t.copy()
        active = np.arange(n_k)
        tol = self.tol
        for _ in range(60):
            p = path._eval(t[active])
            d = p - centre[active]
            gr = d[:, 0] ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2 - L2
            target[active], t_final[active] = p, t[active]
            conv = np.abs(np.sqrt(gr + L2) - L) <= tol
            keep = ~conv
            active, gr, ta_, tb_ = active[keep], gr[keep], ta[active[keep]], tb[active[keep]]
            if not active.size:
                break
            ga_, gb_, tc = ga[active], gb[active], t[active]
            inner = gr < 0.0
            ta_ = np.where(inner, tc, ta_)
            ga_ = np.where(inner, gr, ga_)
            tb_ = np.where(inner, tb_, tc)
            gb_ = np.where(inner, gb_, gr)
            tp, gp = t_prev[active], g_prev[active]
            with np.errstate(divide="ignore", invalid="ignore"):
                t_new = np.where(gr != gp, tc - gr * (tc - tp) / (gr - gp), np.nan)
                bad = ~((ta_ < t_new) & (t_new < tb_))
                t_new = np.where(bad, ta_ - ga_ * (tb_ - ta_) / (gb_ - ga_), t_new)
            bad = ~((ta_ < t_new) & (t_new < tb_))
            t_new = np.where(bad, 0.5 * (ta_ + tb_), t_new)
            ta[active], tb[active], ga[active], gb[active] = ta_, tb_, ga_, gb_
            t_prev[active], g_prev[active], t[active] = tc, gr, t_new
        else:  # rows the 60 steps left unconverged: the scalar solver's last t
            t_final[active] = t[active]
        w_t = (t_final - params[j - 1]) / (params[j] - params[j - 1])
        arc = arcs[j - 1] + w_t * (arcs[j] - arcs[j - 1])
        self.finder_time += time.perf_counter() - t_start
        # Eq. 10-11 per row, as _solve_terminal: u = R_prev^T (target - K_n) / |..|
        d = target - centre
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        r = r_prev
        ux = (r[:, 0, 0] * d[:, 0] + r[:, 1, 0] * d[:, 1] + r[:, 2, 0] * d[:, 2]) / dist
        uy = (r[:, 0, 1] * d[:, 0] + r[:, 1, 1] * d[:, 1] + r[:, 2, 1] * d[:, 2]) / dist
        uz = (r[:, 0, 2] * d[:, 0] + r[:, 1, 2] * d[:, 1] + r[:, 2, 2] * d[:, 2]) / dist
        t1, t2 = np.arctan2(uy, ux), np.arcsin(np.minimum(np.maximum(uz, -1.0), 1.0))
        lim = self.robot.joint_limit
        if self.check_limits and (np.any(np.abs(t1) > lim) or np.any(np.abs(t2) > lim)):
            for key in keys:  # raises the scalar solver's ValueError at the first feed
                self._solve_key(key)
            return
        c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
        zero = np.zeros(n_k)
        q = np.stack([np.stack([c1 * c2, -s1, -c1 * s2], axis=-1),
                      np.stack([s1 * c2, c1, -s1 * s2], axis=-1),
                      np.stack([s2, zero, c2], axis=-1)], axis=1)  # section_rotation
        rot = (r[:, :, 0, None] * q[:, None, 0] + r[:, :, 1, None] * q[:, None, 1]
               + r[:, :, 2, None] * q[:, None, 2])  # R_prev Q, summed as the scalar one
        tip = centre + L * rot[:, :, 0]
        angles = np.stack([t1, t2], axis=-1)
        chord = np.abs(dist - L)
        for row, key in enumerate(keys):
            records[key] = TerminalRecord(float(feed[row]), angles[row], rot[row], tip[row],
                                          target[row], float(chord[row]), float(arc[row]), -1)

    # ------------------------------------------------------------------ target finders
    def _too_short(self, feed: float) -> PathTooShortError:
        return PathTooShortError(
            f"the path (length {self.path.length:.6f} m) ends before the tip can reach chord "
            f"distance L = {self._L} m from K_n at feed {feed:.6f} m; use a longer path or "
            "fewer steps")

    def _exact(self, c: np.ndarray, arc_lo: float, feed: float):
        """First forward crossing of the sphere |P - c| = L beyond arc length ``arc_lo``."""
        path = self.path
        arcs, params = path._slist, path._tlist
        L = self._L
        L2 = L * L
        # arc_lo comes from a record's arc, interpolated within a polyline segment: start a
        # margin earlier (any vertex before the true arc_lo lies strictly inside the sphere).
        n_v = len(arcs)
        i = max(bisect.bisect_left(arcs, arc_lo - 1e-6) - 1, 0)
        cx, cy, cz = c.tolist()
        vl = path._vlist
        # Sphere tracing: from a vertex at distance d < L every point within arc L - d
        # further on is still inside (triangle inequality), so jump to the last vertex
        # there; where that is no further, step one vertex. The first vertex found outside
        # ends the walk, and the crossing lies on the segment before it.
        while True:
            vx, vy, vz = vl[i]
            gap = L - math.sqrt((vx - cx) ** 2 + (vy - cy) ** 2 + (vz - cz) ** 2)
            if gap <= 0.0:
                j = i
                break
            k = bisect.bisect_right(arcs, arcs[i] + gap) - 1
            i = k if k > i else i + 1
            if i >= n_v:
                raise self._too_short(feed)
        j = max(j, 1)
        # Closed-form sphere-segment root on [V_(j-1), V_j] (inside -> outside), in floats.
        ax, ay, az = path._vlist[j - 1]
        bx, by, bz = path._vlist[j]
        ex, ey, ez = bx - ax, by - ay, bz - az
        wx, wy, wz = ax - cx, ay - cy, az - cz
        qa = ex * ex + ey * ey + ez * ez
        qb = ex * wx + ey * wy + ez * wz
        ga = wx * wx + wy * wy + wz * wz - L2
        gb = (bx - cx) ** 2 + (by - cy) ** 2 + (bz - cz) ** 2 - L2
        u = min(max((-qb + math.sqrt(max(qb * qb - qa * ga, 0.0))) / qa, 0.0), 1.0)
        # Secant iteration on g(t) = |P(t) - c|^2 - L^2 on the path itself, inside the
        # bracket [t_(j-1), t_j] whose end values are known; regula falsi when a secant step
        # leaves the bracket. From the closed-form start (position error about h^2 kappa / 8
        # for vertex spacing h) one or two evaluations of P reach tol.
        ta, tb = params[j - 1], params[j]
        t = ta + u * (tb - ta)
        t_prev, g_prev = (ta, ga) if u < 0.5 else (tb, gb)
        tol = self.tol
        for _ in range(60):
            p = path._eval(np.array([t]))[0]
            px, py, pz = p.tolist()
            gr = (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2 - L2
            if abs(math.sqrt(gr + L2) - L) <= tol:
                break
            if gr < 0.0:
                ta, ga = t, gr
            else:
                tb, gb = t, gr
            t_new = t - gr * (t - t_prev) / (gr - g_prev) if gr != g_prev else math.nan
            if not ta < t_new < tb:
                t_new = ta - ga * (tb - ta) / (gb - ga)
                if not ta < t_new < tb:
                    t_new = 0.5 * (ta + tb)
            t_prev, g_prev, t = t, gr, t_new
        w_t = (t - params[j - 1]) / (params[j] - params[j - 1])
        return p, arcs[j - 1] + w_t * (arcs[j] - arcs[j - 1]), -1

    def _bisection(self, c: np.ndarray, arc_lo: float, feed: float):
        """March along the path by L/8 from ``arc_lo`` until outside the sphere, then bisect
        on the curve parameter until the chord is within ``tol`` of L (both on the path
        itself; the arc-to-parameter map of the march is the dense table's)."""
        path = self.path
        L, tol = self._L, self.tol
        arcs, params = path._slist, path._tlist
        cx, cy, cz = c.tolist()
        end = path.length

        def chord(t):
            px, py, pz = path._eval(np.array([t]))[0].tolist()
            return math.sqrt((px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2)

        def param(s):
            k = min(max(bisect.bisect_left(arcs, s), 1), len(arcs) - 1)
            w = (s - arcs[k - 1]) / (arcs[k] - arcs[k - 1])
            return params[k - 1] + w * (params[k] - params[k - 1])

        s_in = min(arc_lo, end)
        t_in = param(s_in)
        while True:
            if s_in >= end:
                raise self._too_short(feed)
            s_out = min(s_in + L / 8.0, end)
            t_out = param(s_out)
            if chord(t_out) >= L:
                break
            s_in, t_in = s_out, t_out
        lo, hi = t_in, t_out
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            d = chord(mid)
            if abs(d - L) <= tol or mid in (lo, hi):
                break
            if d < L:
                lo = mid
            else:
                hi = mid
        return path._eval(np.array([mid]))[0], float(path.arc_of_param(mid)), -1

    def _yardstick(self, c: np.ndarray, prev_index: int, feed: float):
        """Fig. 8: start at the centre's discrete index + L / spacing, walk to the discrete
        point whose distance from the centre is nearest L; Eq. 8-9 if interpolating."""
        pts = self._disc
        n_p = len(pts)
        L = self._L
        a_l = int(round(L / self.spacing))
        if prev_index < 0:
            m = int(math.ceil(feed / self.spacing - 1e-9))
            floor = 1
        else:
            m = prev_index + a_l
            floor = prev_index + 1

        pl = self._disc_list
        cx, cy, cz = c.tolist()

        def dist(i):
            px, py, pz = pl[i]
            return math.sqrt((px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2)

        def dev(i):
            return abs(dist(i) - L)

        m = min(max(m, floor), n_p - 2)
        for _ in range(n_p):
            if m + 1 >= n_p:
                raise self._too_short(feed)
            a = dev(m - 1) if m - 1 >= floor else math.inf
            b, cc = dev(m), dev(m + 1)
            if b <= a and b <= cc:
                break
            if a < b and a <= cc:
                m -= 1
            else:
                m += 1
        if m >= n_p - 2 and dev(m) > 0.5 * self.spacing:
            raise self._too_short(feed)
        target = pts[m]
        if self.method == "yardstick-interp":
            dm = dist(m)
            nb = m - 1 if dm >= L else m + 1  # the neighbour on the other side of L
            dn = dist(nb)
            if (dm - L) * (dn - L) <= 0.0 and dm != dn:
                # Eq. 9: C = P_m - (d_m - L) / (d_m - d_nb) (P_m - P_nb)
                target = pts[m] - (dm - L) / (dm - dn) * (pts[m] - pts[nb])
        return target, float(self._disc_arc[m]), m

    # ------------------------------------------------------------------ replay
    def joint_angles(self, feed: float) -> np.ndarray:
        """All 2n joint angles at ``feed`` by replay: section k gets the terminal record at
        ``feed - (n - k) L`` (zero while that lies on the feed line). ``(2n,)`` rad."""
        feed = check_real("feed", feed, low=0.0, high=self.max_feed + FEED_QUANTUM)
        return self._replay(feed)

    def _replay(self, feed: float) -> np.ndarray:
        n, key_l = self.robot.n_sections, self._key_L
        key = _feed_key(feed)
        records = self._records
        parts = []
        for k in range(n):
            kk = key - (n - 1 - k) * key_l
            if kk <= 0:
                parts.append(_ZERO2)
            else:
                rec = records.get(kk)
                parts.append((rec if rec is not None else self._solve_key(kk)).angles)
        return np.concatenate(parts)

    def key_points(self, feed: float) -> np.ndarray:
        """K1..K(n+1) at ``feed`` by forward kinematics of :meth:`joint_angles`, ``(n+1, 3)`` m."""
        return key_points(self.joint_angles(feed), self.robot, feed=feed)

    def limit_violations(self, feed: float) -> np.ndarray:
        """``(2n,)`` bool: which joints are outside +-joint_limit at ``feed``."""
        return np.abs(self.joint_angles(feed)) > self.robot.joint_limit


# ---------------------------------------------------------------------------------------------
# Metrics: one home for tip error and body deviation
# ---------------------------------------------------------------------------------------------


def extended_path_distance(path: Path, points) -> np.ndarray:
    """Distance (m) from points ``(..., 3)`` to the feed line ``{(x, 0, 0): x <= 0}`` joined
    with the path: where the body of a tip-following arm belongs."""
    p = np.asarray(points, dtype=np.float64)
    radial = np.hypot(p[..., 1], p[..., 2])
    to_ray = np.where(p[..., 0] <= 0.0, radial, np.linalg.norm(p, axis=-1))
    return np.minimum(path.distance(p), to_ray)


def body_deviation(path: Path, points, *, samples: int = 9) -> np.ndarray:
    """Largest distance between any link and the extended path (feed line + path).

    Args:
        points: key points ``(..., n+1, 3)`` m.
        samples: points per link, ends included.

    Returns:
        ``(...)`` m.
    """
    samples = check_int("samples", samples, low=2, high=1000)
    k = np.asarray(points, dtype=np.float64)
    u = np.linspace(0.0, 1.0, samples)[:, None]
    a, b = k[..., :-1, None, :], k[..., 1:, None, :]
    pts = a + u * (b - a)
    d = extended_path_distance(path, pts)
    return d.reshape(d.shape[:-2] + (-1,)).max(axis=-1)


# ---------------------------------------------------------------------------------------------
# follow_path
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TipFollowResult:
    """A tip-following run. Row 0 of every per-feed array is the start (feed 0).

    Attributes:
        method: the solver.
        step: feed step s (m).
        feeds: ``(n_steps+1,)`` m.
        key_points: ``(n_steps+1, n+1, 3)`` m, K1..K(n+1) by forward kinematics.
        joint_angles: ``(n_steps+1, 2n)`` rad, the angles that reproduce ``key_points``.
        targets: ``(n_steps+1, 3)`` m, the point the terminal link was aimed at.
        chord_error: ``(n_steps+1,)`` m, ``| |target - K_n| - L |``.
        tip_error: ``(n_steps+1,)`` m, distance of the tip to the continuous path.
        body_deviation: ``(n_steps+1,)`` m, largest distance of any link to the path
            (the feed line behind the port counts as path).
        step_time: ``(n_steps,)`` s, wall time of each step's solve (and replay).
        finder_time: ``(n_steps,)`` s, the part of it spent finding the target point on the
            path (Table 2 of the paper times this; for "optimization", the whole SQP).
        limit_violations: ``(n_steps+1, 2n)`` bool, joints outside +-joint_limit.
        cable_lengths: ``(n_steps+1, n, 4)`` m, every cable's hole-to-hole length.
    """

    method: str
    step: float
    robot: RobotConfig
    path: Path = field(repr=False)
    feeds: np.ndarray = field(repr=False)
    key_points: np.ndarray = field(repr=False)
    joint_angles: np.ndarray = field(repr=False)
    targets: np.ndarray = field(repr=False)
    chord_error: np.ndarray = field(repr=False)
    tip_error: np.ndarray = field(repr=False)
    body_deviation: np.ndarray = field(repr=False)
    step_time: np.ndarray = field(repr=False)
    finder_time: np.ndarray = field(repr=False)
    limit_violations: np.ndarray = field(repr=False)
    cable_lengths: np.ndarray = field(repr=False)

    @property
    def n_steps(self) -> int:
        return len(self.step_time)

    @property
    def within_limits(self) -> bool:
        """True when no joint left +-joint_limit."""
        return not bool(self.limit_violations.any())

    @property
    def tip_rmse(self) -> float:
        """Root-mean-square tip error over the steps 1..n_steps (m)."""
        return float(np.sqrt(np.mean(self.tip_error[1:] ** 2)))

    @property
    def tip_max(self) -> float:
        return float(self.tip_error.max())

    def summary(self) -> dict:
        """Scalar metrics (SI units) for tables and JSON."""
        return {
            "method": self.method,
            "n_steps": self.n_steps,
            "step_m": self.step,
            "tip_rmse_m": self.tip_rmse,
            "tip_max_m": self.tip_max,
            "tip_mean_m": float(self.tip_error[1:].mean()),
            "chord_error_max_m": float(self.chord_error.max()),
            "body_deviation_max_m": float(self.body_deviation.max()),
            "step_time_mean_s": float(self.step_time.mean()),
            "step_time_median_s": float(np.median(self.step_time)),
            "finder_time_mean_s": float(self.finder_time.mean()),
            "within_limits": self.within_limits,
        }


def follow_path(path, robot: RobotConfig | None = None, *, step: float = 0.006,
                n_steps: int | None = None, method: str = "exact", spacing: float = 1e-3,
                tol: float = 1e-9, check_limits: bool = True) -> TipFollowResult:
    """Feed the arm along ``path`` in ``n_steps`` steps of ``step`` metres (Sect. 3-4).

    Args:
        path: a :class:`~cdslm_gym.core.paths.Path` starting at the origin, or ``(m, 3)`` waypoints.
        robot: the arm; default ``RobotConfig()`` (the paper's).
        step: feed step s (m), in (0, L].
        n_steps: number of feed steps; ``n_steps * step`` must not exceed ``n L`` (the
            base would enter the port) nor the path's length. Default: as many as the arm
            allows (``floor(n L / step)``), stopping early without error where the path ends.
        method: one of :data:`METHODS`.
        spacing: yardstick discrete spacing (m).
        tol: chord tolerance of ``"exact"`` and ``"bisection"`` (m).
        check_limits: raise ``ValueError`` at the first joint outside +-joint_limit; with
            False the violations are reported in the result.

    Returns:
        :class:`TipFollowResult`.
    """
    path = as_path(path)
    robot = as_robot(robot)
    step = check_real("step", step, low=0.0, high=robot.link_length, low_open=True)
    auto = n_steps is None
    max_steps = int(math.floor(robot.total_length / step + 1e-9))
    if auto:
        n_steps = max_steps
    n_steps = check_int("n_steps", n_steps, low=1)
    if n_steps > max_steps:
        raise ValueError(
            f"n_steps * step must not exceed the arm's length n L = {robot.total_length} m "
            f"(the base would enter the port): n_steps must be <= {max_steps} for "
            f"step = {step} m, got {n_steps}")
    if not auto and n_steps * step > path.length + 1e-12:
        raise ValueError(
            f"the path is shorter ({path.length:.6f} m) than the requested feed n_steps * step "
            f"= {n_steps * step:.6f} m")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "optimization":
        if np.linalg.norm(path.start) > 1e-9:
            raise ValueError(
                f"path must start at the entry port (the origin), got start "
                f"{path.start.tolist()} m; use path.shifted(-path.start)")
        feeds, angles, times, targets = _follow_optimization(path, robot, step, n_steps, auto,
                                                            tol)
        finder = times
    else:
        tf = TipFollower(path, robot, method=method, spacing=spacing, tol=tol,
                         check_limits=check_limits)
        feeds, angles, times, targets = [0.0], [np.zeros(robot.n_joints)], [], [np.zeros(3)]
        finder = []
        for i in range(1, n_steps + 1):
            f = i * step
            f0 = tf.finder_time
            t0 = time.perf_counter()
            try:
                tf._solve(f)
                q = tf._replay(f)
            except PathTooShortError:
                if auto:
                    break
                raise
            times.append(time.perf_counter() - t0)
            finder.append(tf.finder_time - f0)
            feeds.append(f)
            angles.append(q)
            targets.append(tf.solve(f).target)
    return _make_result(method, step, robot, path, feeds, angles, times, finder, targets)


def _make_result(method, step, robot, path, feeds, angles, times, finder,
                 targets) -> TipFollowResult:
    """The :class:`TipFollowResult` of a run: forward kinematics and the metrics."""
    feeds = np.asarray(feeds)
    angles = np.asarray(angles)
    kp = key_points(angles, robot, feed=feeds)
    targets = np.asarray(targets)
    chord = np.abs(np.linalg.norm(targets - kp[:, -2], axis=-1) - robot.link_length)
    chord[0] = 0.0
    tip_error = path.distance(kp[:, -1])
    return TipFollowResult(
        method=method, step=step, robot=robot, path=path, feeds=feeds, key_points=kp,
        joint_angles=angles, targets=targets, chord_error=chord, tip_error=tip_error,
        body_deviation=body_deviation(path, kp), step_time=np.asarray(times),
        finder_time=np.asarray(finder),
        limit_violations=np.abs(angles) > robot.joint_limit + 1e-12,
        cable_lengths=cable_lengths(angles, robot))


def follow_feeds(follower: TipFollower, feeds, *, step: float) -> TipFollowResult:
    """:func:`follow_path`'s result for an existing follower at given feeds: the records
    the follower already holds are reused, the others solved (and kept).

    Args:
        follower: a :class:`TipFollower` (not ``"optimization"``).
        feeds: ``(F,)`` m, increasing from 0, within [0, n L].
        step: the nominal feed step (m) recorded in the result (``TipFollowResult.step``).

    Returns:
        :class:`TipFollowResult` whose ``step_time`` and ``finder_time`` are the time this
        call spent per feed (a record the follower held costs only its look-up).

    Raises:
        PathTooShortError: the path ends before the last feed.
        ValueError: bad feeds, or a joint beyond its limit with ``check_limits``.
    """
    if not isinstance(follower, TipFollower):
        raise TypeError(f"follower must be a TipFollower, got {type(follower).__name__}")
    f = np.asarray(feeds, dtype=np.float64)
    if f.ndim != 1 or f.size < 2 or f[0] != 0.0 or np.any(np.diff(f) <= 0.0) \
            or f[-1] > follower.max_feed + FEED_QUANTUM:
        raise ValueError(f"feeds must increase from 0 to at most n L = {follower.max_feed} m "
                         f"(at least 2 of them), got {f.size} feeds from "
                         f"{f[:1].tolist()} to {f[-1:].tolist()}")
    step = check_real("step", step, low=0.0, high=follower.robot.link_length, low_open=True)
    robot = follower.robot
    angles, times, finder, targets = [np.zeros(robot.n_joints)], [], [], [np.zeros(3)]
    for x in f[1:].tolist():
        f0 = follower.finder_time
        t0 = time.perf_counter()
        rec = follower._solve(x)
        q = follower._replay(x)
        times.append(time.perf_counter() - t0)
        finder.append(follower.finder_time - f0)
        angles.append(q)
        targets.append(rec.target)
    return _make_result(follower.method, step, robot, follower.path, f, angles, times, finder,
                        targets)


def _key_point_jacobian(theta: np.ndarray, robot: RobotConfig, feed: float):
    """Key points ``(n+1, 3)`` and their Jacobian ``(n+1, 3, 2n)`` w.r.t. the joint angles."""
    frames = dh_frames(theta, robot, feed=feed)
    origins = frames[:, :3, 3]
    axes = frames[:, :3, 2]  # joint i turns about z of frame i-1
    kp = origins[::2]
    n_j = robot.n_joints
    jac = np.zeros((kp.shape[0], 3, n_j))
    for k in range(1, kp.shape[0]):
        i = np.arange(2 * k)  # joints before K(k+1)
        jac[k, :, : 2 * k] = np.cross(axes[i], kp[k] - origins[i]).T
    return kp, jac


def _follow_optimization(path: Path, robot: RobotConfig, step: float, n_steps: int,
                         auto: bool, tol: float):
    """Palmer et al. (2014)-style SQP: at each feed, SLSQP over all 2n joint variables
    minimises the sum of squared distances of the key points to the extended path, warm
    started from the previous step, with the joint limits as bounds. It stops when the
    objective changes by less than ``(tol / 10)^2`` (m^2)."""
    n_j = robot.n_joints
    lim = robot.joint_limit
    bounds = [(-lim, lim)] * n_j
    theta = np.zeros(n_j)
    feeds, angles, times, targets = [0.0], [theta.copy()], [], [np.zeros(3)]

    def objective(x, feed):
        kp, jac = _key_point_jacobian(x, robot, feed)
        d_path, arc = path.closest(kp)
        foot = path.point_at(arc)
        on_ray = np.where(kp[:, :1] <= 0.0, kp * [1.0, 0.0, 0.0], 0.0)
        d_ray = np.linalg.norm(kp - on_ray, axis=1)
        near = np.where((d_ray < d_path)[:, None], on_ray, foot)
        r = kp - near
        return float(np.sum(r * r)), 2.0 * np.einsum("kc,kcj->j", r, jac)

    for i in range(1, n_steps + 1):
        f = i * step
        t0 = time.perf_counter()
        res = minimize(objective, theta, args=(f,), jac=True, method="SLSQP", bounds=bounds,
                       options={"ftol": (0.1 * tol) ** 2, "maxiter": 500})
        times.append(time.perf_counter() - t0)
        theta = res.x
        feeds.append(f)
        angles.append(theta.copy())
        kp = key_points(theta, robot, feed=f)
        _, arc = path.closest(kp[-1])
        if auto and arc >= path.length - 1e-9:
            break
        targets.append(path.point_at(arc))
    return feeds, angles, times, targets[: len(feeds)]


# ---------------------------------------------------------------------------------------------
# Record and replay for any terminal-section command (the environments' body)
# ---------------------------------------------------------------------------------------------


class FeedRecord:
    """The terminal section's joint variables recorded by feed position, and their replay.

    This is the "snake game" of Sect. 3 for commands that come from anywhere (an agent, a
    baseline): :meth:`write` stores the terminal section's two angles at a feed; section k
    at feed f replays the record at ``f - (n - k) L``, linearly interpolated between
    recorded feeds, zero on the feed line (feed <= 0). Writing at a feed below the last
    one (a retraction) drops the record beyond it: the terminal section writes new history.

    Args:
        robot: the arm.
    """

    def __init__(self, robot: RobotConfig | None = None):
        self.robot = as_robot(robot)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the arm is straight, feed 0."""
        self._feeds = np.zeros(64)
        self._angles = np.zeros((64, 2))
        self._n = 1
        self._out = np.empty(self.robot.n_joints)

    def __len__(self) -> int:
        return self._n

    @property
    def feeds(self) -> np.ndarray:
        """Recorded feeds (m), increasing."""
        return self._feeds[:self._n].copy()

    @property
    def angles(self) -> np.ndarray:
        """Recorded terminal angles, ``(m, 2)`` rad."""
        return self._angles[:self._n].copy()

    def write(self, feed: float, angles) -> None:
        """Record the terminal section's ``angles`` (2,) rad at ``feed`` (m, >= 0)."""
        a0, a1 = float(angles[0]), float(angles[1])
        feed = float(feed)
        if not (math.isfinite(feed) and math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"feed and angles must be finite, got {feed}, {(a0, a1)}")
        if feed < 0.0:
            raise ValueError(f"feed must be >= 0, got {feed}")
        feeds, angles, n = self.kernel_buffers()
        self.set_count(record_kernels.record_write(feeds, angles, n, feed, a0, a1, FEED_QUANTUM))

    def kernel_buffers(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(feeds (K,), angles (K, 2), count)``: the record's arrays, with room for one
        more record, for a compiled writer
        (:func:`~cdslm_gym.tipfollow.record_kernels.record_write`, as in
        the env's :func:`cdslm_gym.envs.step_kernels.command`), which gives the new count to
        :meth:`set_count`."""
        if self._n >= self._feeds.size:  # room for one more: double it
            self._feeds = np.concatenate([self._feeds, np.zeros(self._feeds.size)])
            self._angles = np.concatenate([self._angles, np.zeros_like(self._angles)])
        return self._feeds, self._angles, self._n

    def set_count(self, n: int) -> None:
        """The record's count after a compiled write into :meth:`kernel_buffers`."""
        self._n = n

    def at(self, feed: float) -> tuple[float, float]:
        """The recorded terminal angles at ``feed`` (interpolated; zero for feed <= 0)."""
        out = np.empty(2)
        record_kernels.record_replay(self._feeds, self._angles, self._n, float(feed), 1, 0.0, 0.0,
                               out)
        return float(out[0]), float(out[1])

    def replay(self, feed: float, *, guide_tolerance: float = 0.0) -> np.ndarray:
        """All 2n joint angles at ``feed``: section k from the record at ``feed - (n-k) L``,
        zero where that feed is at most ``guide_tolerance`` (m; the section is still on the
        feed line). ``(2n,)`` rad, a new array."""
        r = self.robot
        record_kernels.record_replay(self._feeds, self._angles, self._n, float(feed), r.n_sections,
                               r.link_length, guide_tolerance, self._out)
        return self._out.copy()


class ReferenceTable:
    """The exact tip-following configuration tabulated on a feed grid, for rewards.

    At feeds ``0, d, 2 d, ..`` up to ``max_feed`` (``d = L / m`` for an integer m, so that
    ``f - L`` falls on the grid and each record is one sphere-path solve) the table holds
    the key points, the joint angles and the tip's arc length of
    ``TipFollower(path, robot, method=method)``. :meth:`at` interpolates linearly in feed;
    between grid feeds the interpolated tip leaves the path by at most about
    ``d^2 kappa / 8`` (0.1 um for d = 0.5 mm, kappa = 10 /m).

    Each grid feed's record needs only the one a link length before it, also on the grid,
    so the table costs one solve per grid feed; the joint angles of a grid feed are the
    records ``(n - k) L`` before it, gathered (the same records
    :meth:`TipFollower.joint_angles` replays).

    Args:
        path, robot: as :class:`TipFollower`.
        max_feed: m, in (0, n L].
        resolution: target grid spacing (m); rounded so that L / d is an integer.
        method: the tip-following solver ("exact" by default).
        follower: a :class:`TipFollower` of this path, robot and method whose records to
            reuse (and extend); default a new one. A course builds its reference, its
            check and the environment's table from one follower.
    """

    def __init__(self, path, robot: RobotConfig | None = None, *, max_feed: float,
                 resolution: float = 5e-4, method: str = "exact",
                 follower: TipFollower | None = None):
        if follower is None:
            follower = TipFollower(path, robot, method=method)
        elif not isinstance(follower, TipFollower):
            raise TypeError(f"follower must be a TipFollower or None, got "
                            f"{type(follower).__name__}")
        elif follower.method != method or (robot is not None and follower.robot != robot) \
                or (follower.path is not path and isinstance(path, Path)):
            raise ValueError(f"follower must follow this path with this robot and method "
                             f"{method!r}, got one with method {follower.method!r}")
        self.follower = follower
        self.robot = self.follower.robot
        self.path = self.follower.path
        L = self.robot.link_length
        n = self.robot.n_sections
        self.max_feed = check_real("max_feed", max_feed, low=0.0, high=self.robot.total_length,
                                   low_open=True)
        resolution = check_real("resolution", resolution, low=1e-6, high=L)
        m = max(1, int(round(L / resolution)))
        self.spacing = L / m
        n_grid = int(math.ceil(self.max_feed / self.spacing - 1e-9))
        self.feeds = np.arange(n_grid + 1) * self.spacing
        self.feeds[-1] = min(self.feeds[-1], self.robot.total_length)
        feeds = self.feeds.tolist()
        # in increasing feed: each solve finds the record a link length before it in place
        recs = self.follower._solve_many(feeds)
        term = np.array([r.angles for r in recs])  # (N+1, 2)
        keys = np.array([_feed_key(f) for f in feeds], dtype=np.int64)
        back = (n - 1 - np.arange(n)) * self.follower._key_L  # (n,) key offset of section k
        rows = np.arange(len(feeds))[:, None] - (n - 1 - np.arange(n))[None] * m  # (N+1, n)
        want = keys[:, None] - back[None]  # the record keys joint_angles(f) replays
        on_grid = rows >= 0
        same = np.where(on_grid, keys[np.maximum(rows, 0)] == want, want <= 0)
        q = np.where((on_grid & (want > 0))[..., None], term[np.maximum(rows, 0)], 0.0)
        q = q.reshape(len(feeds), 2 * n)
        off = np.flatnonzero(~same.all(axis=1))
        for i in off.tolist():  # keys off the grid's
            q[i] = self.follower._replay(feeds[i])
        self.joint_angles = q
        # the body follows the tip: K_j at feed f is the record's tip (n + 1 - j) L before
        # (on the feed line before feed 0), the same chain of records forward kinematics
        # of the replayed angles walks (equal to it to ~1e-15 m)
        tips = np.array([r.tip for r in recs])  # (N+1, 3)
        lag = n - np.arange(n + 1)  # K_1 .. K_(n+1): link lengths behind the tip
        rows_k = np.arange(len(feeds))[:, None] - lag[None] * m
        kp = np.where((rows_k >= 0)[..., None], tips[np.maximum(rows_k, 0)], 0.0)
        kp[..., 0] = np.where(rows_k >= 0, kp[..., 0], self.feeds[:, None] - lag[None] * L)
        if off.size:
            kp[off] = key_points(q[off], self.robot, feed=self.feeds[off])
        self.key_points = kp
        self.tip_arcs = np.array([max(r.arc, 0.0) for r in recs])
        self.tip_arcs[0] = 0.0

    @property
    def goal_arc(self) -> float:
        """Arc length (m) of the reference tip at ``max_feed``."""
        return float(self.tip_arcs[-1])

    def _locate(self, feed: float) -> tuple[int, float]:
        x = min(max(feed, 0.0), float(self.feeds[-1])) / self.spacing
        k = min(int(x), len(self.feeds) - 2)
        return k, x - k

    def at(self, feed: float) -> tuple[np.ndarray, float]:
        """Key points ``(n+1, 3)`` m and tip arc (m) of the reference at ``feed``
        (clamped to the table's range)."""
        k, w = self._locate(feed)
        kp = self.key_points[k] + w * (self.key_points[k + 1] - self.key_points[k])
        arc = self.tip_arcs[k] + w * (self.tip_arcs[k + 1] - self.tip_arcs[k])
        return kp, float(arc)

    def joint_angles_at(self, feed: float) -> np.ndarray:
        """The reference joint angles at ``feed``, ``(2n,)`` rad (interpolated)."""
        k, w = self._locate(feed)
        return self.joint_angles[k] + w * (self.joint_angles[k + 1] - self.joint_angles[k])
