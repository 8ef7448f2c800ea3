import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdslm_gym.core.kinematics import key_points
from cdslm_gym.core.paths import (
    PolylinePath,
    arc_path,
    helix_path,
    line_path,
    sine_path,
    spiral_path,
)
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import (
    METHODS,
    PathTooShortError,
    TipFollower,
    body_deviation,
    follow_path,
)

SPIRAL = spiral_path()
R = RobotConfig()
L = R.link_length


@pytest.fixture(scope="module")
def runs():
    return {m: follow_path(SPIRAL, R, step=0.006, n_steps=125 if m != "optimization" else 20,
                           method=m) for m in METHODS}


def test_result_contract_shapes(runs):
    r = runs["exact"]
    assert r.key_points.shape == (126, 8, 3)
    assert r.joint_angles.shape == (126, 14)
    assert r.tip_error.shape == (126,) and r.body_deviation.shape == (126,)
    assert r.step_time.shape == (125,)
    np.testing.assert_allclose(r.feeds, np.arange(126) * 0.006, atol=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_joint_angles_reproduce_key_points(runs, method):
    r = runs[method]
    np.testing.assert_allclose(key_points(r.joint_angles, R, feed=r.feeds), r.key_points,
                               atol=1e-12)
    np.testing.assert_allclose(r.key_points[0, :, 0], np.linspace(-1.05, 0, 8), atol=1e-15)
    assert r.within_limits


def test_exact_chord_and_tip_error(runs):
    r = runs["exact"]
    assert r.chord_error.max() <= 1e-9
    assert r.tip_error.max() <= 1e-9
    # every entered key point lies on the path, L apart (chord), in forward order
    for i in (40, 90, 125):
        kp = r.key_points[i]
        entered = kp[:, 0] > 1e-12
        d, arc = SPIRAL.closest(kp[entered])
        assert d.max() <= 2e-9
        assert np.all(np.diff(arc) > 0)


def test_bisection_and_optimization_also_reach_the_path(runs):
    assert runs["bisection"].tip_error.max() <= 1e-9
    assert runs["optimization"].tip_error.max() <= 1e-8
    np.testing.assert_allclose(runs["optimization"].key_points, runs["exact"].key_points[:21],
                               atol=1e-7)


def test_interpolation_beats_plain_yardstick_on_the_spiral(runs):
    assert runs["yardstick-interp"].tip_rmse < 0.1 * runs["yardstick"].tip_rmse
    # the plain yardstick's chord error is bounded by half the discrete spacing
    assert runs["yardstick"].chord_error.max() <= 0.5e-3 + 1e-12


@settings(max_examples=12, deadline=None)
@given(st.floats(0.5e-3, 6e-3))
def test_interp_below_yardstick_for_any_spacing(spacing):
    a = follow_path(SPIRAL, R, n_steps=125, method="yardstick", spacing=spacing)
    b = follow_path(SPIRAL, R, n_steps=125, method="yardstick-interp", spacing=spacing)
    assert b.tip_rmse < a.tip_rmse


@settings(max_examples=15, deadline=None)
@given(st.floats(0.01, 0.7), st.sampled_from(["exact", "yardstick-interp"]))
def test_replay_invariant(feed, method):
    """K_j at feed f sits where K_(j+1) was at feed f - L (follow the leader)."""
    tf = TipFollower(SPIRAL, R, method=method)
    now = tf.key_points(feed + L)
    before = tf.key_points(feed)
    np.testing.assert_allclose(now[:-1], before[1:], atol=1e-12)
    # and the joint variables of section k at f + L are those of section k + 1 at f
    np.testing.assert_allclose(tf.joint_angles(feed + L)[:-2], tf.joint_angles(feed)[2:],
                               atol=1e-15)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.001, 1.0))
def test_exact_solver_chord_error(feed):
    tf = TipFollower(SPIRAL, R, method="exact")
    rec = tf.solve(feed)
    kp = tf.key_points(feed)
    assert abs(np.linalg.norm(rec.target - kp[-2]) - L) <= 1e-9
    assert SPIRAL.distance(rec.target) <= 1e-12
    assert np.linalg.norm(kp[-1] - rec.target) <= 1e-9


