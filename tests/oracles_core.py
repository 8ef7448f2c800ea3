"""Independent numpy implementations of core formulas whose production home is elsewhere:
test oracles only (issue #12, "each formula once")."""

from __future__ import annotations

import numpy as np

from cdslm_gym.core import kinematics as K


def section_angles_np(direction, previous_rotation=None) -> np.ndarray:
    """Eq. 10-11 batched in numpy (the production one is the scalar
    :func:`cdslm_gym.core.kinematics.section_inverse`): ``(..., 3)`` -> ``(..., 2)`` rad."""
    u = np.asarray(direction, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    if previous_rotation is not None:
        u = np.einsum("...ji,...j->...i", np.asarray(previous_rotation, dtype=np.float64), u)
    return np.stack([np.arctan2(u[..., 1], u[..., 0]),
                     np.arcsin(np.clip(u[..., 2], -1.0, 1.0))], axis=-1)


def inverse_kinematics_np(points, robot) -> np.ndarray:
    """Eq. 10-11 section by section, batched in numpy, with the rotation chain of
    :func:`cdslm_gym.core.kinematics.section_rotation`: ``(..., n+1, 3)`` -> ``(..., 2n)``."""
    links = np.diff(np.asarray(points, dtype=np.float64), axis=-2)
    batch = links.shape[:-2]
    r = np.broadcast_to(np.eye(3), batch + (3, 3))
    out = np.empty(batch + (robot.n_joints,))
    for k in range(robot.n_sections):
        ang = section_angles_np(links[..., k, :], r)
        out[..., 2 * k: 2 * k + 2] = ang
        r = r @ K.section_rotation(ang[..., 0], ang[..., 1])
    return out


def reference_at_np(ref, feed):
    """:meth:`ReferenceTable.at` in numpy (the production one calls the environments'
    interpolation kernel): key points ``(n+1, 3)`` m and tip arc (m), linear in feed."""
    x = min(max(feed, 0.0), float(ref.feeds[-1])) / ref.spacing
    k = min(int(x), len(ref.feeds) - 2)
    w = x - k
    kp = ref.key_points[k] + w * (ref.key_points[k + 1] - ref.key_points[k])
    return kp, float(ref.tip_arcs[k] + w * (ref.tip_arcs[k + 1] - ref.tip_arcs[k]))


def reference_joint_angles_np(ref, feed):
    """The reference joint angles ``(2n,)`` rad at ``feed`` (m, clamped to the table), linear
    in feed between the table's grid feeds: the old ``ReferenceTable.joint_angles_at``,
    which no production code called (the production replay is
    :meth:`TipFollower.joint_angles`)."""
    x = min(max(feed, 0.0), float(ref.feeds[-1])) / ref.spacing
    k = min(int(x), len(ref.feeds) - 2)
    w = x - k
    return ref.joint_angles[k] + w * (ref.joint_angles[k + 1] - ref.joint_angles[k])
