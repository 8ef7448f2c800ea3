"""numba kernels of :class:`~cdslm_gym.sim.distance.DistanceQuery`: the lower bounds on
the distance of (moving geom, static geom) pairs and the pairs that a search must measure.

Array layouts (all float64 unless said; m and unit vectors):

* ``sph`` ``(S, 4)``: covering spheres, centre in its geom's frame and radius;
  ``sph_start`` ``(A + 1,)`` int: the spheres of moving geom i are
  ``sph_start[i]:sph_start[i + 1]``; ``moving`` ``(A,)`` int: model geom ids;
  ``outer`` ``(A, 4)``: each moving geom's bounding sphere (centre in its frame, radius).
  The bound of a pair is the larger of two lower bounds on its distance: the bounding
  sphere's and the smallest of the covering spheres'. A geom of several covering spheres
  (a long cylinder) is tested with its bounding sphere first, so a far pair costs one test.
* ``box`` ``(B, 15)``: each static geom's oriented bounding box, centre (3), axes as rows
  (9, world), half sizes (3); for a plane: its point (3), the normal (3) in columns 3..5.
  ``is_plane`` ``(B,)`` bool.
* ``grp`` ``(G, 10)``: axial groups, axis origin (3), unit direction (3), axial range
  ``z0, z1`` and radial range ``r0, r1`` about the axis that contain every box of the group;
  ``grp_start`` ``(G + 1,)`` int into ``members`` (box indices); ``single`` (int): boxes in
  no group.

The bound of a sphere (centre p, radius s) and a group is the distance from p to the
solid of revolution ``{z0 <= z <= z1, r0 <= rho <= r1}`` minus s: a lower bound on its
distance to every box of the group (the distance to a solid of revolution is the 2-D
distance in the meridian half-plane through p).

:func:`nearest` and :func:`nearest_two` run the whole best-first search here and call
MuJoCo's own ``mj_geomDistance`` from compiled code (:func:`geom_distance`: the C function
at the address ``fn``, on the ``mjModel`` and ``mjData`` at the addresses ``model`` and
``data``, the ``_address`` of the Python objects), so a query costs one call from Python.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


class Geometry(NamedTuple):
    """A query's fixed arrays (layouts above), built once per model: ``moving`` ``(A,)`` and
    ``static`` ``(B,)`` int64 model geom ids, then the covering spheres, the static boxes
    and the axial groups."""

    moving: np.ndarray
    static: np.ndarray
    sph: np.ndarray
    sph_start: np.ndarray
    outer: np.ndarray
    box: np.ndarray
    is_plane: np.ndarray
    grp: np.ndarray
    grp_start: np.ndarray
    members: np.ndarray
    single: np.ndarray


class Scratch(NamedTuple):
    """A query's working arrays, built once: ``centres`` ``(S, 3)`` and ``ring`` ``(S,)``
    (per call), the memo ``memo_centre`` ``(A, 3)`` and ``memo_low`` ``(A, G +
    len(single))`` (kept from call to call, :func:`candidates`), and the candidates' outputs
    ``out_bound`` ``(A B,)`` and ``out_pair`` ``(A B, 2)`` int64."""

    centres: np.ndarray
    ring: np.ndarray
    memo_centre: np.ndarray
    memo_low: np.ndarray
    out_bound: np.ndarray
    out_pair: np.ndarray


@intrinsic
def geom_distance(typingctx, fn, model, data, geom1, geom2, distmax):
    """``mj_geomDistance(model, data, geom1, geom2, distmax, NULL)`` (m) through the C
    function at address ``fn``; ``model`` and ``data`` are the addresses of an ``mjModel``
    and an ``mjData``. The address is an argument, not a constant, so the kernels that call
    this stay cacheable."""
    sig = types.float64(types.intp, types.intp, types.intp, types.intp, types.intp,
                        types.float64)

    def codegen(context, builder, signature, args):
        ptr, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fnty = ir.FunctionType(ir.DoubleType(), [ptr, ptr, i32, i32, ir.DoubleType(), ptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr),
                                builder.trunc(args[3], i32), builder.trunc(args[4], i32),
                                args[5], ir.Constant(ptr, None)])

    return sig, codegen


@njit(cache=True)
def probe(fn, model, data, geom1, geom2, distmax):
    """:func:`geom_distance` from Python (to check the address once)."""
    return geom_distance(fn, model, data, geom1, geom2, distmax)


@njit(cache=True)
def _sphere_centres(xpos, xmat, moving, rows, sph, sph_start, out):
    """World centres ``out[s]`` of the spheres of the moving geoms ``rows``."""
    for r in range(rows.size):
        i = rows[r]
        g = moving[i]
        for s in range(sph_start[i], sph_start[i + 1]):
            lx, ly, lz = sph[s, 0], sph[s, 1], sph[s, 2]
            for k in range(3):
                out[s, k] = xpos[g, k] + xmat[g, 3 * k] * lx + xmat[g, 3 * k + 1] * ly \
                    + xmat[g, 3 * k + 2] * lz


@njit(cache=True)
def _sphere_box(p, s, radius, box, is_plane, j):
    """Lower bound (m) on the distance of sphere s (centre p[s]) and static geom j."""
    return _point_box(p[s, 0], p[s, 1], p[s, 2], radius, box, is_plane, j)


@njit(cache=True)
def _point_box(px, py, pz, radius, box, is_plane, j):
    """Lower bound (m) on the distance of the sphere about (px, py, pz) and static geom j."""
    if is_plane[j]:
        return (px - box[j, 0]) * box[j, 3] + (py - box[j, 1]) * box[j, 4] \
            + (pz - box[j, 2]) * box[j, 5] - radius
    dx, dy, dz = px - box[j, 0], py - box[j, 1], pz - box[j, 2]
    acc = 0.0
    for k in range(3):
        v = abs(dx * box[j, 3 + 3 * k] + dy * box[j, 4 + 3 * k] + dz * box[j, 5 + 3 * k]) \
            - box[j, 12 + k]
        if v > 0.0:
            acc += v * v
    return math.sqrt(acc) - radius


@njit(cache=True)
def _ring_bound(grp, gi, px, py, pz, radius):
    """Lower bound (m) on the distance of the sphere about (px, py, pz) and every box of
    group gi: its distance to the group's solid of revolution."""
    wx, wy, wz = px - grp[gi, 0], py - grp[gi, 1], pz - grp[gi, 2]
    ux, uy, uz = grp[gi, 3], grp[gi, 4], grp[gi, 5]
    z = wx * ux + wy * uy + wz * uz
    qx, qy, qz = wx - z * ux, wy - z * uy, wz - z * uz
    rho = math.sqrt(qx * qx + qy * qy + qz * qz)
    dz = max(grp[gi, 6] - z, z - grp[gi, 7], 0.0)
    dr = max(grp[gi, 8] - rho, rho - grp[gi, 9], 0.0)
    return math.sqrt(dz * dz + dr * dr) - radius


