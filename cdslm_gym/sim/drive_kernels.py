"""Compiled (numba) kernels of the drive: the cables' geometric slack as the pair drive
leaves it, the universal-joint motor chain (:mod:`cdslm_gym.sim.drive`), and the
simulator's finiteness check.
"""

from __future__ import annotations

import math

from numba import njit

from cdslm_gym.core.cable_kernels import cable_lengths4, pair_drive

__all__ = [
    "geometric_slack",
    "universal_motor",
    "universal_motor_many",
    "geometric_slack_many",
    "step_ok",
    "finite_state",
]


@njit(cache=True)
def geometric_slack(t1, t2, h, r, ideal, universal, cab_a, cab_b, cab_c, out):
    """Slack (m) of one section's four cables (angles ``t1``, ``t2`` rad) as the drive
    leaves it, into ``out`` (4,): rest length minus hole-to-hole length (the closed form
    of :func:`cdslm_gym.core.kinematics.section_cable_lengths`), >= 0. ``ideal``: every cable
    exact (no slack); else the pair drive, which shortens the pulling cable of each pair
    by d and lets the other out by as much, d exact for the universal joint's pulling
    cable (``universal``) or Eq. 2-4 for each angle alone
    (:func:`cdslm_gym.core.cable_kernels.pair_drive`)."""
    if ideal:
        for c in range(4):
            out[c] = 0.0
        return
    l0, l1, l2, l3 = cable_lengths4(t1, t2, h, r)
    if universal:
        d1 = h - (l0 if t1 >= 0.0 else l2)
        d2 = h - (l1 if t2 >= 0.0 else l3)
        d1 = 0.0 if t1 == 0.0 else (d1 if t1 > 0.0 else -d1)
        d2 = 0.0 if t2 == 0.0 else (d2 if t2 > 0.0 else -d2)
    else:  # Eq. 2-4 per angle: core's pair drive (kinematics.pair_drive)
        d1 = pair_drive(t1, h, cab_a, cab_b, cab_c)
        d2 = pair_drive(t2, h, cab_a, cab_b, cab_c)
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
