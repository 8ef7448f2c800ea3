"""Compiled (numba) kernels of the per-step path: each is the one implementation of its idea,
called by the single env, the batched env and the core alike, so that a step costs
microseconds rather than a hundred numpy calls. Callers validate their inputs; the kernels
trust them (shapes, finiteness, ranges).

* the foot point of a point on a path (:meth:`cdslm_gym.paths.Path.closest_near`): Newton on
  the cubic Hermite interpolant of the dense table, the window and global vertex searches,
  the refinement from a vertex;
* the record write and replay of :class:`cdslm_gym.tipfollow.FeedRecord`;
* the env step's derived quantities (:class:`cdslm_gym.envs.CDSLMEnv`): the reference
  configuration and the body's deviation from it, the cables' geometric slack, the
  observation vector; and the single env's step in two calls, :func:`command` (the action
  applied: feed, commanded joints, record write and replay) before the physics and
  :func:`measure` (all of the above and the observation) after it;
* the universal-joint motor chain of the pair drive (:mod:`cdslm_gym.sim.drive`) and the
  simulator's finiteness check.

Each has a ``*_many`` form looping over rows for the batched env (:mod:`cdslm_gym.vector`).
Compiled on first use and cached beside this file (numba's ``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["foot_near", "foot_near_many", "record_write", "record_replay", "record_write_many",
           "record_replay_many", "cable_lengths4", "reference_deviation",
           "reference_deviation_many",
           "geometric_slack", "geometric_slack_many", "universal_motor", "universal_motor_many",
           "observation", "observation_many", "command", "measure", "finite_state"]


# ----------------------------------------------------------------------------- paths
@njit(cache=True)
def _jet(c, u, px, py, pz):
    """On the cubic ``c`` (12,) at ``u``: half the first and second derivatives of the
    squared distance to p, ``g = (P - p).P'`` and ``hess = |P'|^2 + (P - p).P''``, and
    ``|P'|^2``. Returns ``(g, hess, speed2)``."""
    rx = c[0] + u * (c[3] + u * (c[6] + u * c[9])) - px
    ry = c[1] + u * (c[4] + u * (c[7] + u * c[10])) - py
    rz = c[2] + u * (c[5] + u * (c[8] + u * c[11])) - pz
    dx = c[3] + u * (2.0 * c[6] + 3.0 * u * c[9])
    dy = c[4] + u * (2.0 * c[7] + 3.0 * u * c[10])
    dz = c[5] + u * (2.0 * c[8] + 3.0 * u * c[11])
    speed2 = dx * dx + dy * dy + dz * dz
    hess = (speed2 + rx * (2.0 * c[6] + 6.0 * u * c[9]) + ry * (2.0 * c[7] + 6.0 * u * c[10])
            + rz * (2.0 * c[8] + 6.0 * u * c[11]))
    return rx * dx + ry * dy + rz * dz, hess, speed2


@njit(cache=True)
def _distance(c, u, px, py, pz):
    """Distance from p to the cubic ``c`` at ``u``."""
    rx = c[0] + u * (c[3] + u * (c[6] + u * c[9])) - px
    ry = c[1] + u * (c[4] + u * (c[7] + u * c[10])) - py
    rz = c[2] + u * (c[5] + u * (c[8] + u * c[11])) - pz
    return math.sqrt(rx * rx + ry * ry + rz * rz)


@njit(cache=True)
def _newton(cubic, s, mean_ds, arc, px, py, pz, reach):
    """Newton from the foot arc ``arc`` of an earlier call, moving across segments; returns
    ``(ok, distance, arc)``, ok False where Newton is not safe (see Path.closest_near)."""
    n_seg = s.size - 1
    j = np.searchsorted(s, arc, side="right") - 1
    j = min(max(j, 0), n_seg - 1)
    u = min(max((arc - s[j]) / (s[j + 1] - s[j]), 0.0), 1.0)
    x0 = j + u
    limit = reach / mean_ds
    converged = False
    for _ in range(12):
        g, hess, speed2 = _jet(cubic[j], u, px, py, pz)
        # hess = |P'|^2 (1 - d kappa cos): above |P'|^2 on the convex side; vanishing at
        # the centre of curvature, where the foot is ambiguous: keep off that half
        if hess < 0.5 * speed2:
            return False, 0.0, 0.0
        step = g / hess
        x = j + u - step
        if abs(x - x0) > limit:
            return False, 0.0, 0.0
        if x <= 0.0:  # the path's start: the foot if the distance rises from there
            j, u = 0, 0.0
        elif x >= n_seg:
            j, u = n_seg - 1, 1.0
        else:
            j = min(int(x), n_seg - 1)
            u = x - j
        # quadratic convergence: after a move below 0.1 um the foot is within ~1e-13 m
        if abs(step) * math.sqrt(speed2) <= 1e-7 or (u == 0.0 and j == 0 and g > 0.0) or (
                u == 1.0 and j == n_seg - 1 and g < 0.0):
            converged = True
            break
    if not converged:
        return False, 0.0, 0.0
    return True, _distance(cubic[j], u, px, py, pz), s[j] + u * (s[j + 1] - s[j])