@njit(cache=True)
def _candidates(xpos, xmat, rows, geo, cutoff, scr):
    """Every (moving, static) pair of the moving geoms ``rows`` whose lower bound is below
    ``max(cutoff, 0)`` (a negative bound says nothing about the depth of a penetration, so
    such pairs are always candidates): their bounds ``out_bound[:n]`` (m, ascending) and
    pairs ``out_pair[:n]`` (index into moving, index into static). Returns n.

    ``geo``: the :class:`Geometry`; ``scr``: the :class:`Scratch`, whose ``centres`` and
    ``ring`` are per call and whose ``out_*`` hold A B entries. ``memo_centre`` ``(A, 3)``
    and ``memo_low`` ``(A, G + len(single))`` carry over from call to call (any state of
    the same model; NaN centres: none yet): moving geom i's
    bounding-sphere bound to each group and each single box, computed with the sphere at
    ``memo_centre[i]``. A bound is 1-Lipschitz in the sphere's centre, so once the centre
    has moved by ``e`` the memo less ``e`` is still a lower bound, and a group or box whose
    memo less ``e`` reaches the cutoff is skipped: the same pairs as computing every bound
    afresh, for one test per pair. The memo is renewed once the centre has moved 10 mm.
    """
    moving, sph_start, outer = geo.moving, geo.sph_start, geo.outer
    memo_centre, memo_low = scr.memo_centre, scr.memo_low
    _sphere_centres(xpos, xmat, moving, rows, geo.sph, sph_start, scr.centres)
    thr = max(cutoff, 0.0)
    n = 0
    for r in range(rows.size):
        i = rows[r]
        g = moving[i]
        lx, ly, lz, rad = outer[i, 0], outer[i, 1], outer[i, 2], outer[i, 3]
        ox = xpos[g, 0] + xmat[g, 0] * lx + xmat[g, 1] * ly + xmat[g, 2] * lz
        oy = xpos[g, 1] + xmat[g, 3] * lx + xmat[g, 4] * ly + xmat[g, 5] * lz
        oz = xpos[g, 2] + xmat[g, 6] * lx + xmat[g, 7] * ly + xmat[g, 8] * lz
        ex, ey, ez = ox - memo_centre[i, 0], oy - memo_centre[i, 1], oz - memo_centre[i, 2]
        moved = math.sqrt(ex * ex + ey * ey + ez * ez)
        if not moved <= 0.01:  # also NaN: no memo yet
            _renew_memo(geo, memo_low, i, ox, oy, oz, rad)
            memo_centre[i, 0], memo_centre[i, 1], memo_centre[i, 2] = ox, oy, oz
            moved = 0.0
        moved += 1e-12  # rounding
        n = _group_pairs(geo, scr, i, ox, oy, oz, rad, moved, thr, n)
        n = _single_pairs(geo, scr, i, ox, oy, oz, rad, moved, thr, n)
    if n > 1:
        out_bound, out_pair = scr.out_bound, scr.out_pair
        order = np.argsort(out_bound[:n], kind="mergesort")
        b_sorted = out_bound[:n][order]
        p_sorted = out_pair[:n][order]
        out_bound[:n] = b_sorted
        out_pair[:n] = p_sorted
    return n


