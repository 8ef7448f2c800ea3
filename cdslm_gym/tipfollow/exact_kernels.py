"""Compiled (numba) kernels of the ``"exact"`` tip-following solver: the sphere-path
intersection's bracket (sphere tracing along the path's dense polyline and the closed-form
sphere-segment root) and its secant polish on the path itself. The one implementation
behind both :meth:`TipFollower.solve` (one feed) and :meth:`TipFollower.solve_many` (a block
of feeds, one row each); the path's own point evaluation stays in the caller.

A solver state is the 7 floats ``(t, t_prev, g_prev, ta, tb, ga, gb)``: the current curve
parameter, the previous iterate and its ``g``, and the bracket ``[ta, tb]`` with its end
values, ``g(t) = |P(t) - c|^2 - L^2`` for the sphere of radius L about c.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["sphere_bracket", "sphere_bracket_many", "secant_step", "secant_step_many",
           "segment_arc"]

N_STATE = 7  # t, t_prev, g_prev, ta, tb, ga, gb


@njit(cache=True, error_model="numpy")
def sphere_bracket(verts, arcs, params, cx, cy, cz, L, arc_lo):
    """The first forward crossing of the sphere ``|P - c| = L`` beyond arc ``arc_lo`` (m) on
    the dense polyline ``verts`` (N, 3) m with vertex ``arcs`` (N,) m and curve ``params``
    (N,): returns ``(j, t, t_prev, g_prev, ta, tb, ga, gb)``, the crossing segment
    ``[V_(j-1), V_j]`` and the solver state started at its closed-form root; ``j = -1`` when
    the polyline ends inside the sphere (the path is too short).

    Sphere tracing: from a vertex at distance d < L every point within arc L - d further on
    is still inside (triangle inequality), so jump to the last vertex there; where that is
    no further, step one vertex. ``arc_lo`` comes from a record's arc, interpolated within a
    segment: the walk starts a margin earlier (any vertex before the true arc_lo lies
    strictly inside the sphere)."""
    L2 = L * L
    n_v = arcs.shape[0]
    i = max(np.searchsorted(arcs, arc_lo - 1e-6, side="left") - 1, 0)
    while True:
        dx, dy, dz = verts[i, 0] - cx, verts[i, 1] - cy, verts[i, 2] - cz
        gap = L - math.sqrt(dx * dx + dy * dy + dz * dz)
        if gap <= 0.0:
            break
        k = np.searchsorted(arcs, arcs[i] + gap, side="right") - 1
        i = k if k > i else i + 1
        if i >= n_v:
            return -1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    j = max(i, 1)
    # closed-form sphere-segment root on [V_(j-1), V_j] (inside -> outside)
    ax, ay, az = verts[j - 1, 0], verts[j - 1, 1], verts[j - 1, 2]
    bx, by, bz = verts[j, 0], verts[j, 1], verts[j, 2]
    ex, ey, ez = bx - ax, by - ay, bz - az
    wx, wy, wz = ax - cx, ay - cy, az - cz
    qa = ex * ex + ey * ey + ez * ez
    qb = ex * wx + ey * wy + ez * wz
    ga = wx * wx + wy * wy + wz * wz - L2
    bx, by, bz = bx - cx, by - cy, bz - cz
    gb = bx * bx + by * by + bz * bz - L2
    u = min(max((-qb + math.sqrt(max(qb * qb - qa * ga, 0.0))) / qa, 0.0), 1.0)
    ta, tb = params[j - 1], params[j]
    t = ta + u * (tb - ta)
    if u < 0.5:
        return j, t, ta, ga, ta, tb, ga, gb
    return j, t, tb, gb, ta, tb, ga, gb


@njit(cache=True, error_model="numpy")
def secant_step(px, py, pz, cx, cy, cz, L, tol, t, t_prev, g_prev, ta, tb, ga, gb):
    """One step of the secant iteration on ``g(t) = |P(t) - c|^2 - L^2`` given the point
    ``P(t) = (px, py, pz)`` (m) of the state ``(t, t_prev, g_prev, ta, tb, ga, gb)``: returns
    ``(done, *state)``, ``done`` when the chord ``|P(t) - c|`` is within ``tol`` (m) of L (the
    state then unchanged), else the state at the next t. The bracket keeps inside (g < 0)
    at ta and outside at tb; regula falsi where a secant step leaves it, bisection where
    that does too. From the closed-form start (position error about h^2 kappa / 8 for
    vertex spacing h) one or two evaluations of P reach tol."""
    L2 = L * L
    dx, dy, dz = px - cx, py - cy, pz - cz
    gr = dx * dx + dy * dy + dz * dz - L2
    if abs(math.sqrt(gr + L2) - L) <= tol:
        return True, t, t_prev, g_prev, ta, tb, ga, gb
    if gr < 0.0:
        ta, ga = t, gr
    else:
        tb, gb = t, gr
    t_new = t - gr * (t - t_prev) / (gr - g_prev) if gr != g_prev else math.nan
    if not ta < t_new < tb:
        t_new = ta - ga * (tb - ta) / (gb - ga)
        if not ta < t_new < tb:
            t_new = 0.5 * (ta + tb)
    return False, t_new, t, gr, ta, tb, ga, gb


@njit(cache=True)
def sphere_bracket_many(verts, arcs, params, centre, L, arc_lo, seg, state):
    """:func:`sphere_bracket` for rows: ``centre`` (K, 3) m, ``arc_lo`` (K,) m, into the
    segments ``seg`` (K,) int and the states ``state`` (K, 7)."""
    for r in range(arc_lo.shape[0]):
        j, t, t_prev, g_prev, ta, tb, ga, gb = sphere_bracket(
            verts, arcs, params, centre[r, 0], centre[r, 1], centre[r, 2], L, arc_lo[r])
        seg[r] = j
        state[r, 0], state[r, 1], state[r, 2], state[r, 3] = t, t_prev, g_prev, ta
        state[r, 4], state[r, 5], state[r, 6] = tb, ga, gb


@njit(cache=True)
def secant_step_many(points, centre, L, tol, rows, state, done):
    """:func:`secant_step` for the rows ``rows`` (M,) of ``state`` (K, 7) (updated in place)
    with their points ``points`` (M, 3) m and sphere centres ``centre`` (K, 3) m; ``done``
    (M,) bool is set where a row has converged."""
    for m in range(rows.shape[0]):
        r = rows[m]
        s = state[r]
        ok, t, t_prev, g_prev, ta, tb, ga, gb = secant_step(
            points[m, 0], points[m, 1], points[m, 2], centre[r, 0], centre[r, 1],
            centre[r, 2], L, tol, s[0], s[1], s[2], s[3], s[4], s[5], s[6])
        done[m] = ok
        s[0], s[1], s[2], s[3], s[4], s[5], s[6] = t, t_prev, g_prev, ta, tb, ga, gb


@njit(cache=True)
def segment_arc(arcs, params, j, t):
    """Arc length (m) at curve parameter ``t`` in segment ``[V_(j-1), V_j]``, linear in the
    parameter between the vertex ``arcs`` (m) at ``params``."""
    w = (t - params[j - 1]) / (params[j] - params[j - 1])
    return arcs[j - 1] + w * (arcs[j] - arcs[j - 1])
