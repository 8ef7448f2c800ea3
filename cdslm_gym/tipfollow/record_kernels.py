"""Compiled (numba) kernels of tip-following's record and replay
(:class:`cdslm_gym.tipfollow.FeedRecord`) and of the reference configuration at a feed
(:class:`cdslm_gym.tipfollow.ReferenceTable`) with the body's deviation from it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "record_write",
    "record_replay",
    "record_write_many",
    "record_replay_many",
    "reference_deviation",
    "reference_deviation_many",
]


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
def reference_deviation_many(ref_kp, ref_dkp, ref_err, spacing, last_feed, feed, kp, out_ref,
                             out_err, out_max, out_mean):
    """:func:`reference_deviation` for rows: ``feed`` (N,), ``kp`` (N, n+1, 3), into
    ``out_ref`` (N, n+1, 3) and ``out_err``, ``out_max``, ``out_mean`` (N,)."""
    for i in range(feed.size):
        out_err[i], out_max[i], out_mean[i] = reference_deviation(
            ref_kp, ref_dkp, ref_err, spacing, last_feed, feed[i], kp[i], out_ref[i])