def test_first_forward_crossing_near_the_spiral_start():
    """Near the start the sphere about K_n cuts the spiral more than once; the exact
    solver takes the first crossing beyond K_n."""
    tf = TipFollower(SPIRAL, R)
    rec = tf.solve(0.25)
    centre = tf.key_points(0.25)[-2]
    _, arc_c = SPIRAL.closest(centre)
    s = np.linspace(arc_c, rec.arc, 2000)[:-1]
    assert np.all(np.linalg.norm(SPIRAL.point_at(s) - centre, axis=1) < L)


def test_straight_line_is_followed_straight():
    r = follow_path(line_path(length=1.2), R, step=0.01, n_steps=100)
    np.testing.assert_allclose(r.joint_angles, 0.0, atol=1e-7)
    assert r.body_deviation.max() <= 1e-9


def test_non_integer_steps_per_section_stay_exact():
    r = follow_path(helix_path(), R, step=0.007, n_steps=120)
    assert r.tip_error.max() <= 1e-9 and r.chord_error.max() <= 1e-9


def test_planar_path_stays_planar():
    r = follow_path(sine_path(amplitude=0.04), R, step=0.005, n_steps=150)
    np.testing.assert_allclose(r.key_points[..., 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.joint_angles[:, 1::2], 0.0, atol=1e-12)


def test_body_deviation_is_the_chord_sag_on_a_circle():
    radius = 0.5
    r = follow_path(arc_path(radius=radius, angle=2.5), R, step=0.01, n_steps=100)
    sag = radius - math.sqrt(radius ** 2 - (L / 2) ** 2)
    # links fully on the arc deviate by exactly the sag; the one at the port a little more
    assert r.body_deviation[-1] >= sag - 1e-9
    kp = r.key_points[-1]
    assert body_deviation(r.path, kp[3:]) == pytest.approx(sag, rel=1e-3)


def test_joint_limit_violation_is_raised_or_reported():
    corner = PolylinePath([[0, 0, 0], [0.3, 0, 0], [0.3, 0.5, 0]])  # a 90 deg corner
    with pytest.raises(ValueError, match="theta_13 would be 62.18 deg"):
        follow_path(corner, R, step=0.005, n_steps=100)
    r = follow_path(corner, R, step=0.005, n_steps=100, check_limits=False)
    assert not r.within_limits
    assert r.limit_violations[:, -2:].any()
    assert np.isfinite(r.joint_angles).all()


def test_default_n_steps_stops_where_the_path_ends():
    r = follow_path(line_path(length=0.5), R, step=0.01)
    assert r.feeds[-1] <= 0.5 + 1e-12 and r.n_steps >= 49


@pytest.mark.parametrize("kwargs,match", [
    (dict(step=0.0), "step must be > 0"),
    (dict(step=-0.006), "step must be > 0"),
    (dict(step=float("nan")), "step must be finite"),
    (dict(step=0.2), "step must be <= 0.15"),
    (dict(n_steps=0), "n_steps must be >= 1"),
    (dict(n_steps=200), "must not exceed the arm's length"),
    (dict(method="newton"), "method must be one of"),
])
def test_bad_arguments(kwargs, match):
    args = dict(step=0.006, n_steps=125)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        follow_path(SPIRAL, R, **args)


def test_path_too_short_and_not_at_origin():
    with pytest.raises(ValueError, match="shorter"):
        follow_path(line_path(length=0.3), R, step=0.006, n_steps=125)
    with pytest.raises(PathTooShortError):
        follow_path(helix_path(turns=0.7), R, step=0.006, n_steps=100)
    with pytest.raises(ValueError, match="entry port"):
        follow_path(SPIRAL.shifted([0.1, 0, 0]), R, n_steps=10)
    ok = follow_path(SPIRAL.shifted([0.1, 0, 0]).shifted([-0.1, 0, 0]), R, n_steps=10)
    assert ok.tip_error.max() <= 1e-9


# ---------------------------------------------------------------------- batched exact solver
def _records_close(a, b, atol=1e-12):
    assert a.feed == b.feed and a.index == b.index
    for name in ("angles", "rotation", "tip", "target"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=atol)
    assert a.chord_error == pytest.approx(b.chord_error, abs=atol)
    assert a.arc == pytest.approx(b.arc, abs=atol)


@pytest.mark.parametrize("which", ["spiral", "random0", "random1", "bend", "helix"])
def test_batched_exact_solver_equals_the_scalar_one(which):
    """TipFollower._solve_many (blocks of one link length solved in numpy) gives the
    scalar solver's records to 1e-12, on the 0.5 mm table grid and at random off-grid
    feeds (whose chains f - L, f - 2 L, .. are solved in the blocks too)."""
    from cdslm_gym.courses import bend_path, random_smooth_path

    path = {"spiral": SPIRAL, "helix": helix_path(),
            "random0": random_smooth_path(np.random.default_rng(0)),
            "random1": random_smooth_path(np.random.default_rng(1)),
            "bend": bend_path(0.2, 0.3, 1.5, 0.5)}[which]
    top = min(R.total_length, path.length - 1.2 * R.link_length)
    grid = np.arange(int(top / 5e-4)) * 5e-4
    off = np.sort(np.random.default_rng(2).uniform(0.0, top, 200))
    for feeds in (grid, off):
        scalar = TipFollower(path, R, check_limits=False)
        batch = TipFollower(path, R, check_limits=False)
        got = batch._solve_many(feeds)
        assert len(got) == len(feeds)
        for f, rec in zip(feeds.tolist(), got, strict=True):
            _records_close(rec, scalar._solve(f))
        assert batch._records.keys() == scalar._records.keys()
        np.testing.assert_allclose(batch.joint_angles(feeds[-1]), scalar.joint_angles(feeds[-1]),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("which", ["spiral", "helix", "random1"])
def test_solve_and_solve_many_are_bitwise_equal(which):
    """solve (one feed) and solve_many (blocks) run the same exact kernels: every field of
    every record is the same float, at random off-grid feeds asked in random order (their
    chains f - L, f - 2 L, .. solved one by one and in blocks respectively). Among these
    feeds are ones where the solvers' earlier formulas (x ** 2 in solve, x * x in the
    block) gave records a few ulp apart."""
    from cdslm_gym.courses import random_smooth_path

    path = {"spiral": SPIRAL, "helix": helix_path(),
            "random1": random_smooth_path(np.random.default_rng(1))}[which]
    top = min(R.total_length, path.length - 1.2 * R.link_length)
    feeds = np.random.default_rng(11).uniform(0.0, top, 1200)
    scalar = TipFollower(path, R, check_limits=False)
    one = [scalar.solve(f) for f in feeds.tolist()]
    many = TipFollower(path, R, check_limits=False).solve_many(feeds)
    for a, b in zip(one, many, strict=True):
        for name in ("angles", "rotation", "tip", "target"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert (a.feed, a.chord_error, a.arc, a.index) == (b.feed, b.chord_error, b.arc,
                                                           b.index)


def test_batched_exact_solver_raises_as_the_scalar_one():
    """A joint beyond its limit or the path's end: the same error as the scalar solver."""
    tight = RobotConfig(joint_limit=math.radians(5.0))
    feeds = np.arange(1, 400) * 5e-4
    with pytest.raises(ValueError, match="joint limits") as batch:
        TipFollower(SPIRAL, tight)._solve_many(feeds)
    with pytest.raises(ValueError, match="joint limits") as scalar:
        for f in feeds:
            TipFollower(SPIRAL, tight)._solve(f)
    assert str(batch.value) == str(scalar.value)
    short = line_path(length=0.3)
    with pytest.raises(PathTooShortError):
        TipFollower(short, R)._solve_many(np.arange(1, 1000) * 5e-4)


@pytest.mark.parametrize("resolution, max_feed", [(5e-4, 0.7875), (7e-4, 0.5),
                                                  (1e-3, R.total_length)])
def test_reference_table_key_points_are_the_forward_kinematics(resolution, max_feed):
    """ReferenceTable reads its key points off the records (K_j at feed f is the tip of the
    record (n + 1 - j) L before, on the feed line before feed 0): they equal the D-H
    forward kinematics of its joint angles at its feeds (Eq. 6), on a grid whose feeds are
    not multiples of the feed quantum and up to the full length n L."""
    from cdslm_gym.tipfollow import ReferenceTable

    table = ReferenceTable(helix_path(), R, max_feed=max_feed, resolution=resolution)
    assert table.feeds[-1] == pytest.approx(max_feed, abs=table.spacing)
    fk = key_points(table.joint_angles, R, feed=table.feeds)
    np.testing.assert_allclose(table.key_points, fk, rtol=0, atol=1e-12)
    # the feed line behind the port: K_1 is always on it, at x = f - n L
    np.testing.assert_allclose(table.key_points[:, 0, 0], table.feeds - R.total_length,
                               atol=1e-12)