@njit(cache=True)
def _window_vertex(v, s, arc, px, py, pz, window):
    """The dense vertex nearest to p among those within ``window`` of ``arc``, or -1 where
    it lies on the window's edge (not the path's end) or the window holds < 2 vertices."""
    n_v = s.size
    lo = max(np.searchsorted(s, arc - window, side="left") - 1, 0)
    hi = min(np.searchsorted(s, arc + window, side="right") + 1, n_v)
    if hi - lo < 2:
        return -1
    best = np.inf
    i = lo
    for k in range(lo, hi):
        ex, ey, ez = v[k, 0] - px, v[k, 1] - py, v[k, 2] - pz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < best:
            best, i = d2, k
    if (i == lo and lo > 0) or (i == hi - 1 and hi < n_v):
        return -1
    return i


@njit(cache=True)
def _nearest_vertex(v, px, py, pz):
    """The dense vertex nearest to p, by brute force (a few microseconds for thousands)."""
    best = np.inf
    i = 0
    for k in range(v.shape[0]):
        ex, ey, ez = v[k, 0] - px, v[k, 1] - py, v[k, 2] - pz
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < best:
            best, i = d2, k
    return i


@njit(cache=True)
def _refine(v, s, cubic, i, px, py, pz):
    """Foot of p near dense vertex i: chord projection onto the segments either side, then
    Newton on the Hermite cubic, crossing into a neighbouring segment where the foot moves
    there. Returns ``(distance, arc)``."""
    n_seg = s.size - 1
    best, j, u = np.inf, 0, 0.0
    for jj in (i - 1, i):
        if jj < 0 or jj >= n_seg:
            continue
        ax, ay, az = v[jj, 0], v[jj, 1], v[jj, 2]
        ex, ey, ez = v[jj + 1, 0] - ax, v[jj + 1, 1] - ay, v[jj + 1, 2] - az
        uu = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) / (ex * ex + ey * ey + ez * ez)
        uu = min(max(uu, 0.0), 1.0)
        dq = (ax + uu * ex - px) ** 2 + (ay + uu * ey - py) ** 2 + (az + uu * ez - pz) ** 2
        if dq < best:
            best, j, u = dq, jj, uu
    for _ in range(16):
        g, hess, speed2 = _jet(cubic[j], u, px, py, pz)
        u_new = u - (g / hess if hess > 0.0 else g / speed2)  # Gauss-Newton if not convex
        if u_new < 0.0 and j > 0 and g > 0.0:
            j, u_new = j - 1, 1.0
        elif u_new > 1.0 and j < n_seg - 1 and g < 0.0:
            j, u_new = j + 1, 0.0
        else:
            u_new = min(max(u_new, 0.0), 1.0)
        moved = abs(u_new - u) * math.sqrt(speed2)
        u = u_new
        if moved <= 1e-7:
            break
    return _distance(cubic[j], u, px, py, pz), s[j] + u * (s[j + 1] - s[j])


