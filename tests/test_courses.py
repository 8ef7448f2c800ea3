"""Random paths and obstacle courses (cdslm_gym.courses).

The key test replays the exact tip-following on every course's MuJoCo model, built afresh,
on a feed grid of its own, and measures contacts and distances with MuJoCo itself
(``CDSLMSim.contacts`` and a brute-force ``mj_geomDistance`` over the near pairs), apart
from the generator's own check.
"""

import math
import pickle

import mujoco
import numpy as np
import oracles_sim
import pytest
import yaml

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.courses import (
    COURSE_KINDS,
    MIN_OBSTACLE_X,
    Course,
    bend_path,
    make_obstacle_course,
    path_from_dict,
    random_smooth_path,
)
from cdslm_gym.sim import CDSLMSim, Cylinder, PipeSection, PlateWithHole, Scene
from cdslm_gym.tipfollow import TipFollower, follow_path

R = RobotConfig()
MAX_FEED = 0.75 * R.total_length
SEEDS = range(20)
#: kind per seed: None (drawn from the rng), then each kind in turn
KINDS = (None,) + COURSE_KINDS


def _kind(seed):
    return KINDS[seed % len(KINDS)]


@pytest.fixture(scope="module")
def courses():
    return {seed: make_obstacle_course(np.random.default_rng(seed), kind=_kind(seed))
            for seed in SEEDS}


def _replay(course, n_feeds=151):
    """The exact baseline (a fresh TipFollower) on a fresh model, on its own feed grid:
    yields (feed, sim) with the body placed by qpos and mj_forward run."""
    sim = CDSLMSim(R, course.scene, water=None)
    follower = TipFollower(course.path, R, method="exact")
    m, d, ix = sim.model, sim.data, sim.index
    for f in np.linspace(0.0, course.max_feed, n_feeds):
        mujoco.mj_resetData(m, d)
        d.qpos[ix.feed_qpos] = f
        d.qpos[ix.joint_qpos] = follower.joint_angles(f)
        mujoco.mj_forward(m, d)
        yield f, sim


def _near_pair_distance(sim, cap):
    """Smallest mj_geomDistance over every robot-obstacle pair whose bounding spheres come
    within ``cap`` of each other (cap if none is nearer)."""
    m, d, ix = sim.model, sim.data, sim.index
    ra, rb = ix.robot_geoms, ix.world_geoms
    centre = np.linalg.norm(d.geom_xpos[ra][:, None] - d.geom_xpos[rb][None], axis=-1)
    bound = centre - m.geom_rbound[ra][:, None] - m.geom_rbound[rb][None]
    best = cap
    for i, j in zip(*np.nonzero(bound < cap), strict=True):
        best = min(best, mujoco.mj_geomDistance(m, d, int(ra[i]), int(rb[j]), cap, None))
    return best


def _pose(m, d, ix, follower, feed, noise):
    """Put the arm at the reference configuration at ``feed`` plus ``noise`` (2n,) rad,
    within the joint limits, and place it (mj_kinematics)."""
    d.qpos[ix.feed_qpos] = feed
    d.qpos[ix.joint_qpos] = np.clip(follower.joint_angles(feed) + noise, -R.joint_limit,
                                    R.joint_limit)
    mujoco.mj_kinematics(m, d)


def _each_kind(courses):
    """A pipe, a plates and a forest course (seeds 1, 2, 3), each on a fresh dry model:
    yields (course, model, data, index, follower)."""
    for seed in (1, 2, 3):
        course = courses[seed]
        sim = CDSLMSim(R, course.scene, water=None)
        yield course, sim.model, sim.data, sim.index, TipFollower(course.path, R)


@pytest.mark.parametrize("seed", SEEDS)
def test_exact_baseline_clears_every_obstacle(courses, seed):
    course = courses[seed]
    assert course.kind in COURSE_KINDS
    if _kind(seed) is not None:
        assert course.kind == _kind(seed)
    assert course.min_clearance >= course.clearance
    cap = course.clearance + 0.02
    worst = cap
    for f, sim in _replay(course):
        # no contact at all: with the obstacles, nor with the guide tube behind the port
        contacts = sim.contacts()
        assert not contacts, (f, [(c.robot_geom, c.obstacle_geom) for c in contacts])
        worst = min(worst, _near_pair_distance(sim, cap))
        assert sim.clearance(distmax=cap).distance >= course.clearance - 1e-9
    assert worst >= course.clearance
    # within a few millimetres of the design: the obstacles are not just far away
    assert worst <= course.clearance + (0.005 if course.kind != "forest" else 0.02)


