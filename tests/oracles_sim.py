"""Independent numpy oracles of the compiled kernels of cdslm_gym.sim and cdslm_gym.courses
(production calls the kernels; these vectorised twins, written from the same formulas
independently, are what the tests compare them against)."""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["segment_distance", "line_window", "distance_bounds", "distance_search"]


def segment_distance(p0, p1, q0, q1) -> np.ndarray:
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


def line_window(a: np.ndarray, b: np.ndarray, origin: np.ndarray, direction: np.ndarray,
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


def _sphere_bounds(geo, p: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """``(k, B)`` lower bounds (m) of the spheres about ``p`` ``(k, 3)`` with ``radius``
    ``(k,)`` to each static geom of ``geo`` (a query's ``geometry``): distance to its
    oriented bounding box, signed distance for a plane, less the radius."""
    nb = geo.static.size
    rows = geo.box[:, 3:12].reshape(-1, 3, 3)  # (B, 3, 3): box axes as rows
    axes = np.concatenate([rows[:, k, :].T for k in range(3)], axis=1)  # (3, 3B)
    offset = np.einsum("bij,bj->bi", rows, geo.box[:, :3]).T.reshape(-1)  # (3B,)
    half = geo.box[:, 12:].T.reshape(-1)
    out = p @ axes  # (k, 3B): each centre in each box's frame, by axis
    out -= offset
    np.abs(out, out=out)
    out -= half
    np.maximum(out, 0.0, out=out)  # outside the box along each axis
    out *= out
    bound = out[:, :nb] + out[:, nb:2 * nb]
    bound += out[:, 2 * nb:]
    np.sqrt(bound, out=bound)
    bound -= radius[:, None]
    j = np.flatnonzero(geo.is_plane)
    if j.size:
        n, q = geo.box[j, 3:6], geo.box[j, :3]
        bound[:, j] = np.einsum("sk,bk->sb", p, n) - np.einsum(
            "bk,bk->b", q, n)[None] - radius[:, None]
    return bound


def distance_bounds(query, data: mujoco.MjData) -> np.ndarray:
    """Lower bounds ``(A, B)`` (m) on the distance of every (moving, static) pair of a
    :class:`~cdslm_gym.sim.distance.DistanceQuery` in ``data`` (after ``mj_kinematics``),
    from its public ``geometry``: each moving geom's covering spheres to each static
    geom's oriented bounding box (signed distance for a plane), and at least its bounding
    sphere's (the compiled candidates' bound, vectorised over all pairs)."""
    geo = query.geometry
    counts = np.diff(geo.sph_start)
    owner = np.repeat(np.arange(geo.moving.size), counts)
    rot = data.geom_xmat[geo.moving].reshape(-1, 3, 3)  # (A, 3, 3)
    pos = data.geom_xpos[geo.moving]
    p = pos[owner] + np.einsum("sij,sj->si", rot[owner], geo.sph[:, :3])
    bound = _sphere_bounds(geo, p, geo.sph[:, 3])
    if np.all(counts == 1):
        return bound
    # several spheres per geom: the smallest of them, and at least the bounding sphere's
    bound = np.minimum.reduceat(bound, geo.sph_start[:-1], axis=0)
    c = pos + np.einsum("aij,aj->ai", rot, geo.outer[:, :3])
    return np.maximum(bound, _sphere_bounds(geo, c, geo.outer[:, 3]))


def distance_search(query, data: mujoco.MjData, bound: np.ndarray, rows, distmax: float,
                    hint=None):
    """Best-first search over the pairs of ``rows`` (indices into ``query.moving``; None:
    all) given their ``bound`` (:func:`distance_bounds`), MuJoCo called pair by pair from
    Python. Returns ``(distance, (i, j))``: the smallest ``mj_geomDistance`` (m) and the
    pair's indices into ``moving`` and ``static``, or ``(distmax, None)`` if no pair is
    nearer than ``distmax``."""
    m = query.model
    ml, sl = query.moving.tolist(), query.static.tolist()
    best, pair = distmax, None
    sub = bound if rows is None else bound[rows]
    nb = len(sl)
    if hint is not None and (rows is None or hint[0] in rows):
        i, j = hint
        if bound[i, j] < best or bound[i, j] < 0.0:
            d = mujoco.mj_geomDistance(m, data, ml[i], sl[j], best, None)
            if d < best:
                best, pair = d, (i, j)
    flat = sub.reshape(-1)
    # a bound is a lower bound on a non-negative distance only: a pair whose bound is
    # negative may penetrate by more than it says, so every such pair is measured
    cand = np.flatnonzero((flat < best) | (flat < 0.0))
    cand = cand[np.argsort(flat[cand], kind="stable")]
    for k in cand.tolist():
        if flat[k] >= best and flat[k] >= 0.0:
            break
        r, j = divmod(k, nb)
        i = r if rows is None else int(np.asarray(rows)[r])
        if pair is not None and (i, j) == pair:
            continue
        d = mujoco.mj_geomDistance(m, data, ml[i], sl[j], best, None)
        if d < best:
            best, pair = d, (i, j)
    return best, pair