@njit(cache=True, inline="always")
def _renew_memo(geo, memo_low, i, ox, oy, oz, rad):
    """Moving geom i's memo row: its bounding sphere's (centre (ox, oy, oz), radius rad)
    bound (m) to each group, then to each single box (:func:`_candidates`)."""
    n_grp = geo.grp.shape[0]
    for gi in range(n_grp):
        memo_low[i, gi] = _ring_bound(geo.grp, gi, ox, oy, oz, rad)
    for m in range(geo.single.size):
        memo_low[i, n_grp + m] = _point_box(ox, oy, oz, rad, geo.box, geo.is_plane,
                                            geo.single[m])


@njit(cache=True, inline="always")
def _push_pair(scr, n, best, i, j):
    """Append the candidate ``(i, j)`` with bound ``best`` (m) at ``n``: returns n + 1."""
    scr.out_bound[n] = best
    scr.out_pair[n, 0] = i
    scr.out_pair[n, 1] = j
    return n + 1


@njit(cache=True, inline="always")
def _spheres_low(centres, sph, s0, s1, box, is_plane, j, ring, thr):
    """The smallest bound (m) of the covering spheres ``s0:s1`` to static geom j (inf if
    none): with ``ring`` (S,), only the spheres whose group bound ``ring[s]`` is below
    ``thr``; ``ring=None`` (numba prunes the test at compile time): all of them."""
    low = np.inf
    for s in range(s0, s1):
        if ring is None or ring[s] < thr:
            b = _sphere_box(centres, s, sph[s, 3], box, is_plane, j)
            if b < low:
                low = b
    return low