def test_same_seed_same_course(courses):
    for seed in (0, 2):
        again = make_obstacle_course(np.random.default_rng(seed), kind=_kind(seed))
        assert again.to_dict() == courses[seed].to_dict()
    assert courses[4].to_dict() != courses[8].to_dict()


def test_every_kind_has_its_obstacles(courses):
    seen = set()
    for course in courses.values():
        seen.add(course.kind)
        obs = course.scene.obstacles
        want = {"pipe": PipeSection, "plates": PlateWithHole, "forest": Cylinder}[course.kind]
        assert obs and all(isinstance(o, want) for o in obs)
        assert course.reference.within_limits
        assert course.reference.feeds[-1] == pytest.approx(course.max_feed)
        assert course.path.length > course.max_feed
    assert seen == set(COURSE_KINDS)


def _min_x(shape):
    """Smallest x of an obstacle primitive (box corners; cylinder end discs)."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, shape.quat)
    rot = rot.reshape(3, 3)
    if shape.type == mujoco.mjtGeom.mjGEOM_BOX:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return float((shape.pos + (signs * shape.size) @ rot.T)[:, 0].min())
    assert shape.type == mujoco.mjtGeom.mjGEOM_CYLINDER
    axis = rot[:, 2]
    radial = shape.size[0] * math.sqrt(max(0.0, 1.0 - axis[0] ** 2))
    return float(shape.pos[0] - abs(axis[0]) * shape.size[1] - radial)


def test_obstacles_clear_of_the_port(courses):
    for course in courses.values():
        for obs in course.scene.obstacles:
            assert min(_min_x(s) for s in obs.shapes()) > MIN_OBSTACLE_X


def test_plate_holes_are_centred_on_the_path(courses):
    for course in (c for c in courses.values() if c.kind == "plates"):
        for plate in course.scene.obstacles:
            # centred on the body's crossings: off the path by at most the links' chord sag
            d, s = course.path.closest(np.asarray(plate.center))
            assert d < 0.02
            np.testing.assert_allclose(course.path.tangent_at(s), plate.normal, atol=0.05)
            # the disc radius and the clearance fit, and not much more
            r = R.disc_diameter / 2 + course.clearance
            assert r < plate.hole_radius < r + 0.03


def test_pipe_staves_run_along_the_centre_line(courses):
    pipe = next(c for c in courses.values() if c.kind == "pipe").scene.obstacles[0]
    pts = np.asarray(pipe.centerline)
    dirs = np.diff(pts, axis=0)
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    for k, shape in enumerate(pipe.shapes()):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, shape.quat)
        np.testing.assert_allclose(rot.reshape(3, 3)[:, 2], dirs[k // pipe.n_staves],
                                   atol=1e-9)


def test_to_dict_round_trip_through_yaml(courses):
    for seed in (1, 2, 3):
        course = courses[seed]
        data = yaml.safe_load(yaml.safe_dump(course.to_dict()))
        back = Course.from_dict(data)
        assert back.kind == course.kind and back.max_feed == course.max_feed
        assert back.to_dict() == course.to_dict()
        s = np.linspace(0.0, course.path.length, 50)
        np.testing.assert_allclose(back.path.point_at(s), course.path.point_at(s), atol=1e-12)
        np.testing.assert_allclose(back.reference.key_points, course.reference.key_points,
                                   atol=1e-12)
        for a, b in zip(back.scene.obstacles, course.scene.obstacles, strict=True):
            for sa, sb in zip(a.shapes(), b.shapes(), strict=True):
                np.testing.assert_allclose(sa.pos, sb.pos, atol=1e-12)


def test_swept_capsules(courses):
    course = courses[1]
    caps = course.swept_capsules()
    assert [r for _, r in caps] == [R.disc_diameter / 2, R.link_diameter / 2]
    f = len(course.reference.feeds)
    assert caps[0][0].shape == (f * (2 * R.n_sections + 1), 2, 3)
    assert caps[1][0].shape == (f * R.n_sections, 2, 3)


def test_sweep_reads_the_reference(courses):
    """The sweep's key points (read off the course's table) are the lazily made reference's
    (follow_feeds on the sweep feeds, max_feed last); a course read back from its dict
    makes the same reference; one made with neither reference nor table is refused."""
    from cdslm_gym.courses.design import Course
    from cdslm_gym.courses.sweeps import sweep_key_points

    for seed in (1, 2, 3):
        course = courses[seed]
        kp = sweep_key_points(course.reference_table, course.max_feed)
        assert course.reference.feeds[-1] == course.max_feed
        np.testing.assert_allclose(kp, course.reference.key_points, rtol=0, atol=1e-12)
        assert course.reference is course.reference  # made once
    with pytest.raises(ValueError, match="reference_table"):
        Course("pipe", courses[1].path, courses[1].scene, 0.5, 0.01, R, None, {}, 0.0)


# ------------------------------------------------------------------------ random paths


@pytest.mark.parametrize("seed", range(8))
def test_random_smooth_path_is_followable(seed):
    path = random_smooth_path(np.random.default_rng(seed))
    np.testing.assert_allclose(path.start, 0.0, atol=1e-15)
    assert path.length >= MAX_FEED + 0.05
    assert math.degrees(math.acos(path.tangent_at(0.0)[0])) <= 35.0 + 1e-9
    s = np.linspace(0.0, path.length, 400)
    assert np.degrees(np.arccos(path.tangent_at(s)[:, 0])).max() <= 70.0
    # an independent replay on a finer grid than the generator's 6 mm, within 60 deg
    res = follow_path(path, R, method="exact", step=0.003, n_steps=262)
    assert res.within_limits
    assert np.degrees(np.abs(res.joint_angles).max()) <= 52.0
    assert res.tip_error.max() <= 1e-9


def test_random_smooth_path_deterministic_and_varied():
    a = random_smooth_path(np.random.default_rng(42))
    b = random_smooth_path(np.random.default_rng(42))
    c = random_smooth_path(np.random.default_rng(43))
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert not np.allclose(a.waypoints, c.waypoints)


def test_random_smooth_path_lead_in_bends_nothing_behind_the_port():
    path = random_smooth_path(np.random.default_rng(3), lead_in=R.link_length)
    np.testing.assert_allclose(path.tangent_at(0.0), [1.0, 0.0, 0.0], atol=1e-12)
    res = follow_path(path, R, method="exact", step=0.006, n_steps=131)
    # a section whose joint K_k is behind the port (x < 0) is (almost) straight
    behind = res.key_points[:, :-1, 0] < -1e-9  # (F, n): K_k behind the port
    angles = np.abs(res.joint_angles).reshape(len(res.feeds), R.n_sections, 2).max(axis=-1)
    assert angles[behind].max() < math.radians(0.5)


def test_random_smooth_path_spec_round_trip():
    course = make_obstacle_course(np.random.default_rng(5), kind="forest", verify=False)
    assert math.isnan(course.min_clearance)
    spec = course.to_dict()["path"]
    assert spec["type"] == "spline"
    back = path_from_dict(spec)
    s = np.linspace(0.0, course.path.length, 30)
    np.testing.assert_allclose(back.point_at(s), course.path.point_at(s), atol=1e-12)


def test_bend_path():
    p = bend_path(0.2, 0.3, math.pi / 2, 0.25, toward=(0.0, 0.0, 2.0))
    assert p.length == pytest.approx(0.2 + 0.3 * math.pi / 2 + 0.25, rel=1e-9)
    np.testing.assert_allclose(p.point_at(0.2), [0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p.end, [0.5, 0.0, 0.3 + 0.25], atol=1e-9)
    np.testing.assert_allclose(p.tangent_at(p.length), [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(p.curvature_at(0.2 + 0.3 * math.pi / 4), 1 / 0.3, rtol=1e-3)


# ------------------------------------------------------------------------ bad input


def test_bad_input():
    rng = np.random.default_rng(0)
    for clearance in (0.0, -0.01, 0.5):
        with pytest.raises(ValueError, match="clearance"):
            make_obstacle_course(rng, clearance=clearance)
    with pytest.raises(ValueError, match="kind"):
        make_obstacle_course(rng, kind="maze")
    with pytest.raises(ValueError, match="max_feed"):
        make_obstacle_course(rng, max_feed=2.0)
    with pytest.raises(TypeError, match="rng"):
        make_obstacle_course(0)
    with pytest.raises(TypeError, match="rng"):
        random_smooth_path(np.random.RandomState(0))
    with pytest.raises(ValueError, match="length"):
        random_smooth_path(rng, length=0.5)
    with pytest.raises(ValueError, match="max_joint_angle"):
        random_smooth_path(rng, max_joint_angle=math.radians(70.0))
    with pytest.raises(ValueError, match="toward"):
        bend_path(0.1, 0.3, 1.0, 0.1, toward=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="type"):
        path_from_dict({"type": "zigzag"})


def test_courses_and_paths_pickle(courses):
    for seed in (1, 2):
        course = courses[seed]
        back = pickle.loads(pickle.dumps(course))
        assert back.to_dict() == course.to_dict()
        s = np.linspace(0.0, course.path.length, 20)
        np.testing.assert_allclose(back.path.point_at(s), course.path.point_at(s), atol=1e-15)


def test_distance_query_equals_min_distance_and_brute_force(courses):
    """DistanceQuery (the env's and the check's clearance) gives ModelIndex.min_distance's
    distance, and a brute-force mj_geomDistance over all pairs, on random configurations
    near the reference of every kind, penetrating ones included."""
    from cdslm_gym.sim.distance import DistanceQuery

    rng = np.random.default_rng(1)
    for course, m, d, ix, follower in _each_kind(courses):
        query = DistanceQuery(m, ix.robot_geoms, ix.world_geoms)
        hint = None
        for i, f in enumerate(np.linspace(0.05, course.max_feed, 12)):
            _pose(m, d, ix, follower, f, rng.normal(size=R.n_joints) * (0.01 * (i % 3)))
            bound = oracles_sim.distance_bounds(query, d)
            new, hint = oracles_sim.distance_search(query, d, bound, None, 0.05, hint)
            brute = min(mujoco.mj_geomDistance(m, d, int(a), int(b), 0.05, None)
                        for a in ix.robot_geoms for b in ix.world_geoms)
            assert new == pytest.approx(brute, abs=1e-9), (course.kind, f)
            old = ix.min_distance(m, d, ix.robot_geoms, ix.world_geoms, 0.05)[0]
            assert old == pytest.approx(brute, abs=1e-9), (course.kind, f)
            assert query.min_distance(d, 0.05)[0] == pytest.approx(brute, abs=1e-9)


def test_min_distance_equals_brute_force_when_penetrating(courses):
    """ModelIndex.min_distance is the brute-force minimum of mj_geomDistance over all pairs,
    in either argument order, on configurations driven deep into the obstacles (the
    reference's joint angles plus 0.05 rad noise: most penetrate by centimetres) and with
    the floor plane among the geoms."""
    rng = np.random.default_rng(7)
    n_deep = 0
    for course, m, d, ix, follower in _each_kind(courses):
        for _ in range(20):
            f = rng.uniform(0.1, course.max_feed)
            _pose(m, d, ix, follower, f, rng.normal(size=R.n_joints) * 0.05)
            for a, b in ((ix.robot_geoms, ix.world_geoms), (ix.world_geoms, ix.robot_geoms)):
                dists = [(mujoco.mj_geomDistance(m, d, int(ga), int(gb), 0.05, None), ga, gb)
                         for ga in a for gb in b]
                brute = min(x[0] for x in dists)
                got, ga, gb, ft = ix.min_distance(m, d, a, b, 0.05)
                assert got == pytest.approx(brute, abs=1e-9), course.kind
                if brute < 0.05:
                    assert mujoco.mj_geomDistance(m, d, ga, gb, 0.05, None) == \
                        pytest.approx(got, abs=1e-9)
                    assert ft is not None and ft.shape == (6,)
            n_deep += brute < -0.005
    assert n_deep >= 20  # the test does cover deep penetration


def test_course_reference_table_is_the_fresh_one(courses):
    """The table a course hands to the env equals a ReferenceTable built afresh."""
    from cdslm_gym.tipfollow import ReferenceTable

    for seed in (1, 2, 3):
        course = courses[seed]
        table = course.reference_table
        fresh = ReferenceTable(course.path, R, max_feed=course.max_feed)
        np.testing.assert_allclose(table.feeds, fresh.feeds, rtol=0, atol=0)
        np.testing.assert_allclose(table.joint_angles, fresh.joint_angles, rtol=0, atol=1e-12)
        np.testing.assert_allclose(table.key_points, fresh.key_points, rtol=0, atol=1e-12)
        np.testing.assert_allclose(table.tip_arcs, fresh.tip_arcs, rtol=0, atol=1e-12)
        # and the sweep reference replays the same follower
        f = course.reference.feeds
        np.testing.assert_allclose(
            course.reference.joint_angles,
            [TipFollower(course.path, R).joint_angles(x) for x in f], rtol=0, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_grouped_candidates_equal_the_pairwise_bounds_and_brute_force(courses, compiled,
                                                                      monkeypatch):
    """DistanceQuery.for_scene bounds a pipe segment's staves and a plate as a whole
    (axial groups) before their boxes: its candidates below a cutoff are exactly the pairs
    whose pairwise bound (the numpy oracle's) is below it, with the same bounds, nearest
    first; the ring of every group holds its boxes; and nearest() is the brute-force
    mj_geomDistance minimum over all pairs, and its pair gives that distance, on random
    and penetrating poses of all three kinds; with MuJoCo called from the compiled search
    (found on this platform) and from Python."""
    from cdslm_gym.sim import distance
    from cdslm_gym.sim.distance import DistanceQuery, new_hints

    assert distance.c_geom_distance() != 0
    if not compiled:
        monkeypatch.setattr(distance, "c_geom_distance", lambda: 0)

    rng = np.random.default_rng(11)
    n_deep = 0
    for course, m, d, ix, follower in _each_kind(courses):
        query = DistanceQuery.for_scene(m, ix, course.scene)
        plain = DistanceQuery(m, ix.robot_geoms, ix.world_geoms)
        obstacles = course.scene.obstacles
        n_groups = (len(obstacles[0].centerline) - 1 if course.kind == "pipe" else
                    len(obstacles) if course.kind == "plates" else 0)
        geo = query.geometry
        assert geo.grp.shape[0] == n_groups
        # every box corner of a group lies inside its ring (z0..z1, r0..r1 about the axis)
        for g in range(n_groups):
            o, u, (z0, z1, r0, r1) = geo.grp[g, :3], geo.grp[g, 3:6], geo.grp[g, 6:]
            for j in geo.members[geo.grp_start[g]:geo.grp_start[g + 1]]:
                box = geo.box[j]
                axes, h = box[3:12].reshape(3, 3), box[12:]
                pts = box[:3] + rng.uniform(-1, 1, (200, 3)) * h @ axes
                z = (pts - o) @ u
                rho = np.linalg.norm(pts - o - z[:, None] * u, axis=1)
                assert np.all((z >= z0) & (z <= z1) & (rho >= r0) & (rho <= r1))
        hint = None
        for i, f in enumerate(np.linspace(0.03, course.max_feed, 16)):
            _pose(m, d, ix, follower, f, rng.normal(size=R.n_joints) * (0.03 * (i % 3)))
            bound = oracles_sim.distance_bounds(plain, d)
            for cut in (0.05, 0.01, -0.01):
                b, pairs = query.candidates(d, None, cut)
                want = np.flatnonzero(bound.reshape(-1) < max(cut, 0.0))
                got = pairs[:, 0] * bound.shape[1] + pairs[:, 1]
                assert sorted(got.tolist()) == want.tolist()
                np.testing.assert_allclose(b, np.sort(bound.reshape(-1)[want]), atol=1e-12)
            brute = min(mujoco.mj_geomDistance(m, d, int(a), int(c), 0.05, None)
                        for a in ix.robot_geoms for c in ix.world_geoms)
            new, hint = query.nearest(d, None, 0.05, hint)
            assert new == pytest.approx(brute, abs=1e-9), (course.kind, f)
            if hint is not None:
                assert mujoco.mj_geomDistance(m, d, int(query.moving[hint[0]]),
                                              int(query.static[hint[1]]), 0.05, None) == new
            rows = np.arange(0, ix.robot_geoms.size, 2)
            part = min(mujoco.mj_geomDistance(m, d, int(a), int(c), 0.05, None)
                       for a in ix.robot_geoms[rows] for c in ix.world_geoms)
            assert query.nearest(d, rows, 0.05)[0] == pytest.approx(part, abs=1e-9)
            # the env's split search: rows, then the others below what rows found
            others = np.setdiff1d(np.arange(ix.robot_geoms.size), rows)
            if i % 4 == 0:
                hints = new_hints()  # otherwise the nearest pairs of the pose before
            d_a, d_b = query.nearest_two(d, rows, others, 0.05, hints)
            assert d_a == pytest.approx(part, abs=1e-9)
            assert min(d_a, d_b) == pytest.approx(brute, abs=1e-9)
            n_deep += brute < -0.005
    assert n_deep >= 5  # penetrating poses are covered


def test_candidates_memo_gives_the_pairs_of_fresh_bounds(courses):
    """The candidates kernel skips a group or box while a moving geom's memo of its bound,
    less how far the geom has moved since, reaches the cutoff: along a walk of 1 mm feed
    steps with small joint noise (the memo in use, renewed every 10 mm) the candidates are
    still exactly the pairs whose pairwise bound is below the cutoff."""
    from cdslm_gym.sim.distance import DistanceQuery

    rng = np.random.default_rng(5)
    for course, m, d, ix, follower in _each_kind(courses):
        query = DistanceQuery.for_scene(m, ix, course.scene)
        plain = DistanceQuery(m, ix.robot_geoms, ix.world_geoms)
        skipped = 0
        for f in np.arange(0.02, min(course.max_feed, 0.3), 1e-3):
            _pose(m, d, ix, follower, f, rng.normal(size=R.n_joints) * 0.002)
            bound = oracles_sim.distance_bounds(plain, d)
            for cut in (0.03, 0.01):
                _, pairs = query.candidates(d, None, cut)
                want = np.flatnonzero(bound.reshape(-1) < cut)
                got = pairs[:, 0] * bound.shape[1] + pairs[:, 1]
                assert sorted(got.tolist()) == want.tolist(), (course.kind, f, cut)
            moved = np.linalg.norm(d.geom_xpos[query.moving] - query.scratch.memo_centre, axis=1)
            skipped += int(np.count_nonzero(moved > 0))  # memos kept from earlier poses
        assert skipped > 0


def test_distance_query_groups_validated():
    from cdslm_gym.sim import Box, Scene
    from cdslm_gym.sim.distance import DistanceQuery

    sim = CDSLMSim(R, Scene(obstacles=(Box((0.3, 0.0, 0.0), (0.01, 0.01, 0.01)),)), water=None)
    m, ix = sim.model, sim.index
    with pytest.raises(ValueError, match="positions"):
        DistanceQuery(m, ix.robot_geoms, ix.world_geoms, groups=[((0, 0, 0), (1, 0, 0), [5])])
    with pytest.raises(ValueError, match="direction"):
        DistanceQuery(m, ix.robot_geoms, ix.world_geoms, groups=[((0, 0, 0), (0, 0, 0), [0])])
    with pytest.raises(TypeError, match="groups"):
        DistanceQuery(m, ix.robot_geoms, ix.world_geoms, groups=[(1, 2)])


def test_course_kernels_equal_the_numpy_geometry(courses):
    """The numba design kernels compute what courses' numpy geometry does: segment
    distances (random, parallel and degenerate segments), the blocked axis distance
    against the brute-force minimum over every swept segment, and the radial need of a
    sweep against the numpy oracle's windows (tests/oracles_sim.py)."""
    import oracles_sim as oracle

    from cdslm_gym.courses import kernels as ck
    from cdslm_gym.courses import sweeps as cm

    rng = np.random.default_rng(3)
    p = rng.normal(size=(400, 4, 3)) * 0.1
    p[:50, 1] = p[:50, 0]  # a point
    p[50:100, 3] = p[50:100, 2] + (p[50:100, 1] - p[50:100, 0]) * 0.7  # parallel
    want = oracle.segment_distance(p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    got = [ck.segment_distance(*row) for row in p]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    course = courses[3]
    kp = cm.sweep_key_points(course.reference_table, course.max_feed)
    for sw in cm.body_sweeps(kp, R):
        assert sorted(sw.order.tolist()) == list(range(len(sw.a)))
        for _ in range(20):
            c = sw.a[rng.integers(len(sw.a))] + rng.normal(size=3) * 0.05
            half = rng.normal(size=3) * 0.1
            brute = float(oracle.segment_distance(c - half, c + half, sw.a, sw.b).min())
            for bound in (0.02, 0.2):
                assert sw.axis_distance(c - half, c + half, bound) == \
                    pytest.approx(min(brute, bound), abs=1e-14)
        for _ in range(10):
            o = sw.a[rng.integers(len(sw.a))] + rng.normal(size=3) * 0.02
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            lo, hi, gap, outer = -0.01, rng.uniform(0.0, 0.05), 0.02, 0.06
            w_lo = np.array([lo, hi, lo - gap / 2])
            w_hi = np.array([hi, hi + gap / 2, lo])
            g = np.array([gap, 0.8 * gap, 0.8 * gap])
            za, zb = (sw.a - o) @ u, (sw.b - o) @ u
            keep = (np.maximum(za, zb) >= lo - gap) & (np.minimum(za, zb) <= hi + gap)
            inside, rmax, rmin = oracle.line_window(sw.a[keep], sw.b[keep], o, u, w_lo, w_hi)
            near = inside & (rmin < (outer + g)[:, None])
            ref = float((rmax + g[:, None])[near].max()) if near.any() else 0.0
            got = ck.radial_need(sw.a, sw.b, o, u, lo - gap, hi + gap, w_lo, w_hi, g, outer)
            assert got == pytest.approx(ref, abs=1e-14)


@pytest.mark.parametrize("shrink", [1.0, 0.6])
def test_course_clearance_counts_every_contact(courses, shrink):
    """course_clearance skips mj_collision only where no contact is possible: its distance
    and contact count equal a loop that runs mj_collision at every feed of its grid, on a
    pipe course as made and with its bore narrowed into the reference body."""
    import dataclasses

    from cdslm_gym.courses import course_clearance
    from cdslm_gym.courses.sweeps import grid_feeds
    from cdslm_gym.sim import ModelIndex, Scene, build_model

    course = courses[1]
    pipe = course.scene.obstacles[0]
    scene = Scene(obstacles=(dataclasses.replace(pipe, inner_radius=pipe.inner_radius * shrink),))
    table = course.reference_table
    dist, contacts = course_clearance(course.path, scene, R, max_feed=course.max_feed,
                                      distmax=0.06, reference=table)
    m = build_model(R, scene)
    ix = ModelIndex.from_model(m, R, scene)
    d = mujoco.MjData(m)
    robot, world = set(ix.robot_geoms.tolist()), set(ix.world_geoms.tolist())
    best, n = 0.06, 0
    for f in grid_feeds(table, course.max_feed, 0.003):
        d.qpos[ix.feed_qpos] = f
        d.qpos[ix.joint_qpos] = table.follower.joint_angles(f)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        n += sum((int(a) in robot and int(b) in world) or (int(b) in robot and int(a) in world)
                 for a, b in d.contact.geom[:d.ncon])
        best = min(best, ix.min_distance(m, d, ix.robot_geoms, ix.world_geoms, best)[0])
    assert dist == pytest.approx(best, abs=1e-9)
    assert contacts == n
    assert (n > 0) == (shrink < 1.0)


def _sagged(table, max_feed, sag=0.06):
    """The reference configurations at the table's grid feeds with every even joint
    (theta_2, theta_4, ..) turned by ``sag`` rad where its section has left the guide tube:
    another body, near the reference, standing in for the physics' sag."""
    rows = np.flatnonzero(table.feeds <= max_feed)
    feeds = table.feeds[rows]
    angles = table.joint_angles[rows].copy()
    free = np.abs(angles).reshape(len(rows), -1, 2).max(axis=2) > 0  # bent sections only
    angles[:, 1::2] += sag * free
    return feeds, np.clip(angles, -R.joint_limit, R.joint_limit)


@pytest.mark.parametrize("kind", COURSE_KINDS)
def test_also_clear_configurations_are_designed_around_and_checked(kind):
    """also_clear: the same rng draws the same path; the obstacles then also keep
    ``clearance`` from the extra configurations (MuJoCo's distance on a fresh model), which
    the plain course does not; the course keeps them and its capsules cover them."""
    from cdslm_gym.courses import course_clearance

    seed = {"pipe": 5, "plates": 6, "forest": 7}[kind]
    calls = []

    def also_clear(path, table, max_feed):
        calls.append(max_feed)
        return _sagged(table, max_feed)

    plain = make_obstacle_course(np.random.default_rng(seed), kind=kind)
    both = make_obstacle_course(np.random.default_rng(seed), kind=kind, also_clear=also_clear)
    assert calls and plain.extra_configurations is None
    np.testing.assert_array_equal(both.path.vertices, plain.path.vertices)
    assert both.to_dict()["obstacles"] != plain.to_dict()["obstacles"]
    feeds, angles = both.extra_configurations
    extra = _sagged(both.reference_table, both.max_feed)
    np.testing.assert_array_equal(feeds, extra[0])
    np.testing.assert_array_equal(angles, extra[1])
    assert both.min_clearance >= both.clearance
    # MuJoCo on a fresh model, the extra configurations alone (a reference grid of one
    # feed, so that only they count), and the plain course: it would not clear them
    for course, clears in ((both, True), (plain, False)):
        sim = CDSLMSim(R, course.scene, water=None)
        m, d, ix = sim.model, sim.data, sim.index
        worst = 1.0
        for f, q in zip(feeds, angles, strict=True):
            d.qpos[ix.feed_qpos] = f
            d.qpos[ix.joint_qpos] = q
            mujoco.mj_kinematics(m, d)
            worst = min(worst, ix.min_distance(m, d, ix.robot_geoms, ix.world_geoms, 0.05)[0])
        assert (worst >= course.clearance) == clears, (kind, worst)
    dist, contacts = course_clearance(both.path, both.scene, R, max_feed=both.max_feed,
                                      reference=both.reference_table, extra=(feeds, angles))
    assert contacts == 0 and dist >= both.clearance
    caps = both.swept_capsules()
    assert [r for _, r in caps] == [R.disc_diameter / 2, R.link_diameter / 2] * 2
    assert caps[3][0].shape == (len(feeds) * R.n_sections, 2, 3)


def test_also_clear_failures_and_bad_values():
    """A ValueError from also_clear fails the draw (and is reported); a return value that
    is not (feeds (M,), angles (M, 2n)) within range raises at once, naming it."""
    def fails(path, table, max_feed):
        raise ValueError("no physics today")

    with pytest.raises(RuntimeError, match="no physics today"):
        make_obstacle_course(np.random.default_rng(0), kind="plates", also_clear=fails,
                             max_tries=2)
    good = np.zeros(3), np.zeros((3, R.n_joints))
    for bad, match in (((np.zeros(3), np.zeros((3, 5))), "shapes"),
                       (np.zeros(3), "must be a pair"),
                       ((np.array([0.0, -0.1, 0.2]), good[1]), "within"),
                       ((good[0], np.full((3, R.n_joints), np.nan)), "finite")):
        with pytest.raises(ValueError, match=match) as info:
            make_obstacle_course(np.random.default_rng(0), kind="forest",
                                 also_clear=lambda *a, v=bad: v)
        assert "also_clear" in str(info.value)
    from cdslm_gym.courses import course_clearance

    with pytest.raises(ValueError, match="extra"):
        course_clearance(bend_path(0.2, 0.4, 1.0, 0.5), Scene(), R, extra=(good[0], good[0]))