@njit(cache=True)
def foot_near(v, s, cubic, mean_ds, smooth, px, py, pz, hint, window):
    """Distance from p to the path and the arc of its foot, near the arc ``hint``: Newton
    from the hint where safe (smooth paths), else the window's nearest vertex (the whole
    path's off the window's edge) and the refinement from it. ``v`` (nv, 3) dense vertices,
    ``s`` (nv,) their arcs, ``cubic`` (nv - 1, 12) the Hermite cubics. -> (distance, arc)."""
    if smooth:
        ok, dist, arc = _newton(cubic, s, mean_ds, hint, px, py, pz, window)
        if ok:
            return dist, arc
    i = _window_vertex(v, s, hint, px, py, pz, window)
    if i < 0:
        i = _nearest_vertex(v, px, py, pz)
    return _refine(v, s, cubic, i, px, py, pz)


@njit(cache=True)
def foot_near_many(v, s, cubic, mean_ds, smooth, points, hints, window, dist, arc):
    """:func:`foot_near` for rows of ``points`` (m, 3) and ``hints`` (m,), into ``dist`` and
    ``arc`` (m,)."""
    for k in range(points.shape[0]):
        dist[k], arc[k] = foot_near(v, s, cubic, mean_ds, smooth, points[k, 0], points[k, 1],
                                    points[k, 2], hints[k], window)


# ----------------------------------------------------------------------------- record
@njit(cache=True)
def record_write(feeds, angles, n, feed, a0, a1, quantum):
    """Record the terminal angles ``(a0, a1)`` at ``feed`` into ``feeds`` (K,) / ``angles``
    (K, 2) holding ``n`` records with increasing feeds; returns the new count. Records at
    or beyond ``feed - quantum`` are dropped first (a retraction writes new history; the
    same feed overwrites), except that the record at feed 0 stays at feed 0. The caller
    makes room (K > n)."""
    while n > 0 and feeds[n - 1] >= feed - quantum:
        if n == 1 and feed < quantum:
            angles[0, 0], angles[0, 1] = a0, a1
            return 1
        n -= 1
    feeds[n] = feed
    angles[n, 0], angles[n, 1] = a0, a1
    return n + 1


@njit(cache=True)
def record_replay(feeds, angles, n, feed, n_sections, link_length, guide_tol, out):
    """All 2n joint angles at ``feed`` into ``out`` (2n,): section k replays the record at
    ``f = feed - (n - 1 - k) L``, linearly interpolated between recorded feeds, the first
    (last) record before (after) them; zero where ``f <= guide_tol`` (on the feed line and
    in the guide tube)."""
    for k in range(n_sections):
        f = feed - (n_sections - 1 - k) * link_length
        if f <= guide_tol:
            out[2 * k] = 0.0
            out[2 * k + 1] = 0.0
            continue
        j = np.searchsorted(feeds[:n], f, side="left")
        if j >= n:
            out[2 * k], out[2 * k + 1] = angles[n - 1, 0], angles[n - 1, 1]
        elif j == 0:
            out[2 * k], out[2 * k + 1] = angles[0, 0], angles[0, 1]
        else:
            f0 = feeds[j - 1]
            w = (f - f0) / (feeds[j] - f0)
            out[2 * k] = angles[j - 1, 0] + w * (angles[j, 0] - angles[j - 1, 0])
            out[2 * k + 1] = angles[j - 1, 1] + w * (angles[j, 1] - angles[j - 1, 1])


@njit(cache=True)
def record_write_many(feeds, angles, n, feed, term, quantum):
    """:func:`record_write` for every row: ``feeds`` (N, K), ``angles`` (N, K, 2), counts
    ``n`` (N,) (updated in place), ``feed`` (N,), ``term`` (N, 2)."""
    for i in range(feeds.shape[0]):
        n[i] = record_write(feeds[i], angles[i], n[i], feed[i], term[i, 0], term[i, 1], quantum)


@njit(cache=True)
def record_replay_many(feeds, angles, n, feed, n_sections, link_length, guide_tol, out):
    """:func:`record_replay` for every row, into ``out`` (N, 2n)."""
    for i in range(feeds.shape[0]):
        record_replay(feeds[i], angles[i], n[i], feed[i], n_sections, link_length, guide_tol,
                      out[i])


