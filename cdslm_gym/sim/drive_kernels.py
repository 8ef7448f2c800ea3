"""Compiled (numba) kernels of the drive: the cables' geometric slack as the pair drive
leaves it, the universal-joint motor chain (:mod:`cdslm_gym.sim.drive`), the tensioned
pair's torque-balance chain (:mod:`cdslm_gym.sim.tensioned`) with the cable lengths'
Jacobian, and the simulator's finiteness check.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from cdslm_gym.core.cable_kernels import cable_lengths4, pair_drive

__all__ = [
    "geometric_slack",
    "universal_motor",
    "universal_motor_many",
    "universal_controls",
    "cable_jacobian4",
    "TensionedConsts",
    "LIMIT_NAMES",
    "tensioned_chain",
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
def universal_controls(theta, h, r, scale, motor, gain, rest, cables, feed_actuator, feed,
                       motors, ctrl):
    """The pair drive's controls of the universal-joint chain, in one call: the motor angles
    of :func:`universal_motor` into ``motors`` (2n,); each cable actuator ``cables[c]``'s
    rest length ``gain[c] motors[motor[c]] + rest`` (Eq. 1, Eq. 5: the row c of
    ``ModelIndex.motor_gain``, whose one nonzero entry is ``gain[c]`` at column
    ``motor[c]``) and the feed actuator's ``feed`` into ``ctrl``. A row of one nonzero
    entry makes ``motor_gain @ motors`` exactly ``gain[c] * motors[motor[c]]`` whatever
    the order of the sum, so these are the controls of the matrix form to the bit."""
    universal_motor(theta, h, r, scale, motors)
    ctrl[feed_actuator] = feed
    for c in range(cables.size):
        ctrl[cables[c]] = gain[c] * motors[motor[c]] + rest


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
def cable_jacobian4(t1, t2, h, r):
    """Derivatives of a section's four cable lengths (:func:`cable_lengths4`, the same
    closed form ``L^2 = b -+ u``) with respect to its angles ``t1``, ``t2`` (rad), m/rad:
    ``dL/dt = (db/dt -+ du/dt) / (2 L)``. Returns ``(L0, L1, L2, L3, dL0/dt1, dL0/dt2,
    dL1/dt1, dL1/dt2, dL2/dt1, dL2/dt2, dL3/dt1, dL3/dt2)``."""
    l0, l1, l2, l3 = cable_lengths4(t1, t2, h, r)
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    hh, hr, rr = 0.5 * h * h, h * r, 2.0 * r * r
    db_1, db_2 = -hh * s1 * c2, -hh * c1 * s2  # d base / d t1, d t2
    du1_1, du1_2 = hr * c1 * (1.0 + c2), -hr * s1 * s2  # d u1 / d t1, d t2
    du2_1, du2_2 = -hr * s2 * s1, hr * c2 * (1.0 + c1)
    return (l0, l1, l2, l3,
            (db_1 + rr * s1 - du1_1) / (2.0 * l0), (db_2 - du1_2) / (2.0 * l0),
            (db_1 - du2_1) / (2.0 * l1), (db_2 + rr * s2 - du2_2) / (2.0 * l1),
            (db_1 + rr * s1 + du1_1) / (2.0 * l2), (db_2 + du1_2) / (2.0 * l2),
            (db_1 + du2_1) / (2.0 * l3), (db_2 + rr * s2 + du2_2) / (2.0 * l3))


class TensionedConsts(NamedTuple):
    """Constants of the tensioned pair's chain (:func:`tensioned_chain`), built once.

    Attributes:
        h: disc spacing, m.
        r: cable radius, m.
        stiffness: ``(n,)`` series stiffness k_eff of each section's cables, N/m.
        preload: the springs' preload T0, N.
        rest_straight: ``(n,)`` rest length of the straight arm, ``h - T0 / k_eff``, m.
        travel: ``(n,)`` largest rack displacement, m (the actuators' ctrlrange).
        max_step: largest rack displacement change per command, m (inf: no limit).
        max_pull: largest ``|T_pulled - T_released|`` a motor can hold, N (inf: no limit).
        max_tension: the cables' tension limit, N.
    """

    h: float
    r: float
    stiffness: np.ndarray
    preload: float
    rest_straight: np.ndarray
    travel: np.ndarray
    max_step: float
    max_pull: float
    max_tension: float


#: What :func:`tensioned_chain` counts, in the order of its ``counts``.
LIMIT_NAMES = ("speed", "travel", "torque", "slack", "tension")


@njit(cache=True)
def tensioned_chain(theta, tau, c, d_prev, rate_limit, saturate, rest, d, counts):
    """The tensioned pair's command chain (torque balance) for joint angles ``theta`` (2n,)
    rad and static joint loads ``tau`` (2n,) N m (the bias force, ``qfrc_bias`` less
    buoyancy; zeros for none), constants ``c`` (:class:`TensionedConsts`).

    Per section, motor i = 2k-1 (2k) moves its rack by ``d_i``: cable 0 (1) shortens, cable
    2 (3) lengthens (sigma = +1, -1), so ``T_c = T0 + k (L_c - h) + k sigma_c d_m(c)``; the
    two ``d`` solve the 2x2 balance ``sum_c T_c dL_c/dtheta_j = -tau_j`` (j = both angles),
    ``M d = -b - tau``, ``M_jm = k sum_c sigma_c [m(c) = m] dL_c/dtheta_j``,
    ``b_j = sum_c (T0 + k (L_c - h)) dL_c/dtheta_j`` (:func:`cable_jacobian4`).

    With ``rate_limit`` a rack moves at most ``c.max_step`` from ``d_prev`` (counted as
    "speed"); with ``saturate`` a rack beyond ``c.travel`` stops there ("travel"; else the
    caller's range guard refuses the command). Counted too: a motor pulling more than
    ``c.max_pull`` ("torque"), a balanced tension below 0 ("slack": the pair cannot hold
    this load with pull-only cables) or above ``c.max_tension`` ("tension"). ``counts``
    (5,) int64 (:data:`LIMIT_NAMES`) gets +1 per kind met by this command.

    Writes the ``(4n,)`` rest lengths (cables (k, c) in order) into ``rest`` and the
    ``(2n,)`` rack displacements (m) into ``d``.
    """
    n = theta.size // 2
    h, t0 = c.h, c.preload
    hit = np.zeros(5, dtype=np.bool_)
    for s in range(n):
        k = c.stiffness[s]
        (l0, l1, l2, l3, j00, j01, j10, j11, j20, j21, j30, j31) = cable_jacobian4(
            theta[2 * s], theta[2 * s + 1], h, c.r)
        f0, f1 = t0 + k * (l0 - h), t0 + k * (l1 - h)
        f2, f3 = t0 + k * (l2 - h), t0 + k * (l3 - h)
        b0 = tau[2 * s] + f0 * j00 + f1 * j10 + f2 * j20 + f3 * j30
        b1 = tau[2 * s + 1] + f0 * j01 + f1 * j11 + f2 * j21 + f3 * j31
        m00, m01 = k * (j00 - j20), k * (j10 - j30)
        m10, m11 = k * (j01 - j21), k * (j11 - j31)
        det = m00 * m11 - m01 * m10
        da = (-b0 * m11 + b1 * m01) / det
        db = (-b1 * m00 + b0 * m10) / det
        if rate_limit:
            step = c.max_step
            pa, pb = d_prev[2 * s], d_prev[2 * s + 1]
            if abs(da - pa) > step or abs(db - pb) > step:
                hit[0] = True
                da = min(max(da, pa - step), pa + step)
                db = min(max(db, pb - step), pb + step)
        lim = c.travel[s]
        if saturate and (abs(da) > lim or abs(db) > lim):
            hit[1] = True
            da = min(max(da, -lim), lim)
            db = min(max(db, -lim), lim)
        t_0, t_2 = f0 + k * da, f2 - k * da
        t_1, t_3 = f1 + k * db, f3 - k * db
        if abs(t_0 - t_2) > c.max_pull or abs(t_1 - t_3) > c.max_pull:
            hit[2] = True
        if min(min(t_0, t_1), min(t_2, t_3)) < 0.0:
            hit[3] = True
        if max(max(t_0, t_1), max(t_2, t_3)) > c.max_tension:
            hit[4] = True
        r0 = c.rest_straight[s]
        rest[4 * s], rest[4 * s + 2] = r0 - da, r0 + da
        rest[4 * s + 1], rest[4 * s + 3] = r0 - db, r0 + db
        d[2 * s], d[2 * s + 1] = da, db
    for i in range(5):
        if hit[i]:
            counts[i] += 1
