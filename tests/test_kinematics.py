import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cdslm_gym.core import kinematics as K
from cdslm_gym.core.robot import RobotConfig

R = RobotConfig()
LIM = R.joint_limit
angles14 = arrays(np.float64, (14,), elements=st.floats(-LIM, LIM))


def test_straight_arm_lies_on_minus_x_with_tip_at_origin():
    kp = K.key_points(np.zeros(14), R)
    expected = np.stack([np.linspace(-1.05, 0.0, 8), np.zeros(8), np.zeros(8)], axis=1)
    np.testing.assert_allclose(kp, expected, atol=1e-15)
    # feeding translates the whole arm along +x
    np.testing.assert_allclose(K.key_points(np.zeros(14), R, feed=0.3)[:, 0],
                               expected[:, 0] + 0.3, atol=1e-15)


def test_dh_transform_is_eq_6():
    th = 0.37
    A = K.dh_transforms(np.full(14, th), R)
    for i, (alpha, a, d) in enumerate(R.dh_table()):
        rz = np.array([[math.cos(th), -math.sin(th), 0, 0], [math.sin(th), math.cos(th), 0, 0],
                       [0, 0, 1, 0], [0, 0, 0, 1]])
        tz = np.eye(4)
        tz[2, 3] = d
        tx = np.eye(4)
        tx[0, 3] = a
        rx = np.array([[1, 0, 0, 0], [0, math.cos(alpha), -math.sin(alpha), 0],
                       [0, math.sin(alpha), math.cos(alpha), 0], [0, 0, 0, 1]])
        np.testing.assert_allclose(A[i], rz @ tz @ tx @ rx, atol=1e-15)