# ----------------------------------------------------------------------------- env step
@njit(cache=True)
def reference_deviation(ref_kp, ref_dkp, ref_err, spacing, last_feed, feed, kp, out_ref):
    """The reference (exact tip-following) key points at ``feed``, linearly interpolated on
    the table's grid (``ref_kp`` (G, n+1, 3), its differences ``ref_dkp`` (G-1, n+1, 3),
    spacing m, feeds clamped to [0, last_feed]) into ``out_ref`` (n+1, 3), and the body's
    deviation from it: returns ``(reference tip error, largest and mean |K_j - K_j^ref|
    over j = 2..n+1)``, m."""
    x = min(max(feed, 0.0), last_feed) / spacing
    k = min(int(x), ref_kp.shape[0] - 2)
    w = x - k
    worst, total = 0.0, 0.0
    for j in range(ref_kp.shape[1]):
        d2 = 0.0
        for c in range(3):
            r = ref_kp[k, j, c] + w * ref_dkp[k, j, c]
            out_ref[j, c] = r
            e = kp[j, c] - r
            d2 += e * e
        if j > 0:
            d = math.sqrt(d2)
            worst = max(worst, d)
            total += d
    return ref_err[k] + w * (ref_err[k + 1] - ref_err[k]), worst, total / (ref_kp.shape[1] - 1)


@njit(cache=True)
def cable_lengths4(t1, t2, h, r):
    """The four cable lengths (m) of a section with angles ``t1``, ``t2`` (rad), disc
    spacing ``h`` and cable radius ``r``, in closed form: with holes ``a = (-h/2, y, z)``,
    ``b = (h/2, y, z)`` (y, z = +-r) and Q the section's rotation,
    ``L^2 = |Q b - a|^2 = h^2/2 + 2 r^2 - 2 a.Q b``, i.e.

        L_0,2^2 = h^2/2 (1 + c1 c2) + 2 r^2 (1 - c1) -+ h r s1 (1 + c2),
        L_1,3^2 = h^2/2 (1 + c1 c2) + 2 r^2 (1 - c2) -+ h r s2 (1 + c1)

    (c_i, s_i the cosine and sine of t1, t2); for one rotation alone the in-plane pair is
    Eq. 2-4. Returns ``(L0, L1, L2, L3)``."""
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    base = 0.5 * h * h * (1.0 + c1 * c2) + 2.0 * r * r
    u1, u2 = h * r * s1 * (1.0 + c2), h * r * s2 * (1.0 + c1)
    b1, b2 = base - 2.0 * r * r * c1, base - 2.0 * r * r * c2
    return math.sqrt(b1 - u1), math.sqrt(b2 - u2), math.sqrt(b1 + u1), math.sqrt(b2 + u2)


@njit(cache=True)
def geometric_slack(t1, t2, h, r, ideal, universal, cab_a, cab_b, cab_c, out):
    """Slack (m) of one section's four cables (angles ``t1``, ``t2`` rad) as the drive
    leaves it, into ``out`` (4,): rest length minus hole-to-hole length (the closed form
    of :func:`cdslm_gym.kinematics.section_cable_lengths`), >= 0. ``ideal``: every cable
    exact (no slack); else the pair drive, which shortens the pulling cable of each pair
    by d and lets the other out by as much, d exact for the universal joint's pulling
    cable (``universal``) or Eq. 2-4 for each angle alone (L^2 = A + B cos - C sin)."""
    if ideal:
        for c in range(4):
            out[c] = 0.0
        return
    l0, l1, l2, l3 = cable_lengths4(t1, t2, h, r)
    if universal:
        d1 = h - (l0 if t1 >= 0.0 else l2)
        d2 = h - (l1 if t2 >= 0.0 else l3)
    else:
        d1 = h - math.sqrt(cab_a + cab_b * math.cos(abs(t1)) - cab_c * math.sin(abs(t1)))
        d2 = h - math.sqrt(cab_a + cab_b * math.cos(abs(t2)) - cab_c * math.sin(abs(t2)))
    d1 = 0.0 if t1 == 0.0 else (d1 if t1 > 0.0 else -d1)
    d2 = 0.0 if t2 == 0.0 else (d2 if t2 > 0.0 else -d2)
    out[0] = max(h - d1 - l0, 0.0)
    out[1] = max(h - d2 - l1, 0.0)
    out[2] = max(h + d1 - l2, 0.0)
    out[3] = max(h + d2 - l3, 0.0)