@njit(cache=True, inline="always")
def _group_pairs(geo, scr, i, ox, oy, oz, rad, moved, thr, n):
    """:func:`_candidates`' pairs of moving geom i (bounding sphere about (ox, oy, oz),
    radius rad; its centre ``moved`` m from the memo's) with the boxes of the groups,
    appended at ``n``: returns the new count."""
    sph, box, is_plane, grp = geo.sph, geo.box, geo.is_plane, geo.grp
    centres, ring = scr.centres, scr.ring
    s0, s1 = geo.sph_start[i], geo.sph_start[i + 1]
    many = s1 - s0 > 1
    for gi in range(grp.shape[0]):
        if scr.memo_low[i, gi] - moved >= thr:
            continue  # the memo already puts the group beyond thr
        if many and _ring_bound(grp, gi, ox, oy, oz, rad) >= thr:
            continue  # the bounding sphere is beyond thr of every box of the group
        near = False
        for s in range(s0, s1):
            b = _ring_bound(grp, gi, centres[s, 0], centres[s, 1], centres[s, 2], sph[s, 3])
            ring[s] = b
            if b < thr:
                near = True
        if not near:
            continue
        for m in range(geo.grp_start[gi], geo.grp_start[gi + 1]):
            j = geo.members[m]
            best = _point_box(ox, oy, oz, rad, box, is_plane, j)
            if best >= thr:
                continue
            if many:  # spheres whose ring bound is beyond thr are beyond every box
                best = max(best, _spheres_low(centres, sph, s0, s1, box, is_plane, j, ring,
                                              thr))
            if best < thr:
                n = _push_pair(scr, n, best, i, j)
    return n


@njit(cache=True, inline="always")
def _single_pairs(geo, scr, i, ox, oy, oz, rad, moved, thr, n):
    """:func:`_group_pairs` for the single boxes (those in no group)."""
    sph, box, is_plane, single = geo.sph, geo.box, geo.is_plane, geo.single
    centres = scr.centres
    s0, s1 = geo.sph_start[i], geo.sph_start[i + 1]
    n_grp = geo.grp.shape[0]
    for m in range(single.size):
        if scr.memo_low[i, n_grp + m] - moved >= thr:
            continue
        j = single[m]
        best = _point_box(ox, oy, oz, rad, box, is_plane, j)
        if best >= thr:
            continue
        if s1 - s0 > 1:
            best = max(best, _spheres_low(centres, sph, s0, s1, box, is_plane, j, None, thr))
        if best < thr:
            n = _push_pair(scr, n, best, i, j)
    return n


@njit(cache=True)
def _nearest_rows(fn, model, data, xpos, xmat, rows, geo, distmax, scr, hint_i, hint_j):
    """The smallest ``mj_geomDistance`` (m) between the moving geoms ``rows`` and the static
    geoms below ``distmax``: the hint pair ``(hint_i, hint_j)`` (indices into moving and
    static; ``hint_i < 0``: none) first, then the :func:`_candidates` below the best so far,
    nearest bound first, until a bound reaches it (negative bounds: all of them). Returns
    ``(distance, i, j)``, the pair that gave it, or ``(distmax, -1, -1)``."""
    moving, static = geo.moving, geo.static
    best, bi, bj = distmax, -1, -1
    if hint_i >= 0:
        d = geom_distance(fn, model, data, moving[hint_i], static[hint_j], best)
        if d < best:
            best, bi, bj = d, hint_i, hint_j
    n = _candidates(xpos, xmat, rows, geo, best, scr)
    out_bound, out_pair = scr.out_bound, scr.out_pair
    for k in range(n):
        b = out_bound[k]
        if b >= best and b >= 0.0:
            break
        i, j = out_pair[k, 0], out_pair[k, 1]
        if i == hint_i and j == hint_j:
            continue  # measured above
        d = geom_distance(fn, model, data, moving[i], static[j], best)
        if d < best:
            best, bi, bj = d, i, j
    return best, bi, bj


@njit(cache=True)
def _nearest(fn, model, data, xpos, xmat, rows, geo, distmax, scr, hint):
    """:func:`_nearest_rows` with the hint pair ``hint`` ``(2,)`` int (``-1``: none), which
    becomes the pair found (unchanged if none is below ``distmax``): the distance (m)."""
    best, i, j = _nearest_rows(fn, model, data, xpos, xmat, rows, geo, distmax, scr, hint[0],
                               hint[1])
    if i >= 0:
        hint[0], hint[1] = i, j
    return best


