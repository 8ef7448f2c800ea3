"""numba kernels of :mod:`cdslm_gym.courses`' design geometry (the reference body's swept
capsules against candidate obstacles). Points are ``(3,)`` or ``(M, 3)`` float64, m.

Each kernel computes what the numpy expression beside its caller computed (the same
formulas, in the same order of cases), one segment at a time, so it needs no
temporaries and can stop early.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def segment_distance(p0, p1, q0, q1) -> float:
    """Distance (m) between segments ``[p0, p1]`` and ``[q0, q1]`` (Ericson 2005,
    Sect. 5.1.9), as ``courses._segment_distance`` for one pair."""
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    eps = 1e-18
    denom = a * e - b * b
    if denom > eps * max(a * e, eps):
        s = min(max((b * f - c * e) / denom, 0.0), 1.0)
    else:
        s = 0.0
    t = (b * s + f) / e if e > eps else 0.0
    if t < 0.0:
        s = min(max(-c / a, 0.0), 1.0) if a > eps else 0.0
    elif t > 1.0:
        s = min(max((b - c) / a, 0.0), 1.0) if a > eps else 0.0
    t = min(max(t, 0.0), 1.0)
    dx = (p0[0] + s * d1x) - (q0[0] + t * d2x)
    dy = (p0[1] + s * d1y) - (q0[1] + t * d2y)
    dz = (p0[2] + s * d1z) - (q0[2] + t * d2z)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _point_segment_distance(c, p0, p1) -> float:
    dx, dy, dz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    wx, wy, wz = c[0] - p0[0], c[1] - p0[1], c[2] - p0[2]
    dd = dx * dx + dy * dy + dz * dz
    t = (wx * dx + wy * dy + wz * dz) / dd if dd > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    ex, ey, ez = wx - t * dx, wy - t * dy, wz - t * dz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True)
def blocks(a, b, order, size):
    """Bounding spheres of the segments ``order[k size:(k + 1) size]``: centres ``(K, 3)``
    (the mean of their ends) and radii ``(K,)`` (the farthest end, so every point of
    every segment of the block is inside)."""
    n = order.size
    k = (n + size - 1) // size
    centre = np.zeros((k, 3))
    radius = np.zeros(k)
    for blk in range(k):
        lo, hi = blk * size, min(n, (blk + 1) * size)
        for m in range(lo, hi):
            i = order[m]
            for j in range(3):
                centre[blk, j] += a[i, j] + b[i, j]
        for j in range(3):
            centre[blk, j] /= 2 * (hi - lo)
        r = 0.0
        for m in range(lo, hi):
            i = order[m]
            ra = (a[i, 0] - centre[blk, 0]) ** 2 + (a[i, 1] - centre[blk, 1]) ** 2 \
                + (a[i, 2] - centre[blk, 2]) ** 2
            rb = (b[i, 0] - centre[blk, 0]) ** 2 + (b[i, 1] - centre[blk, 1]) ** 2 \
                + (b[i, 2] - centre[blk, 2]) ** 2
            r = max(r, ra, rb)
        radius[blk] = math.sqrt(r) * (1.0 + 1e-12) + 1e-12
    return centre, radius


@njit(cache=True)
def axis_distance(p0, p1, a, b, order, size, centre, radius, bound) -> float:
    """``min(bound, smallest distance from [p0, p1] to the segments [a_i, b_i])`` (m):
    blocks of ``size`` segments (``order``, :func:`blocks`) whose bounding sphere is no
    nearer than the best so far are skipped."""
    best = bound
    n = order.size
    for blk in range(centre.shape[0]):
        if _point_segment_distance(centre[blk], p0, p1) - radius[blk] >= best:
            continue
        for m in range(blk * size, min(n, (blk + 1) * size)):
            i = order[m]
            d = segment_distance(p0, p1, a[i], b[i])
            if d < best:
                best = d
    return best


@njit(cache=True)
def radial_need(a, b, origin, direction, lo_gap, hi_gap, w_lo, w_hi, g, outer) -> float:
    """Largest ``rho_max + g_w`` over the windows w (axial ranges ``[w_lo, w_hi]`` about
    the line ``origin + z direction``, gaps ``g``) and the segments ``[a_i, b_i]`` whose
    part inside window w comes nearer than ``outer + g_w`` to the line (its smallest
    distance), among the segments reaching into ``[lo_gap, hi_gap]``; 0 if none: one
    sweep of ``courses._radial_need`` (``courses._line_window`` for each window)."""
    need = 0.0
    ux, uy, uz = direction[0], direction[1], direction[2]
    for i in range(a.shape[0]):
        ax, ay, az = a[i, 0] - origin[0], a[i, 1] - origin[1], a[i, 2] - origin[2]
        bx, by, bz = b[i, 0] - origin[0], b[i, 1] - origin[1], b[i, 2] - origin[2]
        za = ax * ux + ay * uy + az * uz
        zb = bx * ux + by * uy + bz * uz
        if max(za, zb) < lo_gap or min(za, zb) > hi_gap:
            continue
        dz = zb - za
        flat = abs(dz) > 1e-15
        wax, way, waz = ax - za * ux, ay - za * uy, az - za * uz
        ex, ey, ez = b[i, 0] - a[i, 0], b[i, 1] - a[i, 1], b[i, 2] - a[i, 2]
        wdx, wdy, wdz = ex - dz * ux, ey - dz * uy, ez - dz * uz
        ww = wdx * wdx + wdy * wdy + wdz * wdz
        for w in range(w_lo.size):
            lo, hi = w_lo[w], w_hi[w]
            if flat:
                t_lo = (lo - za) / dz
                t_hi = (hi - za) / dz
            else:
                t_lo = -np.inf if za >= lo else np.inf
                t_hi = np.inf if za <= hi else -np.inf
            t0 = max(min(t_lo, t_hi), 0.0)
            t1 = min(max(t_lo, t_hi), 1.0)
            if not t0 <= t1:
                continue
            x0, y0, z0 = wax + t0 * wdx, way + t0 * wdy, waz + t0 * wdz
            x1, y1, z1 = wax + t1 * wdx, way + t1 * wdy, waz + t1 * wdz
            rho0 = math.sqrt(x0 * x0 + y0 * y0 + z0 * z0)
            rho1 = math.sqrt(x1 * x1 + y1 * y1 + z1 * z1)
            ts = -(wax * wdx + way * wdy + waz * wdz) / ww if ww > 1e-18 else t0
            ts = min(max(ts, t0), t1)
            xs, ys, zs = wax + ts * wdx, way + ts * wdy, waz + ts * wdz
            rho_s = math.sqrt(xs * xs + ys * ys + zs * zs)
            if min(min(rho0, rho1), rho_s) < outer + g[w]:
                need = max(need, max(rho0, rho1) + g[w])
    return need
