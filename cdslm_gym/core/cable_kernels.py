"""Compiled (numba) kernels of the cables: a section's four cable lengths in closed form
(Eq. 2-4 for the universal joint), the one implementation of the formula of
:func:`cdslm_gym.core.kinematics.section_cable_lengths`, and the antagonistic pair drive's
rack displacement (Eq. 2-4), the one implementation behind
:func:`cdslm_gym.core.kinematics.pair_drive` and the drive's slack
(:func:`cdslm_gym.sim.drive_kernels.geometric_slack`).
"""

from __future__ import annotations

import math

from numba import njit, vectorize

__all__ = ['cable_lengths4', 'pair_drive', 'pair_drive_ufunc']


@njit(cache=True)
def cable_lengths4(t1, t2, h, r):
    """The four cable lengths (m) of a section with angles ``t1``, ``t2`` (rad), disc
    spacing ``h`` and cable radius ``r``, in closed form: with holes ``a = (-h/2, y, z)``,
    ``b = (h/2, y, z)`` (y, z = +-r) and Q the section's rotation,
    ``L^2 = |Q b - a|^2 = h^2/2 + 2 r^2 - 2 a.Q b``, i.e.

        L_0,2^2 = h^2/2 (1 + c1 c2) + 2 r^2 (1 - c1) -+ h r s1 (1 + c2),
        L_1,3^2 = h^2/2 (1 + c1 c2) + 2 r^2 (1 - c2) -+ h r s2 (1 + c1)

    (c_i, s_i the cosine and sine of t1, t2); for one rotation alone the in-plane pair is
    Eq. 2-4. Returns ``(L0, L1, L2, L3)``."""
    # Kept beside kinematics.cable_lengths (hole positions, numpy), not merged with it: the
    # two agree to ~2e-16 m but not bitwise, that one sets MuJoCo's tendon rest lengths and
    # this one the drive's per-step slack, so either switch would move the rollouts; they
    # are compared to 1e-15 m in tests/test_kinematics.py.
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    base = 0.5 * h * h * (1.0 + c1 * c2) + 2.0 * r * r
    u1, u2 = h * r * s1 * (1.0 + c2), h * r * s2 * (1.0 + c1)
    b1, b2 = base - 2.0 * r * r * c1, base - 2.0 * r * r * c2
    return math.sqrt(b1 - u1), math.sqrt(b2 - u2), math.sqrt(b1 + u1), math.sqrt(b2 + u2)


@njit(cache=True)
def pair_drive(theta, h, cab_a, cab_b, cab_c):
    """Rack displacement (m) of the pair drive that sets a joint to ``theta`` (rad), the
    pulling cable exact by Eq. 2-4: ``sign(theta) (h - sqrt(A + B cos|theta| - C sin|theta|))``
    with ``(A, B, C)`` = ``cab_a, cab_b, cab_c`` of
    :func:`cdslm_gym.core.kinematics.cable_coefficients` (m^2) and disc spacing ``h`` (m);
    0 at theta = 0. Odd and strictly increasing in theta for |theta| < pi/2."""
    d = h - math.sqrt(cab_a + cab_b * math.cos(abs(theta)) - cab_c * math.sin(abs(theta)))
    return 0.0 if theta == 0.0 else (d if theta > 0.0 else -d)


@vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def pair_drive_ufunc(theta, h, cab_a, cab_b, cab_c):
    """:func:`pair_drive` as a numpy ufunc: ``theta`` any shape (rad), the rest broadcast."""
    return pair_drive(theta, h, cab_a, cab_b, cab_c)