def test_single_joint_bends_as_documented():
    th = np.zeros(14)
    th[12] = 0.4  # theta_13: terminal section about z -> towards +y
    kp = K.key_points(th, R)
    np.testing.assert_allclose(kp[-1] - kp[-2], 0.15 * np.array([math.cos(0.4), math.sin(0.4), 0]),
                               atol=1e-15)
    th = np.zeros(14)
    th[13] = 0.4  # theta_14 -> towards +z
    kp = K.key_points(th, R)
    np.testing.assert_allclose(kp[-1] - kp[-2], 0.15 * np.array([math.cos(0.4), 0, math.sin(0.4)]),
                               atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(angles14, st.floats(0.0, 1.05))
def test_fk_ik_round_trip(theta, feed):
    kp = K.key_points(theta, R, feed=feed)
    links = np.linalg.norm(np.diff(kp, axis=0), axis=1)
    np.testing.assert_allclose(links, 0.15, atol=1e-12)
    back = K.inverse_kinematics(kp, R)
    np.testing.assert_allclose(back, theta, atol=1e-9)


@settings(deadline=None)
@given(angles14, st.floats(0.0, 1.05), st.integers(0, 7),
       arrays(np.float64, (14,), elements=st.floats(-0.05, 0.05)))
def test_aim_sections_points_every_later_link_at_its_key_point(theta, feed, first, tilt):
    """Aimed at theta's own key points it returns theta; with the sections before
    ``first`` tilted, every later link points from where the chain put its start at
    its key point (each link's direction, from the D-H frames, along the chord)."""
    kp = K.key_points(theta, R, feed=feed)
    np.testing.assert_allclose(K.aim_sections(kp, theta, first, R, feed=feed), theta,
                               rtol=0, atol=1e-9)
    tilted = theta.copy()
    tilted[:2 * first] += tilt[:2 * first]
    aimed = K.aim_sections(kp, tilted, first, R, feed=feed)
    np.testing.assert_array_equal(aimed[:2 * first], tilted[:2 * first])
    got = K.key_points(aimed, R, feed=feed)
    for k in range(first, R.n_sections):
        chord = kp[k + 1] - got[k]
        link = got[k + 1] - got[k]
        np.testing.assert_allclose(link / np.linalg.norm(link),
                                   chord / np.linalg.norm(chord), rtol=0, atol=1e-9)


def test_aim_sections_checks_its_arguments():
    kp = K.key_points(np.zeros(14), R)
    with pytest.raises(ValueError, match="first"):
        K.aim_sections(kp, np.zeros(14), 8, R)
    with pytest.raises(ValueError, match="points must have shape"):
        K.aim_sections(kp[:-1], np.zeros(14), 0, R)
    with pytest.raises(ValueError, match="theta"):
        K.aim_sections(kp, np.zeros((2, 14)), 0, R)


def test_fk_is_batched():
    rng = np.random.default_rng(0)
    th = rng.uniform(-LIM, LIM, (4, 3, 14))
    kp = K.key_points(th, R, feed=0.2)
    assert kp.shape == (4, 3, 8, 3)
    np.testing.assert_allclose(kp[2, 1], K.key_points(th[2, 1], R, feed=0.2))


def test_section_angles_inverts_section_rotation():
    rng = np.random.default_rng(1)
    t = rng.uniform(-LIM, LIM, (100, 2))
    q = K.section_rotation(t[:, 0], t[:, 1])
    np.testing.assert_allclose(K.section_angles(q[..., 0]), t, atol=1e-12)
    # the link direction is Eq. 10's first column: (c1 c2, s1 c2, s2)
    np.testing.assert_allclose(q[..., 0], np.stack([np.cos(t[:, 0]) * np.cos(t[:, 1]),
                                                    np.sin(t[:, 0]) * np.cos(t[:, 1]),
                                                    np.sin(t[:, 1])], axis=1), atol=1e-15)


@given(arrays(np.float64, (20,), elements=st.floats(-LIM, LIM)))
def test_cable_eq_2_to_4_literal_and_inverse(theta):
    h, r = R.disc_spacing, R.cable_radius
    m = r - r / np.cos(theta) + (r * np.tan(theta) + h / 2) * np.sin(theta)  # Eq. 2
    k = h / 2 + (r * np.tan(theta) + h / 2) * np.cos(theta)  # Eq. 3
    dl = np.sqrt(m * m + k * k) - h  # Eq. 4
    np.testing.assert_allclose(K.cable_length_change(theta, R), dl, atol=1e-15)
    np.testing.assert_allclose(K.cable_length_change_inverse(dl, R), theta, atol=1e-9)


def test_eq_5_holds_only_to_the_pair_slack():
    th = np.linspace(-LIM, LIM, 41)
    slack = K.pair_slack(th, R)
    assert np.all(slack >= -1e-15)
    assert slack[20] == pytest.approx(0.0, abs=1e-15)
    # |L1 - h| = |L2 - h| (Eq. 5) is true to second order: the slack grows as h theta^2 / 4
    small = np.array([1e-3, 2e-3])
    np.testing.assert_allclose(K.pair_slack(small, R), R.disc_spacing * small ** 2 / 4, rtol=1e-2)


@given(arrays(np.float64, (14,), elements=st.floats(-LIM, LIM)))
def test_motor_chain_round_trip(theta):
    motor = K.joint_to_motor(theta, R)
    np.testing.assert_allclose(K.motor_to_joint(motor, R), theta, atol=1e-9)


def test_eq_1_numbers():
    # Eq. 1: Delta l = D Delta theta / (2 I); a full motor turn moves the rack pi D / I
    assert K.motor_to_cable(2 * math.pi, R) == pytest.approx(math.pi * 0.018 / 84)
    assert K.cable_to_motor(K.motor_to_cable(1.234, R), R) == pytest.approx(1.234)


def test_pair_drive_keeps_the_pulling_cable_exact():
    th = np.linspace(0.01, LIM, 10)
    np.testing.assert_allclose(K.pair_drive(th, R), -K.cable_length_change(-th, R))
    np.testing.assert_allclose(K.pair_drive(-th, R), -K.pair_drive(th, R))


def test_cable_lengths_single_rotations():
    h = R.disc_spacing
    for j, (inplane, onaxis) in ((0, ((0, 2), (1, 3))), (1, ((1, 3), (0, 2)))):
        for th in (-0.9, -0.3, 0.2, 1.0):
            q = np.zeros(14)
            q[2 * 3 + j] = th  # section 4
            lengths = K.cable_lengths(q, R)[3]
            inner, outer = inplane
            np.testing.assert_allclose(lengths[inner], h + K.cable_length_change(-th, R),
                                       atol=1e-12)
            np.testing.assert_allclose(lengths[outer], h + K.cable_length_change(th, R),
                                       atol=1e-12)
            np.testing.assert_allclose(lengths[list(onaxis)], h * math.cos(th / 2), atol=1e-12)
            others = np.delete(K.cable_lengths(q, R), 3, axis=0)
            np.testing.assert_allclose(others, h, atol=1e-15)


def test_cable_lengths_from_dh_frames():
    """Hole-to-hole distances computed independently from world D-H frames."""
    rng = np.random.default_rng(3)
    th = rng.uniform(-LIM, LIM, 14)
    frames = K.link_frames(th, R, feed=0.4)
    h, r = R.disc_spacing, R.cable_radius
    got = K.cable_lengths(th, R)
    for k in range(7):
        prev, cur = frames[k], frames[k + 1]
        centre = cur[:3, 3] - 0.15 * cur[:3, 0]  # K_(k+1) is the joint of section k+1
        for c, ang in enumerate(K.CABLE_ANGLES):
            off = np.array([0.0, r * math.cos(ang), r * math.sin(ang)])
            a = centre + prev[:3, :3] @ (off + [-h / 2, 0, 0])
            b = centre + cur[:3, :3] @ (off + [h / 2, 0, 0])
            assert np.linalg.norm(b - a) == pytest.approx(got[k, c], abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.floats(-LIM, LIM), st.floats(-LIM, LIM))
def test_section_cable_lengths_closed_form_equals_hole_to_hole(t1, t2):
    """The closed form L^2 = 2 (h^2/4 + r^2) - 2 a.Q b against the hole positions."""
    th = np.zeros(14)
    th[4:6] = t1, t2
    np.testing.assert_allclose(K.section_cable_lengths(t1, t2, R), K.cable_lengths(th, R)[2],
                               rtol=0, atol=1e-14)


def test_cable_lengths_and_the_compiled_closed_form_agree_to_1e_15_m():
    """kinematics.cable_lengths (hole positions; MuJoCo's rest lengths) and
    cable_kernels.cable_lengths4 (closed form; the drive's kernels) are two implementations
    kept on purpose (not bitwise equal, see their comments): within 1e-15 m everywhere in
    the joint limits."""
    from cdslm_gym.core.cable_kernels import cable_lengths4

    th = np.random.default_rng(5).uniform(-LIM, LIM, (500, R.n_joints))
    th[:4] = [[LIM] * 14, [-LIM] * 14, [0.0] * 14, [LIM, -LIM] * 7]
    want = K.cable_lengths(th, R)
    h, r = R.disc_spacing, R.cable_radius
    got = np.array([[cable_lengths4(t[2 * k], t[2 * k + 1], h, r) for k in range(R.n_sections)]
                    for t in th.tolist()])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


@pytest.mark.parametrize("call", [
    lambda: K.key_points(np.zeros(13), R),
    lambda: K.key_points(np.full(14, np.nan), R),
    lambda: K.joint_to_motor(np.full(14, 1.1), R),
    lambda: K.cable_length_change_inverse(1.0, R),
    lambda: K.inverse_kinematics(np.zeros((8, 3)), R),
])
def test_bad_input_raises_value_error(call):
    with pytest.raises(ValueError):
        call()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.2, 1.2), min_size=14, max_size=14), st.floats(0.0, 1.05))
def test_tip_jacobian_is_the_derivative_of_the_tip(theta, feed):
    """Each column of the D-H tip Jacobian against a central difference of Eq. 6's tip."""
    theta = np.array(theta)
    jac = K.tip_jacobian(theta, feed=feed)
    h = 1e-6
    for j in range(14):
        step = np.zeros(14)
        step[j] = h
        diff = (K.key_points(theta + step, feed=feed)[-1]
                - K.key_points(theta - step, feed=feed)[-1]) / (2 * h)
        np.testing.assert_allclose(jac[:, j], diff, rtol=0, atol=1e-8)
