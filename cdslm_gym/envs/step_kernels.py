"""Compiled (numba) kernels of the env step (:class:`cdslm_gym.envs.CDSLMEnv`): the
observation vector, and the single env's step in two calls, :func:`command` (the action
applied: feed, commanded joints, record write and replay) before the physics and
:func:`measure` (foot point, reference deviation, cable slack, progress and the
observation) after it. Compiled on first use and cached (numba's ``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cdslm_gym.core.path_kernels import foot_near
from cdslm_gym.sim.drive_kernels import geometric_slack
from cdslm_gym.tipfollow.record_kernels import record_replay, record_write, reference_deviation

__all__ = ['observation', 'command', 'MEASURE_CONSTS', 'MEASURE_OUT', 'measure', 'observation_many']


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
def observation_many(table, inv_ds, stride, last, s, v, foot_arc, spacing, n_look, tip, rot,
                     ref_tip, head, tail, out):
    """:func:`observation` for rows: ``foot_arc`` (N,), ``tip``, ``ref_tip`` (N, 3), ``rot``
    (N, 3, 3), ``head``, ``tail`` (N, 6), into ``out`` (N, dim)."""
    for i in range(foot_arc.size):
        observation(table, inv_ds, stride, last, s, v, foot_arc[i], spacing, n_look, tip[i],
                    rot[i], ref_tip[i], head[i], tail[i], out[i])