@njit(cache=True)
def _nearest_two(fn, model, data, xpos, xmat, rows_a, rows_b, geo, distmax, scr, hints):
    """:func:`_nearest` of ``rows_a`` below ``distmax``, then of ``rows_b`` below what that
    found, with the hint pairs ``hints`` ``(2, 2)`` int (row 0 for ``rows_a``, row 1 for
    ``rows_b``; ``-1``: none), each replaced by the pair found: ``(d_a, d_b)`` (m; ``d_b``
    is ``min(d_a, distmax)`` if no pair of ``rows_b`` is nearer)."""
    d_a, i, j = _nearest_rows(fn, model, data, xpos, xmat, rows_a, geo, distmax, scr,
                              hints[0, 0], hints[0, 1])
    if i >= 0:
        hints[0, 0], hints[0, 1] = i, j
    d_b, i, j = _nearest_rows(fn, model, data, xpos, xmat, rows_b, geo, min(d_a, distmax),
                              scr, hints[1, 0], hints[1, 1])
    if i >= 0:
        hints[1, 0], hints[1, 1] = i, j
    return d_a, d_b


# The entry points from Python take the arrays of a Geometry and a Scratch one by one, in
# the order of their fields (DistanceQuery passes ``*geometry, *scratch``; a test checks the
# names agree), and build the named structures inside compiled code: a NamedTuple argument
# from Python costs numba's dispatcher a typeof per field per call (5.2 -> 7.6 us per step
# of an ObstacleCourse's clearance, measured), 11 plain arrays cost their fast path.


@njit(cache=True)
def candidates(xpos, xmat, rows, cutoff, moving, static, sph, sph_start, outer, box,
               is_plane, grp, grp_start, members, single, centres, ring, memo_centre,
               memo_low, out_bound, out_pair):
    """:func:`_candidates` of the :class:`Geometry` and :class:`Scratch` whose fields follow
    ``cutoff``: the number n of candidate pairs in ``out_bound[:n]``, ``out_pair[:n]``."""
    geo = Geometry(moving, static, sph, sph_start, outer, box, is_plane, grp, grp_start,
                   members, single)
    scr = Scratch(centres, ring, memo_centre, memo_low, out_bound, out_pair)
    return _candidates(xpos, xmat, rows, geo, cutoff, scr)


@njit(cache=True)
def nearest(fn, model, data, xpos, xmat, rows, distmax, hint, moving, static, sph,
            sph_start, outer, box, is_plane, grp, grp_start, members, single, centres, ring,
            memo_centre, memo_low, out_bound, out_pair):
    """:func:`_nearest` of the :class:`Geometry` and :class:`Scratch` whose fields follow
    ``hint``: the distance (m)."""
    geo = Geometry(moving, static, sph, sph_start, outer, box, is_plane, grp, grp_start,
                   members, single)
    scr = Scratch(centres, ring, memo_centre, memo_low, out_bound, out_pair)
    return _nearest(fn, model, data, xpos, xmat, rows, geo, distmax, scr, hint)


@njit(cache=True)
def nearest_two(fn, model, data, xpos, xmat, rows_a, rows_b, distmax, hints, moving, static,
                sph, sph_start, outer, box, is_plane, grp, grp_start, members, single,
                centres, ring, memo_centre, memo_low, out_bound, out_pair):
    """:func:`_nearest_two` of the :class:`Geometry` and :class:`Scratch` whose fields
    follow ``hints``: ``(d_a, d_b)`` (m)."""
    geo = Geometry(moving, static, sph, sph_start, outer, box, is_plane, grp, grp_start,
                   members, single)
    scr = Scratch(centres, ring, memo_centre, memo_low, out_bound, out_pair)
    return _nearest_two(fn, model, data, xpos, xmat, rows_a, rows_b, geo, distmax, scr,
                        hints)
