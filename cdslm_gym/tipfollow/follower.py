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
  sphere-segment root on the path's dense polyline, polished by a safeguarded secant
  iteration on the path itself (chord error below ``tol``; compiled kernels in
  :mod:`~cdslm_gym.tipfollow.exact_kernels`, shared by :meth:`TipFollower.solve` and
  :meth:`TipFollower.solve_many`);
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
from typing import NamedTuple

import numpy as np

from cdslm_gym.core.kinematics import (
    key_points,
    section_frame,
    section_inverse,
    section_rotation_rows,
)
from cdslm_gym.core.paths import Path, as_path
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import check_real
from cdslm_gym.tipfollow.exact_kernels import (
    N_STATE,
    secant_step,
    secant_step_many,
    segment_arc,
    sphere_bracket,
    sphere_bracket_many,
)

__all__ = [
    "METHODS",
    "FEED_QUANTUM",
    "feed_key",
    "PathTooShortError",
    "TerminalRecord",
    "TipFollower",
]

METHODS = ("yardstick", "yardstick-interp", "exact", "bisection", "optimization")

FEED_QUANTUM = 1e-12  # m: feeds closer than this share one record
_EYE3 = np.eye(3)
_ZERO2 = np.zeros(2)


class PathTooShortError(ValueError):
    """The path ends before the tip can reach chord distance L from K_n."""


