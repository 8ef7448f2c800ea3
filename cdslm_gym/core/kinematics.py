"""The paper's multilevel mapping (Fig. 4), pure numpy and batched.

* joint -> end: D-H forward kinematics (Eq. 6, Table 1) and the one-section
  inverse (Eq. 10-11);
* cable <-> joint: Eq. 2-4 both ways, the antagonistic pair's departure from
  Eq. 5, and the exact hole-to-hole cable lengths of a universal joint;
* motor <-> cable: Eq. 1 both ways, and the chain joint -> cable -> motor.

Frames (DESIGN.md): world axes = D-H base axes, feed along +x. The D-H base
(frame 0, at key point K1) sits at ``(feed - n L, 0, 0)``, so with all angles
zero and ``feed = 0`` the arm lies along -x with its tip at the origin.
Joint vectors are ``(..., 2n)`` ordered theta_1..theta_2n as in Table 1.

Section k (1-based) is the universal joint theta_(2k-1), theta_(2k) at K_k and
the link K_k -> K_(k+1). With ``Q_k = Rz(theta_(2k-1)) Rx(90) Rz(theta_(2k)) Rx(-90)``
the link direction in the previous link's frame is
``Q_k e_x = (cos t1 cos t2, sin t1 cos t2, sin t2)``.
"""

from __future__ import annotations

import math

import numpy as np

from cdslm_gym.core import cable_kernels
from cdslm_gym.core.robot import RobotConfig, as_robot
from cdslm_gym.core.validation import as_float_array, check_int, check_real

__all__ = [
    "dh_transforms",
    "dh_frames",
    "link_frames",
    "key_points",
    "tip_jacobian",
    "section_rotation",
    "section_rotation_rows",
    "section_angles",
    "section_inverse",
    "section_frame",
    "inverse_kinematics",
    "aim_sections",
    "cable_length_change",
    "cable_length_change_inverse",
    "pair_slack",
    "pair_drive",
    "pair_drive_inverse",
    "cable_hole_positions",
    "cable_lengths",
    "motor_to_cable",
    "cable_to_motor",
    "joint_to_motor",
    "motor_to_joint",
    "CABLE_ANGLES",
    "cable_coefficients",
    "section_cable_lengths",
]

#: Angular positions of the four cables of a section about the link axis, in
#: the link frame's y-z plane (rad): cables 0..3 lie on +y, +z, -y, -z.
#: Cables 0 and 2 are the pair of theta_(2k-1) (bending about z), cables 1
#: and 3 the pair of theta_(2k) (bending towards +z).
CABLE_ANGLES = np.array([0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi])


_robot = as_robot


def _joints(theta, robot: RobotConfig) -> np.ndarray:
    return as_float_array("joint_angles", theta, last_dim=robot.n_joints, min_ndim=1)


# --------------------------------------------------------------------------------------------
# Joint -> end (Eq. 6, Table 1)
# --------------------------------------------------------------------------------------------


