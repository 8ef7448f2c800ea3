"""Independent numpy oracles of the compiled kernels of cdslm_gym.sim and cdslm_gym.courses
(production calls the kernels; these vectorised twins, written from the same formulas
independently, are what the tests compare them against)."""

from __future__ import annotations

import numpy as np

__all__ = ["segment_distance", "line_window"]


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