@njit(cache=True)
def universal_motor(theta, h, r, scale, out):
    """Motor angles (rad) of the pair drive that make each pair's pulling cable exactly as
    long as the universal joint needs, into ``out`` (2n,): ``sign(theta_i) (h - L_inner)``
    (the inner cable's closed-form length) times ``scale = 2 I / D`` (Eq. 1 inverted)."""
    for k in range(theta.size // 2):
        t1, t2 = theta[2 * k], theta[2 * k + 1]
        l0, l1, l2, l3 = cable_lengths4(t1, t2, h, r)
        # the inner (pulling) cable: 0 / 1 for a positive angle, 2 / 3 for a negative one
        d1 = h - (l0 if t1 >= 0.0 else l2)
        d2 = h - (l1 if t2 >= 0.0 else l3)
        out[2 * k] = 0.0 if t1 == 0.0 else scale * (d1 if t1 > 0.0 else -d1)
        out[2 * k + 1] = 0.0 if t2 == 0.0 else scale * (d2 if t2 > 0.0 else -d2)


@njit(cache=True)
def observation(table, inv_ds, stride, last, s, v, foot_arc, spacing, n_look, tip, rot,
                ref_tip, head, tail, out):
    """The observation vector into ``out`` (6 + 3 (n_look + 2) + 6,) float32: ``head``
    (6,) (terminal angles and velocities, feed, progress), then the lookahead points (arcs
    ``foot_arc + k spacing``, k = 1..n_look), the foot point and ``ref_tip``, each less
    ``tip`` and rotated into the tip frame (``rot`` (3, 3), world <- tip: R^T (p - tip)),
    then ``tail`` (6,) (clearances, cable slack). Path points come from the equal-arc
    ``table`` (rows i, i + stride, ..; ``inv_ds`` 1/m, ``last`` its last row below the
    path's end) or, near the end, from the dense vertices ``v`` at arcs ``s`` (clamped)."""
    for i in range(6):
        out[i] = head[i]
    x = foot_arc * inv_ds
    i0 = int(x)
    f = x - i0
    fast = i0 + stride * n_look < last
    for k in range(n_look + 2):
        # slot k: lookahead k + 1 for k < n_look, then the foot (arc offset 0), then ref
        if k == n_look + 1:
            px, py, pz = ref_tip[0], ref_tip[1], ref_tip[2]
        else:
            m = k + 1 if k < n_look else 0
            if fast:
                a = i0 + stride * m
                px = table[a, 0] + f * (table[a + 1, 0] - table[a, 0])
                py = table[a, 1] + f * (table[a + 1, 1] - table[a, 1])
                pz = table[a, 2] + f * (table[a + 1, 2] - table[a, 2])
            else:
                arc = foot_arc + m * spacing
                j = np.searchsorted(s, arc, side="right") - 1
                j = min(j, s.size - 2)
                w = min((arc - s[j]) / (s[j + 1] - s[j]), 1.0)  # beyond the end: the end
                px = v[j, 0] + w * (v[j + 1, 0] - v[j, 0])
                py = v[j, 1] + w * (v[j + 1, 1] - v[j, 1])
                pz = v[j, 2] + w * (v[j + 1, 2] - v[j, 2])
        ex, ey, ez = px - tip[0], py - tip[1], pz - tip[2]
        for c in range(3):
            out[6 + 3 * k + c] = ex * rot[0, c] + ey * rot[1, c] + ez * rot[2, c]
    base = 6 + 3 * (n_look + 2)
    for i in range(6):
        out[base + i] = tail[i]


@njit(cache=True)
def command(action, feed0, q_prev, feed_step, retraction, max_feed, max_step, limit, terminal,
            rec_feeds, rec_angles, rec_n, quantum, n_sections, link_length, q_out, counts):
    """One env action (``action`` (3,) or (1 + 2n,), in [-1, 1]; clipped there) applied to
    the commanded state (``feed0`` m, joints ``q_prev`` (2n,) rad): the new feed, ``feed0``
    plus ``action[0] feed_step`` (``retraction``) or ``(action[0] + 1) / 2 feed_step``,
    held in [0, ``max_feed``]; the commanded joints (the terminal pair, or all 2n) moved by
    ``action[1:] max_step`` and held at +-``limit``; and the 2n joint angles into
    ``q_out``: with ``terminal`` the pair written to the record (:func:`record_write`, at
    least one free row) and every section replayed from it (:func:`record_replay`,
    sections on the feed line straight), else the moved joints with the sections still in
    the guide tube (joint centre ``K_k`` at x <= -L, ``feed - (n - 1 - k) L <= 1e-12``)
    straight. Returns the feed and ``sum(clipped action ** 2)``; ``counts`` (3,) int gets
    the clipped entries, the joint-limit hits and the record's new count; ``counts[0] = -1``
    and nothing changed if the action is not finite."""
    for i in range(action.size):
        if not math.isfinite(action[i]):
            counts[0] = -1
            return feed0, 0.0
    clipped, hits = 0, 0
    vals = np.empty(action.size)
    action_sq = 0.0
    for i in range(action.size):
        x = float(action[i])
        if x > 1.0 or x < -1.0:
            x = 1.0 if x > 1.0 else -1.0
            clipped += 1
        vals[i] = x
        action_sq += x * x
    df = vals[0] * feed_step if retraction else 0.5 * (vals[0] + 1.0) * feed_step
    feed = min(max(feed0 + df, 0.0), max_feed)
    first = q_prev.size - 2 if terminal else 0
    for i in range(first, q_prev.size):
        t = q_prev[i] + vals[1 + i - first] * max_step
        if t > limit or t < -limit:
            t = limit if t > limit else -limit
            hits += 1
        q_out[i] = t
    n = rec_n
    if terminal:
        n = record_write(rec_feeds, rec_angles, rec_n, feed, q_out[first], q_out[first + 1],
                         quantum)
        record_replay(rec_feeds, rec_angles, n, feed, n_sections, link_length, 1e-12, q_out)
    else:
        k = 0
        while k < n_sections and feed - (n_sections - 1 - k) * link_length <= 1e-12:
            q_out[2 * k] = 0.0
            q_out[2 * k + 1] = 0.0
            k += 1
    counts[0], counts[1], counts[2] = clipped, hits, n
    return feed, action_sq


# constants of :func:`measure`, per env and episode, by position in its ``consts`` array
MEASURE_CONSTS = ("ref_spacing", "ref_last_feed", "disc_spacing", "cable_radius", "ideal",
                  "universal", "cab_a", "cab_b", "cab_c", "look_inv_ds", "look_stride",
                  "look_last", "lookahead_spacing", "n_lookahead", "goal_arc", "foot_window")
# the scalars :func:`measure` returns in ``out``, by position
MEASURE_OUT = ("tip_error", "foot_arc", "reference_tip_error", "body_deviation",
               "mean_body_deviation", "pulling_slack", "progress", "slack_0", "slack_1",
               "slack_2", "slack_3")


@njit(cache=True)
def measure(site_xpos, key_rows, tip_xmat, v, s, cubic, mean_ds, smooth, ref_kp, ref_dkp,
            ref_err, table, path_s, path_v, consts, feed, q1, q2, qd1, qd2, foot_hint,
            clear_tip, clear_body, physics, ctrl, ten_length, cables, kp, rot, out_ref, out,
            obs):
    """One env state's derived quantities and its observation, in one call: the key points
    ``kp`` (n+1, 3) (rows ``key_rows`` of ``site_xpos``) and the tip rotation ``rot``
    (3, 3) copied from the data; the tip's foot on the path (:func:`foot_near` from arc
    ``foot_hint``); the reference configuration ``out_ref`` and the body's deviation
    (:func:`reference_deviation`); the terminal section's cable slack (angles ``q1``,
    ``q2``): :func:`geometric_slack`, or with ``physics`` the actuators' rest lengths less
    the tendons' lengths (``cables`` (8,): the four actuators in ``ctrl``, then the four
    tendons in ``ten_length``), and the pulling cables' slack beyond the geometric one; the
    progress ``foot arc / goal arc`` in [0, 1]; and the :func:`observation` into ``obs``.
    The scalars go into ``out`` in the order of ``MEASURE_OUT``; ``consts`` holds the
    values named by ``MEASURE_CONSTS``."""
    for j in range(key_rows.size):
        for c in range(3):
            kp[j, c] = site_xpos[key_rows[j], c]
    for a in range(3):
        for b in range(3):
            rot[a, b] = tip_xmat[a, b]
    n = key_rows.size - 1
    tip_err, arc = foot_near(v, s, cubic, mean_ds, smooth, kp[n, 0], kp[n, 1], kp[n, 2],
                             foot_hint, consts[15])
    ref_e, worst, mean = reference_deviation(ref_kp, ref_dkp, ref_err, consts[0], consts[1],
                                             feed, kp, out_ref)
    geo = out[7:11]
    geometric_slack(q1, q2, consts[2], consts[3], consts[4] != 0.0, consts[5] != 0.0,
                    consts[6], consts[7], consts[8], geo)
    pulling = 0.0
    if physics:
        # the pulling cables' slack beyond what the commanded geometry leaves (the decoupled
        # drive cannot take all of it up, kinematics.pair_slack): in the physics, lost
        # tension; zero in the kinematic backend by definition
        for c in range(4):
            g = geo[c]
            geo[c] = max(ctrl[cables[c]] - ten_length[cables[4 + c]], 0.0)  # slack now
            if (c == 0 and q1 >= 0.0) or (c == 2 and q1 < 0.0) or \
                    (c == 1 and q2 >= 0.0) or (c == 3 and q2 < 0.0):
                pulling += max(geo[c] - g, 0.0)
    goal = consts[14]
    progress = min(max(arc / goal, 0.0), 1.0) if goal > 0 else 0.0
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = \
        tip_err, arc, ref_e, worst, mean, pulling, progress
    observation(table, consts[9], int(consts[10]), int(consts[11]), path_s, path_v, arc,
                consts[12], int(consts[13]), kp[n], rot, out_ref[n],
                (q1, q2, qd1, qd2, feed, progress),
                (clear_tip, clear_body, geo[0], geo[1], geo[2], geo[3]), obs)


@njit(cache=True)
def universal_motor_many(theta, h, r, scale, out):
    """:func:`universal_motor` for rows of ``theta`` (m, 2n), into ``out`` (m, 2n)."""
    for i in range(theta.shape[0]):
        universal_motor(theta[i], h, r, scale, out[i])


@njit(cache=True)
def geometric_slack_many(t1, t2, h, r, ideal, universal, cab_a, cab_b, cab_c, out):
    """:func:`geometric_slack` for arrays of angles ``t1``, ``t2`` (m,), into ``out``
    (m, 4)."""
    for i in range(t1.size):
        geometric_slack(t1[i], t2[i], h, r, ideal, universal, cab_a, cab_b, cab_c, out[i])


@njit(cache=True)
def step_ok(qpos, qvel, qacc, warnings, watched, before):
    """Whether a MuJoCo step went well: none of the ``watched`` warnings' counts
    (``warnings[watched]``) moved from ``before`` and :func:`finite_state`."""
    for k in range(watched.size):
        if warnings[watched[k]] != before[k]:
            return False
    return finite_state(qpos, qvel, qacc)


@njit(cache=True)
def finite_state(qpos, qvel, qacc):
    """Whether every entry of qpos, qvel and qacc is finite."""
    total = 0.0
    for a in (qpos, qvel, qacc):
        for x in a:
            total += x
    return math.isfinite(total)


@njit(cache=True)
def reference_deviation_many(ref_kp, ref_dkp, ref_err, spacing, last_feed, feed, kp, out_ref,
                             out_err, out_max, out_mean):
    """:func:`reference_deviation` for rows: ``feed`` (N,), ``kp`` (N, n+1, 3), into
    ``out_ref`` (N, n+1, 3) and ``out_err``, ``out_max``, ``out_mean`` (N,)."""
    for i in range(feed.size):
        out_err[i], out_max[i], out_mean[i] = reference_deviation(
            ref_kp, ref_dkp, ref_err, spacing, last_feed, feed[i], kp[i], out_ref[i])


@njit(cache=True)
def observation_many(table, inv_ds, stride, last, s, v, foot_arc, spacing, n_look, tip, rot,
                     ref_tip, head, tail, out):
    """:func:`observation` for rows: ``foot_arc`` (N,), ``tip``, ``ref_tip`` (N, 3), ``rot``
    (N, 3, 3), ``head``, ``tail`` (N, 6), into ``out`` (N, dim)."""
    for i in range(foot_arc.size):
        observation(table, inv_ds, stride, last, s, v, foot_arc[i], spacing, n_look, tip[i],
                    rot[i], ref_tip[i], head[i], tail[i], out[i])