def dh_transforms(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """The homogeneous transforms ``A_i = (i-1)T_i`` of Eq. 6.

    Args:
        theta: joint angles, shape ``(..., 2n)`` rad.
        robot: the arm; default ``RobotConfig()``.

    Returns:
        ``(..., 2n, 4, 4)``:
        ``A_i = rot(z, theta_i) tran(0, 0, d_i) tran(a_i, 0, 0) rot(x, alpha_i)``
        with ``alpha, a, d`` from Table 1.
    """
    robot = _robot(robot)
    th = _joints(theta, robot)
    table = np.asarray(robot.dh_table())
    alpha, a, d = table[:, 0], table[:, 1], table[:, 2]
    ct, st = np.cos(th), np.sin(th)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(th.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def _base_transform(feed, robot: RobotConfig, batch_shape) -> np.ndarray:
    feed = as_float_array("feed", feed)
    base = np.broadcast_to(np.eye(4), tuple(np.broadcast_shapes(batch_shape, feed.shape)) + (4, 4))
    base = base.copy()
    base[..., 0, 3] = feed - robot.total_length
    return base


def dh_frames(theta, robot: RobotConfig | None = None, *, feed=0.0) -> np.ndarray:
    """All D-H frames in the world: frame 0 (the base, at K1) to frame 2n (the tip).

    Args:
        theta: ``(..., 2n)`` rad.
        robot: the arm.
        feed: feed-in position (m), scalar or broadcastable to the batch shape.

    Returns:
        ``(..., 2n+1, 4, 4)`` world poses of frames 0..2n.
    """
    robot = _robot(robot)
    A = dh_transforms(theta, robot)
    base = _base_transform(feed, robot, A.shape[:-3])
    A = np.broadcast_to(A, base.shape[:-2] + A.shape[-3:])
    frames = np.empty(A.shape[:-3] + (robot.n_joints + 1, 4, 4))
    frames[..., 0, :, :] = base
    for i in range(robot.n_joints):
        frames[..., i + 1, :, :] = frames[..., i, :, :] @ A[..., i, :, :]
    return frames


def link_frames(theta, robot: RobotConfig | None = None, *, feed=0.0) -> np.ndarray:
    """Frames at the key points: the base at K1 and, for each section k, the frame
    after it at K(k+1) (its x axis along link k).

    Returns:
        ``(..., n+1, 4, 4)``.
    """
    return dh_frames(theta, robot, feed=feed)[..., ::2, :, :]


def key_points(theta, robot: RobotConfig | None = None, *, feed=0.0) -> np.ndarray:
    """Key points K1..K(n+1) (joint centres and tip, Sect. 2.5) in the world.

    Args:
        theta: ``(..., 2n)`` rad.
        robot: the arm.
        feed: feed-in position (m).

    Returns:
        ``(..., n+1, 3)`` m.
    """
    return link_frames(theta, robot, feed=feed)[..., :3, 3]


def tip_jacobian(theta, robot: RobotConfig | None = None, *, feed=0.0) -> np.ndarray:
    """The tip's position Jacobian over the joint angles (Eq. 6): joint i turns about the
    z axis of D-H frame i-1, so its column is ``z_(i-1) x (p_tip - o_(i-1))`` (m/rad).

    Args:
        theta: ``(2n,)`` rad.
        robot: the arm.
        feed: feed-in position (m).

    Returns:
        ``(3, 2n)``: ``d p_tip / d theta`` in the world frame.
    """
    frames = dh_frames(theta, robot, feed=feed)
    z, origin = frames[:-1, :3, 2], frames[:-1, :3, 3]
    return np.cross(z, frames[-1, :3, 3] - origin).T


def section_rotation(theta_odd, theta_even) -> np.ndarray:
    """Rotation of one section relative to the previous link frame,
    ``Q = Rz(theta_odd) Rx(90) Rz(theta_even) Rx(-90)`` (Eq. 6, Table 1).

    Its first column is the link direction (Eq. 10). Shapes broadcast; returns ``(..., 3, 3)``.
    """
    t1 = np.asarray(theta_odd, dtype=np.float64)
    t2 = np.asarray(theta_even, dtype=np.float64)
    rows = section_rotation_rows(np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2))
    shape = np.broadcast_shapes(t1.shape, t2.shape)
    q = np.empty(shape + (3, 3))
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            q[..., i, j] = v
    return q


def section_rotation_rows(c1, s1, c2, s2):
    """The rows of :func:`section_rotation`'s ``Q`` (Eq. 6, Table 1) from the cosines and
    sines of theta_odd and theta_even (floats or broadcasting arrays): the one place its
    entries are written, for the numpy, float and batched-solver forms."""
    return (c1 * c2, -s1, -c1 * s2), (s1 * c2, c1, -s1 * s2), (s2, 0.0, c2)


def section_inverse(dx: float, dy: float, dz: float, r_prev) -> tuple[float, float, float]:
    """Eq. 10-11 for one section, in floats: the one implementation of the one-section
    inverse, which :func:`section_angles`, :func:`inverse_kinematics` and the tip-following
    solvers all call.

    With ``d = (dx, dy, dz)`` the link's vector in the world (m, non-zero) and ``R_prev``
    the previous link frame's world rotation, ``u = R_prev^T d / |d| = [a, b, c]`` and

        theta_(2k-1) = atan2(b, a),   theta_(2k) = arcsin(c)

    (see :func:`section_angles` for the paper's signs).

    Args:
        dx, dy, dz: the link vector, m.
        r_prev: ``R_prev`` as three rows of three floats (``ndarray.tolist()``).

    Returns:
        ``(theta_odd, theta_even, |d|)``: rad, rad, m.

    The arctangent and arcsine are numpy's (on floats), not :mod:`math`'s: the batched
    solver (:meth:`TipFollower.solve_many <cdslm_gym.tipfollow.follower.TipFollower.
    solve_many>`) applies the same operations to arrays, and on a CPU with AVX-512 numpy's
    SIMD ``arctan2`` and ``arcsin`` differ from libm's in the last bit for about 1 input in
    12 (numpy 2.4, AMD Zen 5); numpy gives a float the same result as an array element on
    every CPU, so the two solvers stay equal to the bit.
    """
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r_prev
    ux = (r00 * dx + r10 * dy + r20 * dz) / dist
    uy = (r01 * dx + r11 * dy + r21 * dz) / dist
    uz = (r02 * dx + r12 * dy + r22 * dz) / dist
    return float(np.arctan2(uy, ux)), float(np.arcsin(min(max(uz, -1.0), 1.0))), dist


def section_frame(r_prev, theta_odd: float, theta_even: float) -> list[list[float]]:
    """The world rotation ``R_prev Q`` of a section's link frame, in floats, with ``Q`` of
    :func:`section_rotation` (Eq. 6, Table 1): three rows of three floats; its first column
    is the link's direction. ``r_prev`` as in :func:`section_inverse` (whose note on numpy's
    functions holds for the cosines and sines here)."""
    c1, s1 = float(np.cos(theta_odd)), float(np.sin(theta_odd))
    c2, s2 = float(np.cos(theta_even)), float(np.sin(theta_even))
    q0, q1, q2 = section_rotation_rows(c1, s1, c2, s2)
    return [[r[0] * q0[j] + r[1] * q1[j] + r[2] * q2[j] for j in range(3)] for r in r_prev]


def section_angles(direction, previous_rotation=None) -> np.ndarray:
    """Inverse resolution of one section (Eq. 10-11).

    Given the direction of a link in the world and the world rotation of the
    previous link's frame, return the section's two joint angles.

    With ``[a, b, c] = R_prev^T u`` (u the unit link direction), Eq. 10 of this
    library's Table 1 convention gives ``u_local = (c1 c2, s1 c2, s2)``, hence

        theta_(2k-1) = atan2(b, a),   theta_(2k) = arcsin(c).

    The paper prints ``arctan(b / a)`` and ``arcsin(-c)``: ``atan2`` keeps the
    quadrant, and the sign of the second angle differs because the paper's
    Eq. 10 is written for the frame in which ``x_(2k-1) = [0 0 1]'``; with
    Table 1's ``alpha_(2k-1) = +90 deg`` a positive theta_(2k) bends the link
    towards +z of the previous link frame, as ``section_rotation`` shows.

    Args:
        direction: ``(..., 3)`` link direction (need not be unit length, must be non-zero).
        previous_rotation: ``(..., 3, 3)``; default identity (the base frame).

    Returns:
        ``(..., 2)`` rad, ``[theta_(2k-1), theta_(2k)]``.
    """
    u = as_float_array("direction", direction, last_dim=3)
    norm = np.linalg.norm(u, axis=-1)
    if np.any(norm == 0.0):
        raise ValueError("direction must be non-zero")
    batch = u.shape[:-1]
    if previous_rotation is None:
        rp = np.broadcast_to(np.eye(3), batch + (3, 3))
    else:
        rp = as_float_array("previous_rotation", previous_rotation, last_dim=3, min_ndim=2)
        batch = np.broadcast_shapes(batch, rp.shape[:-2])
        rp = np.broadcast_to(rp, batch + (3, 3))
    u = np.broadcast_to(u, batch + (3,))
    out = np.empty(batch + (2,))
    for i in np.ndindex(batch):
        dx, dy, dz = u[i].tolist()
        out[i] = section_inverse(dx, dy, dz, rp[i].tolist())[:2]
    return out


def inverse_kinematics(points, robot: RobotConfig | None = None) -> np.ndarray:
    """Joint angles that place the key points at ``points`` (Eq. 10-11 applied section by section).

    Every link must have length L (to 1e-6 relative) and K1 must lie on the feed
    axis; the base orientation is the world's.

    Args:
        points: ``(..., n+1, 3)`` key points K1..K(n+1), m.

    Returns:
        ``(..., 2n)`` rad.
    """
    robot = _robot(robot)
    pts = as_float_array("points", points, last_dim=3, min_ndim=2)
    if pts.shape[-2] != robot.n_sections + 1:
        raise ValueError(
            f"points must have shape (..., {robot.n_sections + 1}, 3), got {pts.shape}")
    links = np.diff(pts, axis=-2)
    lengths = np.linalg.norm(links, axis=-1)
    rel = np.abs(lengths - robot.link_length) / robot.link_length
    if np.any(rel > 1e-6):
        raise ValueError(
            f"every link must have length link_length={robot.link_length} m; "
            f"got lengths from {lengths.min()} to {lengths.max()} m")
    batch = pts.shape[:-2]
    out = np.empty(batch + (robot.n_joints,))
    for i in np.ndindex(batch):
        r = np.eye(3).tolist()
        for k, (dx, dy, dz) in enumerate(links[i].tolist()):
            t1, t2, _ = section_inverse(dx, dy, dz, r)
            out[i + (2 * k,)], out[i + (2 * k + 1,)] = t1, t2
            r = section_frame(r, t1, t2)
    return out


def aim_sections(points, theta, first: int, robot: RobotConfig | None = None, *,
                 feed: float = 0.0) -> np.ndarray:
    """``theta`` with sections ``first``..n-1 re-aimed at key points (Eq. 10-11 from the
    chain's actual frames): sections 0..first-1 keep their angles, which place the
    start of section ``first`` (K(first+1)) and its previous frame; then each section k
    from ``first`` on takes the pair that points its link from where the chain has put
    its start at ``points[k + 1]``, its frame following (:func:`section_inverse`,
    :func:`section_frame`). With ``points`` the key points of ``theta`` itself (or of
    any angles equal to ``theta`` before ``first``) it returns those angles; where the
    first sections are off, the later links still point at ``points``, so the error of
    each key point is what the link's fixed length leaves along its own direction
    instead of the lever of the first sections' rotation.

    Used by the aimed peer (:class:`~cdslm_gym.envs.peers.AimedPeer`): the sections in
    the guide tube bend within its clearance under a load the drive does not balance,
    and the sections outside re-aim at the reference from the measured base.

    Args:
        points: ``(n+1, 3)`` key points K1..K(n+1), m (K1 is not read).
        theta: ``(2n,)`` rad, the angles of sections 0..first-1 used (the rest ignored).
        first: the first section re-aimed, in [0, n] (n: none).
        robot: the arm.
        feed: feed-in position (m): K1 at ``(feed - n L, 0, 0)``, as :func:`dh_frames`.

    Returns:
        ``(2n,)`` rad.
    """
    robot = _robot(robot)
    th = as_float_array("theta", theta, last_dim=robot.n_joints)
    if th.ndim != 1:
        raise ValueError(f"theta must have shape ({robot.n_joints},), got {th.shape}")
    n = robot.n_sections
    pts = as_float_array("points", points, last_dim=3)
    if pts.shape != (n + 1, 3):
        raise ValueError(f"points must have shape ({n + 1}, 3), got {pts.shape}")
    first = check_int("first", first, low=0, high=n)
    f = check_real("feed", feed)
    out = th.tolist()
    targets = pts.tolist()
    length = robot.link_length
    r = np.eye(3).tolist()
    px, py, pz = f - robot.total_length, 0.0, 0.0
    for k in range(n):
        if k >= first:
            tx, ty, tz = targets[k + 1]
            out[2 * k], out[2 * k + 1], _ = section_inverse(tx - px, ty - py, tz - pz, r)
        r = section_frame(r, out[2 * k], out[2 * k + 1])
        px, py, pz = px + length * r[0][0], py + length * r[1][0], pz + length * r[2][0]
    return np.asarray(out)


# --------------------------------------------------------------------------------------------
# Cable <-> joint (Eq. 2-5)
# --------------------------------------------------------------------------------------------


def cable_coefficients(robot: RobotConfig | None = None) -> tuple[float, float, float]:
    """Eq. 2-4 in closed form: ``m^2 + k^2 = A + B cos(theta) + C sin(theta)``; returns
    ``(A, B, C)`` in m^2."""
    robot = _robot(robot)
    h, r = robot.disc_spacing, robot.cable_radius
    return h * h / 2 + 2 * r * r, h * h / 2 - 2 * r * r, 2 * h * r


def _pair_inputs(theta, robot):
    """The robot, ``theta`` as a float array checked to lie in (-pi/2, pi/2) rad, and the
    pair's ``cable_coefficients``: the common inputs of the Eq. 2-4 closed forms."""
    robot = _robot(robot)
    th = as_float_array("theta", theta)
    if np.any(np.abs(th) >= np.pi / 2):
        raise ValueError(f"theta must lie in (-pi/2, pi/2) rad, got max |theta| {np.abs(th).max()}")
    return robot, th, cable_coefficients(robot)


def cable_length_change(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """Eq. 2-4: the change of a cable's length when its joint rotates by theta.

    ``m = r - r / cos(theta) + (r tan(theta) + h/2) sin(theta)`` (Eq. 2),
    ``k = h/2 + (r tan(theta) + h/2) cos(theta)`` (Eq. 3),
    ``Delta L = sqrt(m^2 + k^2) - h`` (Eq. 4), for |theta| below the joint limit.

    This is the cable on the outside of the bend for theta > 0 (it lengthens);
    the opposite cable of the pair changes by ``cable_length_change(-theta)``.
    Computed as ``sqrt(A + B cos + C sin) - h``, algebraically equal to Eq. 2-4
    and free of the 1/cos of Eq. 2.

    Args:
        theta: any shape, rad, in (-pi/2, pi/2) (the arm's joints stay within +-joint_limit).

    Returns:
        same shape, m.
    """
    robot, th, (a, b, c) = _pair_inputs(theta, robot)
    return np.sqrt(a + b * np.cos(th) + c * np.sin(th)) - robot.disc_spacing


def cable_length_change_inverse(delta, robot: RobotConfig | None = None) -> np.ndarray:
    """Inverse of Eq. 4: the joint angle at which a cable's length has changed by ``delta``.

    Args:
        delta: any shape, m; must lie in the range of ``cable_length_change`` over
            ``[-joint_limit, joint_limit]``.

    Returns:
        theta, same shape, rad.
    """
    robot = _robot(robot)
    dl = as_float_array("delta", delta)
    lim = robot.joint_limit
    lo, hi = cable_length_change([-lim, lim], robot)
    if np.any(dl < lo - 1e-15) or np.any(dl > hi + 1e-15):
        raise ValueError(
            f"delta must lie in [{lo}, {hi}] m (the joint range +-{np.degrees(lim):.1f} deg), "
            f"got values from {dl.min()} to {dl.max()} m")
    a, b, c = cable_coefficients(robot)
    rr = np.hypot(b, c)
    phi = np.arctan2(c, b)
    cosarg = ((dl + robot.disc_spacing) ** 2 - a) / rr
    # B cos(theta) + C sin(theta) = R cos(theta - phi); the branch theta <= phi is the
    # increasing one that contains theta = 0.
    return phi - np.arccos(np.clip(cosarg, -1.0, 1.0))


def pair_slack(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """The antagonistic pair's departure from Eq. 5: ``-(Delta L(theta) + Delta L(-theta))``.

    One motor pulls one cable in and lets the other out by the same amount, but
    the geometry shortens the inner cable more than it lengthens the outer one
    (for r > 0). This is the total length (m, >= 0) that the pair leaves slack;
    with ``pair_drive`` keeping the pulling cable exact, it all appears on the
    outer cable. Zero at theta = 0, growing about as ``h theta^2 / 4``.
    """
    robot = _robot(robot)
    th = as_float_array("theta", theta)
    return -(cable_length_change(th, robot) + cable_length_change(-th, robot))


def pair_drive(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """Rack displacement (m) of a section's drive unit that sets its joint to theta.

    The motor shortens the inner (pulling) cable by exactly what the geometry
    needs and lengthens the outer one by the same amount (Fig. 2). Sign: positive
    pulls the cable on +y (for theta_(2k-1)) or +z (for theta_(2k)) of the
    previous link frame, which is the inner cable for a positive angle:

        delta(theta) = sign(theta) * (-Delta L(-|theta|)).

    Odd and strictly increasing in theta. Computed by the compiled kernel
    :func:`cdslm_gym.core.cable_kernels.pair_drive` (the drive's slack uses the same one).

    Args:
        theta: any shape, rad, in (-pi/2, pi/2).

    Returns:
        same shape, m.
    """
    robot, th, (a, b, c) = _pair_inputs(theta, robot)
    return cable_kernels.pair_drive_ufunc(th, robot.disc_spacing, a, b, c)


def pair_drive_inverse(delta, robot: RobotConfig | None = None) -> np.ndarray:
    """Inverse of :func:`pair_drive`: joint angle (rad) from rack displacement (m)."""
    robot = _robot(robot)
    dl = as_float_array("delta", delta)
    return -np.sign(dl) * cable_length_change_inverse(-np.abs(dl), robot)


def cable_hole_positions(theta, robot: RobotConfig | None = None):
    """The cable holes either side of every joint, in the frame of the previous link
    with the joint centre at the origin.

    Disc A (on the previous link) is at ``-h/2`` along the previous link's x axis;
    disc B (on link k) at ``+h/2`` along link k's axis. Holes at radius r and the
    angles :data:`CABLE_ANGLES` in each disc's y-z plane.

    Returns:
        ``(holes_a, holes_b)``, each ``(..., n, 4, 3)`` m.
    """
    robot = _robot(robot)
    th = _joints(theta, robot)
    h, r = robot.disc_spacing, robot.cable_radius
    ring = np.stack([np.zeros(4), r * np.cos(CABLE_ANGLES), r * np.sin(CABLE_ANGLES)], axis=-1)
    a_local = ring + np.array([-h / 2, 0.0, 0.0])
    b_local = ring + np.array([h / 2, 0.0, 0.0])
    q = section_rotation(th[..., 0::2], th[..., 1::2])  # (..., n, 3, 3)
    holes_b = np.einsum("...ij,cj->...ci", q, b_local)
    holes_a = np.broadcast_to(a_local, holes_b.shape)
    return holes_a, holes_b


def cable_lengths(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """Exact hole-to-hole length of every cable across its joint (universal joint, Fig. 5).

    With the cable-sheath transmission a cable's length depends on its own
    section's two angles only. For a single rotation the in-plane pair follows
    Eq. 2-4 and the pair on the rotation axis has length ``h cos(theta / 2)``.

    Returns:
        ``(..., n, 4)`` m, cables ordered as :data:`CABLE_ANGLES`.
    """
    # Two implementations on purpose: this one (hole positions, numpy's norm) and the
    # closed form cable_kernels.cable_lengths4 (the drive's per-step kernels). They agree to
    # ~2e-16 m, not bitwise (62% of entries differ in the last bit), and this one sets the
    # MuJoCo model's tendon rest lengths, so switching it would move every rollout; the
    # two are compared to 1e-15 m in tests/test_kinematics.py.
    holes_a, holes_b = cable_hole_positions(theta, robot)
    return np.linalg.norm(holes_b - holes_a, axis=-1)


# --------------------------------------------------------------------------------------------
# Motor <-> cable (Eq. 1)
# --------------------------------------------------------------------------------------------


def cable_to_motor(delta, robot: RobotConfig | None = None) -> np.ndarray:
    """Eq. 1 inverted: motor angle change (rad) for a rack displacement ``delta`` (m),
    ``Delta theta_motor = 2 I Delta l / D``."""
    robot = _robot(robot)
    dl = as_float_array("delta", delta)
    return 2.0 * robot.reduction * dl / robot.gear_diameter


def motor_to_cable(motor_angle, robot: RobotConfig | None = None) -> np.ndarray:
    """Eq. 1: rack (cable) displacement ``Delta l = D Delta theta_motor / (2 I)`` (m)."""
    robot = _robot(robot)
    ma = as_float_array("motor_angle", motor_angle)
    return robot.gear_diameter * ma / (2.0 * robot.reduction)


def joint_to_motor(theta, robot: RobotConfig | None = None) -> np.ndarray:
    """Chain joint -> cable -> motor: the 2n motor angles (rad) that set ``theta`` (rad).

    Motor i drives the pair of joint i (``pair_drive``, then Eq. 1). Checks the joint limits.

    Args:
        theta: ``(..., 2n)`` rad within +-joint_limit.

    Returns:
        ``(..., 2n)`` rad, measured from the straight arm.
    """
    robot = _robot(robot)
    th = _joints(theta, robot)
    if np.any(np.abs(th) > robot.joint_limit):
        i = np.unravel_index(np.argmax(np.abs(th)), th.shape)
        raise ValueError(
            f"joint_angles must lie within +-joint_limit = +-{robot.joint_limit:.6f} rad, "
            f"got {th[i]:.6f} rad at index {tuple(int(j) for j in i)}")
    return cable_to_motor(pair_drive(th, robot), robot)


def motor_to_joint(motor_angle, robot: RobotConfig | None = None) -> np.ndarray:
    """Chain motor -> cable -> joint, the inverse of :func:`joint_to_motor`.

    Args:
        motor_angle: ``(..., 2n)`` rad.

    Returns:
        ``(..., 2n)`` rad.
    """
    robot = _robot(robot)
    ma = as_float_array("motor_angle", motor_angle, last_dim=robot.n_joints, min_ndim=1)
    return pair_drive_inverse(motor_to_cable(ma, robot), robot)


def section_cable_lengths(theta_odd: float, theta_even: float,
                          robot: RobotConfig | None = None) -> tuple[float, float, float, float]:
    """The four cable lengths (m) of one section, in floats: the unbatched twin of
    :func:`cable_lengths` (hole positions) for per-step use, in closed form
    (:func:`cdslm_gym.core.cable_kernels.cable_lengths4`: ``L^2 = |Q b - a|^2`` for holes ``a``,
    ``b`` either side of the joint; for one rotation alone the in-plane pair is Eq. 2-4)."""
    robot = _robot(robot)
    return cable_kernels.cable_lengths4(float(theta_odd), float(theta_even), robot.disc_spacing,
                          robot.cable_radius)