def feed_key(feed: float) -> int:
    """The record key of ``feed`` (m): the feed in units of :data:`FEED_QUANTUM`, rounded."""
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
        self._key_L = feed_key(self._L)
        self._records: dict[int, TerminalRecord] = {}
        self._exact_tab = None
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
        """The terminal section's record at ``feed`` (m, in [0, n L]), solving it if needed.

        With ``"exact"`` the record equals :meth:`solve_many`'s to the bit: both run the
        kernels of :mod:`~cdslm_gym.tipfollow.exact_kernels`. Before they did (releases up
        to issue #12) this scalar solver squared with CPython's ``x ** 2`` (libm ``pow``)
        where the block solver and now both compute ``x * x``; its records therefore differ
        from the previous release's by a few ulp at about 1 feed in 1000 (8 of 18,000
        random feeds on five paths moved the target, by at most 1.7e-16 m; the records
        replayed from those by up to 1e-15 rad in the joint angles), where they now equal
        the block solver's, which did not change."""
        feed = check_real("feed", feed, low=0.0, high=self.max_feed + FEED_QUANTUM)
        return self._solve(feed)

    def _solve(self, feed: float) -> TerminalRecord:
        return self._solve_key(feed_key(feed))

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
        # Eq. 10-11 for one section: u = R_prev^T (target - K_n) / |target - K_n|
        cx, cy, cz = centre.tolist()
        tx, ty, tz = target.tolist()
        r_rows = r_prev.tolist()
        t1, t2, dist = section_inverse(tx - cx, ty - cy, tz - cz, r_rows)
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
        rot = section_frame(r_rows, t1, t2)  # R = R_prev Q
        tip = np.array([cx + L * rot[0][0], cy + L * rot[1][0], cz + L * rot[2][0]])
        return TerminalRecord(feed, np.array([t1, t2]), np.array(rot), tip, target,
                              abs(dist - L), arc, index)

    @property
    def link_key(self) -> int:
        """One link length L in record keys (:func:`feed_key`): the record at feed f needs
        the one ``link_key`` keys below it."""
        return self._key_L

    def solve_many(self, feeds) -> list[TerminalRecord]:
        """The records at ``feeds`` (m, each in [0, n L]), in their order, solving those not
        held yet. ``"exact"`` solves the missing ones in blocks of one link length of feed
        (:meth:`_solve_block`): a record at feed f needs only the one at f - L, so every
        feed of ``[f0, f0 + L)`` is solved at once, in numpy, once those below f0 are
        known; the other methods solve one at a time. The records equal :meth:`solve`'s
        to the bit (the same kernels, row by row)."""
        keys = [feed_key(f) for f in feeds]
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

    _solve_many = solve_many  # the old private name (courses/design.py), until it switches

    def _solve_block(self, keys: list[int]) -> None:
        """Solve the terminal records at ``keys`` (increasing, within one link length of
        feed of each other, so each one's record at f - L is held or on the feed line) as
        one batch: the sphere tracing and secant iteration of :meth:`_exact` (its kernels,
        row by row) and Eq. 10-11 of :meth:`_solve_terminal` (elementwise in numpy, the
        same operations as the scalar solver's). A block with a joint beyond its limit
        (with ``check_limits``) or past the path's end is solved one at a time instead,
        which raises as :meth:`solve` does."""
        t_start = time.perf_counter()
        L = self._L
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
        found = self._block_targets(centre, arc_lo)
        self.finder_time += time.perf_counter() - t_start
        if found is None or not self._block_records(keys, feed, centre, r_prev, *found):
            for key in keys:  # raises the scalar solver's error at the first such feed
                self._solve_key(key)

    def _block_targets(self, centre: np.ndarray, arc_lo: np.ndarray):
        """:meth:`_exact` for rows: the targets ``(K, 3)`` m and their arcs ``(K,)`` m on the
        path for sphere centres ``centre`` ``(K, 3)`` m and arcs ``arc_lo`` ``(K,)`` m; None
        when a row's sphere reaches past the path's end. The same kernels as the scalar
        solver's (:mod:`~cdslm_gym.tipfollow.exact_kernels`), row by row; the path's points
        are evaluated for all active rows at once."""
        n_k = len(arc_lo)
        verts, arcs, params = self._exact_tables()
        seg = np.empty(n_k, dtype=np.int64)
        state = np.empty((n_k, N_STATE))
        sphere_bracket_many(verts, arcs, params, centre, self._L, arc_lo, seg, state)
        if np.any(seg < 0):
            return None
        target = np.empty((n_k, 3))
        active = np.arange(n_k)
        done = np.empty(n_k, dtype=np.bool_)
        for _ in range(60):  # rows left unconverged keep the scalar solver's last t and point
            p = self.path.evaluate(state[active, 0])
            target[active] = p
            secant_step_many(p, centre, self._L, self.tol, active, state, done)
            active = active[~done[:active.size]]
            if not active.size:
                break
        return target, segment_arc(arcs, params, seg, state[:, 0])

    def _block_records(self, keys, feed, centre, r_prev, target, arc) -> bool:
        """Eq. 10-11 for the rows of a block and their records (False, recording nothing,
        when a joint is beyond its limit with ``check_limits``)."""
        L = self._L
        # Eq. 10-11 per row, vectorised: kinematics.section_inverse / section_frame's operations
        # in their order (bitwise equal; a Python loop over them doubles a table's build time)
        d = target - centre
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
        r = r_prev
        ux = (r[:, 0, 0] * d[:, 0] + r[:, 1, 0] * d[:, 1] + r[:, 2, 0] * d[:, 2]) / dist
        uy = (r[:, 0, 1] * d[:, 0] + r[:, 1, 1] * d[:, 1] + r[:, 2, 1] * d[:, 2]) / dist
        uz = (r[:, 0, 2] * d[:, 0] + r[:, 1, 2] * d[:, 1] + r[:, 2, 2] * d[:, 2]) / dist
        t1, t2 = np.arctan2(uy, ux), np.arcsin(np.minimum(np.maximum(uz, -1.0), 1.0))
        lim = self.robot.joint_limit
        if self.check_limits and (np.any(np.abs(t1) > lim) or np.any(np.abs(t2) > lim)):
            return False
        rows = section_rotation_rows(np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2))
        q = np.stack([np.stack(np.broadcast_arrays(*row), axis=-1) for row in rows], axis=1)
        rot = (r[:, :, 0, None] * q[:, None, 0] + r[:, :, 1, None] * q[:, None, 1]
               + r[:, :, 2, None] * q[:, None, 2])  # R_prev Q, summed as the scalar one
        tip = centre + L * rot[:, :, 0]
        angles = np.stack([t1, t2], axis=-1)
        chord = np.abs(dist - L)
        records = self._records
        for row, key in enumerate(keys):
            records[key] = TerminalRecord(float(feed[row]), angles[row], rot[row], tip[row],
                                          target[row], float(chord[row]), float(arc[row]), -1)
        return True


    # ------------------------------------------------------------------ target finders
    def _too_short(self, feed: float) -> PathTooShortError:
        return PathTooShortError(
            f"the path (length {self.path.length:.6f} m) ends before the tip can reach chord "
            f"distance L = {self._L} m from K_n at feed {feed:.6f} m; use a longer path or "
            "fewer steps")

    def _exact(self, c: np.ndarray, arc_lo: float, feed: float):
        """First forward crossing of the sphere |P - c| = L beyond arc length ``arc_lo``: the
        bracket by sphere tracing and the closed-form segment root, then the secant
        iteration on the path itself (:mod:`~cdslm_gym.tipfollow.exact_kernels`, the block
        solver's kernels)."""
        path, L, tol = self.path, self._L, self.tol
        verts, arcs, params = self._exact_tables()
        cx, cy, cz = c.tolist()
        j, *state = sphere_bracket(verts, arcs, params, cx, cy, cz, L, arc_lo)
        if j < 0:
            raise self._too_short(feed)
        for _ in range(60):
            p = path.evaluate(np.array([state[0]]))[0]
            px, py, pz = p.tolist()
            done, *state = secant_step(px, py, pz, cx, cy, cz, L, tol, *state)
            if done:
                break
        return p, float(segment_arc(arcs, params, j, state[0])), -1

    def _exact_tables(self):
        """The path's dense polyline for the exact kernels: vertices ``(N, 3)`` m, their arcs
        ``(N,)`` m and curve parameters ``(N,)``, contiguous float64, built on first use."""
        if self._exact_tab is None:
            path = self.path
            self._exact_tab = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in
                                    (path.vertices, path.vertex_arcs, path.vertex_params))
        return self._exact_tab

    def _bisection(self, c: np.ndarray, arc_lo: float, feed: float):
        """March along the path by L/8 from ``arc_lo`` until outside the sphere, then bisect
        on the curve parameter until the chord is within ``tol`` of L (both on the path
        itself; the arc-to-parameter map of the march is the dense table's)."""
        path = self.path
        L, tol = self._L, self.tol
        arcs, params = path.arc_list, path.param_list
        cx, cy, cz = c.tolist()
        end = path.length

        def chord(t):
            px, py, pz = path.evaluate(np.array([t]))[0].tolist()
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
        return path.evaluate(np.array([mid]))[0], float(path.arc_of_param(mid)), -1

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
        key = feed_key(feed)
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
