"""Compiled (numba) kernels of the foot point of a point on a path
(:meth:`cdslm_gym.core.paths.Path.closest_near`): Newton on the cubic Hermite interpolant of
the dense table, the window and global vertex searches, the refinement from a vertex.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ['foot_near', 'foot_near_many']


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
