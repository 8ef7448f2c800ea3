"""Production core formulas against their independent oracles in tests/oracles_core.py."""

import numpy as np
import pytest
from oracles_core import inverse_kinematics_np, section_angles_np

from cdslm_gym.core import kinematics as K
from cdslm_gym.core.robot import RobotConfig

R = RobotConfig()


def test_section_inverse_equals_the_numpy_oracle():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    q = K.section_rotation(*rng.uniform(-0.5, 0.5, (2, 200)))
    np.testing.assert_allclose(K.section_angles(d, q), section_angles_np(d, q), rtol=0,
                               atol=1e-14)
    np.testing.assert_allclose(K.section_angles(d), section_angles_np(d), rtol=0, atol=1e-14)


def test_section_frame_is_r_prev_times_section_rotation():
    rng = np.random.default_rng(1)
    for t1, t2 in rng.uniform(-0.7, 0.7, (20, 2)):
        r = K.section_rotation(*rng.uniform(-0.5, 0.5, 2))
        np.testing.assert_allclose(K.section_frame(r.tolist(), t1, t2),
                                   r @ K.section_rotation(t1, t2), rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", [0, 1])
def test_inverse_kinematics_equals_the_numpy_oracle(seed):
    theta = np.random.default_rng(seed).uniform(-0.4, 0.4, (5, R.n_joints))
    kp = K.key_points(theta, R)
    got = K.inverse_kinematics(kp, R)
    np.testing.assert_allclose(got, inverse_kinematics_np(kp, R), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, theta, rtol=0, atol=1e-10)


def test_pair_drive_kernel_is_eq_2_4_on_the_pulling_cable():
    """The compiled pair drive (the drive's slack and kinematics.pair_drive call it) against
    the numpy Eq. 2-4 of cable_length_change: the pulling cable shortens by exactly it."""
    from cdslm_gym.core.cable_kernels import pair_drive

    th = np.random.default_rng(3).uniform(-R.joint_limit, R.joint_limit, 500)
    a, b, c = K.cable_coefficients(R)
    got = np.array([pair_drive(t, R.disc_spacing, a, b, c) for t in th.tolist()])
    np.testing.assert_allclose(got, np.sign(th) * -K.cable_length_change(-np.abs(th), R),
                               rtol=0, atol=1e-16)
    np.testing.assert_array_equal(K.pair_drive(th, R), got)
    assert pair_drive(0.0, R.disc_spacing, a, b, c) == 0.0
    with pytest.raises(ValueError, match="theta"):
        K.pair_drive(1.6, R)


def test_reference_at_equals_the_numpy_oracle():
    from oracles_core import reference_at_np

    from cdslm_gym.core.paths import spiral_path
    from cdslm_gym.tipfollow import ReferenceTable

    ref = ReferenceTable(spiral_path(), max_feed=0.3)
    feeds = np.concatenate([np.random.default_rng(4).uniform(-0.05, 0.35, 300), ref.feeds])
    for f in feeds.tolist():
        kp, arc = ref.at(f)
        kp_np, arc_np = reference_at_np(ref, f)
        np.testing.assert_array_equal(kp, kp_np)
        assert arc == arc_np
    with pytest.raises(ValueError, match="feed"):
        ref.at(float("nan"))


def test_reference_joint_angles_oracle_is_the_replay_on_the_grid():
    """The table's joint angles interpolated in feed (tests/oracles_core.py) are the
    follower's replayed angles bitwise at grid feeds and within 1e-5 rad between them (the
    spiral's angles are smooth in feed on a 0.5 mm grid)."""
    from oracles_core import reference_joint_angles_np

    from cdslm_gym.core.paths import spiral_path
    from cdslm_gym.tipfollow import ReferenceTable

    ref = ReferenceTable(spiral_path(), max_feed=0.3)
    for f in ref.feeds.tolist():
        np.testing.assert_array_equal(reference_joint_angles_np(ref, f),
                                      ref.follower.joint_angles(f))
    for f in np.random.default_rng(5).uniform(0.0, 0.3, 200).tolist():
        np.testing.assert_allclose(reference_joint_angles_np(ref, f),
                                   ref.follower.joint_angles(f), rtol=0, atol=1e-5)
