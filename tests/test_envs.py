import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cdslm_gym
from cdslm_gym.core.kinematics import key_points
from cdslm_gym.core.paths import helix_path, spiral_path
from cdslm_gym.envs import CDSLMEnv
from cdslm_gym.envs.baseline import YardstickPolicy, feed_limit
from cdslm_gym.tipfollow import follow_path

BACKENDS = ("kinematic", "mujoco")
TERMS = ("reward_tip", "reward_body", "reward_progress", "reward_collision", "reward_limit",
         "reward_ctrl")


def make(env_id="cdslm_gym/TipFollow-v0", **kw):
    return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", cdslm_gym.ENV_IDS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_gymnasium_and_sb3_check_env(env_id, backend):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(env_id, backend=backend)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_docstring_tables_match_the_spaces():
    doc = CDSLMEnv.__doc__
    env = make(backend="kinematic").unwrapped
    assert "Box(-1, 1, (3,), float32)" in doc and env.action_space.shape == (3,)
    m = re.search(r"\(18 \+ 3 \* n_lookahead,\)", doc)
    assert m and env.observation_space.shape == (18 + 3 * env.n_lookahead,)
    for name, sl in env.observation_structure.items():
        row = re.search(rf"\| {name} \| (\S+) \|", doc)
        assert row, name
        size = row.group(1).replace("n_lookahead", str(env.n_lookahead))
        assert eval(size, {}) == sl.stop - sl.start, name  # "2" or "3*5"
    for term in TERMS:
        assert term in doc
    import inspect

    params = inspect.signature(CDSLMEnv.__init__).parameters
    checked = 0
    # the defaults as "name=value" in prose and as "| name | value |" table rows
    pairs = re.findall(r"(\w+)=([\d.]+|True|False)\b", doc) + \
        re.findall(r"^\s*\| (\w+) \| ([\d.e-]+|True|False) \|", doc, re.M)
    for name, value in pairs:
        if name in params:
            expected = value == "True" if value in ("True", "False") else float(value)
            assert params[name].default == expected, name
            checked += 1
    assert checked >= 10

    params = inspect.signature(CDSLMEnv.__init__).parameters
    for name, value in re.findall(r"(\w+)=([\d.]+|True|False)", doc):
        if name in params:
            assert repr(params[name].default) == value or params[name].default == float(value) \
                if value not in ("True", "False") else str(params[name].default) == value, name


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_rollout(backend):
    def rollout():
        env = make(backend=backend)
        obs, _ = env.reset(seed=3)
        env.action_space.seed(3)
        out = [obs]
        for _ in range(30):
            obs, r, *_ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
        return out

    a, b = rollout(), rollout()
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("backend", BACKENDS)
def test_reward_is_the_sum_of_its_terms_and_obs_in_space(backend):
    env = make(backend=backend)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = []
    for _ in range(60):
        a = np.array([1.0, *rng.uniform(-0.3, 0.3, 2)], dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert r == pytest.approx(sum(info[t] for t in TERMS), abs=1e-12)
        for key in ("tip_error", "reference_tip_error", "progress", "collision", "clearance"):
            assert key in info
        seen.append(obs)
        if term or trunc:
            break
    seen = np.array(seen)
    s = env.unwrapped.observation_structure
    for name in ("terminal_angles", "feed", "progress", "lookahead", "tip_error"):
        assert np.ptp(seen[:, s[name]], axis=0).max() > 0, name


def test_a_diverged_physics_terminates_with_the_last_finite_state():
    """NaN in the physics: the step terminates with info["diverged"], the last finite
    observation and metrics, the reward still the sum of its terms; so does every step
    until reset, which recovers. With terminate_on_divergence=False it raises."""
    from cdslm_gym.sim import SimulationDiverged

    env = make(backend="mujoco")
    env.reset(seed=0)
    a = np.array([1.0, 0.1, -0.1], dtype=np.float32)
    for _ in range(3):
        last, *_ = env.step(a)
    env.unwrapped.sim.data.qvel[5] = np.nan
    obs, r, term, trunc, info = env.step(a)
    assert term and not trunc and info["diverged"] and not info["is_success"]
    assert np.all(np.isfinite(obs)) and np.array_equal(obs, last)
    assert np.isfinite(r) and r == pytest.approx(sum(info[t] for t in TERMS), abs=1e-12)
    assert info["reward_progress"] == 0.0
    with pytest.warns(UserWarning, match="already returned terminated = True"):
        again = env.step(a)  # the simulator refuses to go on: diverged again, until reset
    assert again[2] and again[4]["diverged"] and np.array_equal(again[0], last)
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs)) and not env.step(a)[4]["diverged"]
    strict = make(backend="mujoco", terminate_on_divergence=False)
    strict.reset(seed=0)
    strict.unwrapped.sim.data.qvel[5] = np.nan
    with pytest.raises(SimulationDiverged):
        strict.step(a)


@pytest.mark.parametrize("drive", ["pair", "ideal"])
def test_observation_slices_against_independent_computations(drive):
    """Kinematic backend: each vector slice is its world quantity rotated into the tip frame
    (lookahead from ``path.point_at``, the foot from the batched exact ``path.closest``, the
    reference tip from ``follow_path``), and the cable slack is rest minus hole-to-hole
    length (``kinematics.cable_lengths``) of the drive that holds the commanded angles."""
    from cdslm_gym.core.kinematics import cable_lengths

    env = make(backend="kinematic", drive=drive).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(4)
    s = env.observation_structure
    h = env.robot.disc_spacing
    ref = follow_path(env.path, env.robot, step=0.006, n_steps=40).key_points
    for k in range(40):
        obs, _, _, _, info = env.step(np.array([1.0, *rng.uniform(-0.4, 0.4, 2)]))
        rot = env.data.xmat[env.physics.tip_body].reshape(3, 3)
        tip = env.metrics.key_points[-1]
        # body deviation from the reference table's own interpolation (ReferenceTable.at)
        ref_kp, _ = env.reference.at(env.physics.feed)
        dev = np.linalg.norm(env.metrics.key_points[1:] - ref_kp[1:], axis=1)
        assert info["body_deviation"] == pytest.approx(dev.max(), abs=1e-12)
        assert env.metrics.mean_body_deviation == pytest.approx(dev.mean(), abs=1e-12)
        d, foot_arc = env.path.closest(tip)
        assert env.metrics.tip_error == pytest.approx(float(d), abs=1e-12)
        arcs = np.minimum(foot_arc + env.lookahead_spacing * np.arange(1, 6), env.path.length)
        look = (env.path.point_at(arcs) - tip) @ rot
        np.testing.assert_allclose(obs[s["lookahead"]], look.ravel(), atol=2e-6)
        np.testing.assert_allclose(obs[s["tip_error"]],
                                   rot.T @ (env.path.point_at(foot_arc) - tip), atol=2e-6)
        np.testing.assert_allclose(obs[s["reference_tip"]], rot.T @ (ref[k + 1, -1] - tip),
                                   atol=2e-6)
        t1, t2 = env.physics.q[-2:]
        lengths = cable_lengths(env.physics.q, env.robot)[-1]
        if drive == "ideal":
            slack = np.zeros(4)
        else:  # universal chain: the pulling cable of each pair exactly as long as its path
            d1 = np.sign(t1) * (h - (lengths[0] if t1 >= 0 else lengths[2]))
            d2 = np.sign(t2) * (h - (lengths[1] if t2 >= 0 else lengths[3]))
            slack = np.maximum(np.array([h - d1, h - d2, h + d1, h + d2]) - lengths, 0.0)
        np.testing.assert_allclose(obs[s["cable_slack"]], slack, atol=1e-9)
    if drive == "pair":  # the released cables do go slack: the check is not vacuous
        assert obs[s["cable_slack"]].max() > 1e-4


def test_physics_cable_slack_and_pulling_slack_from_the_data():
    """Physics backend: the observed cable slack is each terminal cable's actuator rest
    length less its tendon's length in MuJoCo's data (>= 0), and the limit reward charges
    the pulling cables' slack beyond the commanded geometry's (the pulling cable of each
    pair: 0 / 1 for a non-negative angle, 2 / 3 for a negative one) at 1 per mm."""
    env = make(backend="mujoco").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(6)
    s = env.observation_structure
    ix = env.sim.index
    act, ten = ix.cable_actuators[-1], ix.cable_tendons[-1]
    charged = 0
    for _ in range(60):
        obs, _, _, _, info = env.step(np.array([1.0, *rng.uniform(-1, 1, 2)]))
        slack = np.maximum(env.data.ctrl[act] - env.data.ten_length[ten], 0.0)
        np.testing.assert_allclose(obs[s["cable_slack"]], slack, rtol=0, atol=1e-7)
        t1, t2 = env.physics.q[-2:]
        geo = env.geometric_slack_many(np.array([t1]), np.array([t2]))[0]
        pull = [0 if t1 >= 0 else 2, 1 if t2 >= 0 else 3]
        pulling = float(np.sum(np.maximum(slack[pull] - geo[pull], 0.0)))
        want = -env.weights["limit"] * (info["limit_clipped"] + pulling / 1e-3)
        assert info["reward_limit"] == pytest.approx(want, abs=1e-12)
        charged += pulling > 0
    assert charged > 0  # the pulling cables do lose tension: the check is not vacuous


def test_follow_the_leader_for_any_terminal_commands():
    """With the feed at full step (25 steps per section), K_j now is where K_(j+1) was 25
    steps ago, whatever the agent did with the terminal section."""
    env = make(backend="kinematic", max_feed=1.05, path=helix_path(turns=2.0)).unwrapped
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    history = []
    for _ in range(150):
        env.step(np.array([1.0, *rng.uniform(-1, 1, 2)]))
        history.append(key_points(env.physics.q, env.robot, feed=env.physics.feed))
    w = 25
    for k in range(w, len(history)):
        np.testing.assert_allclose(history[k][:-1], history[k - w][1:], atol=1e-9)


def test_retraction_replays_backwards():
    env = make(backend="kinematic", allow_retraction=True).unwrapped
    env.reset(seed=0)
    pol = YardstickPolicy(env)
    for _ in range(60):
        env.step(pol.action(env))
    f0 = env.physics.feed
    for _ in range(10):
        env.step(np.array([-1.0, 0.0, 0.0]))
    assert env.physics.feed == pytest.approx(f0 - 0.06)
    # the body behind the terminal section is exactly where it was at this feed
    kp = key_points(env.physics.q, env.robot, feed=env.physics.feed)
    ref = follow_path(env.path, env.robot, step=0.006, n_steps=50).key_points[-1]
    np.testing.assert_allclose(kp[:-1], ref[:-1], atol=1e-9)


def test_baseline_reproduces_the_core_in_the_kinematic_backend():
    env = make(backend="kinematic")
    pol = YardstickPolicy(env, method="exact")
    obs, info = env.reset(seed=0)
    errs = [info["tip_error"]]
    while True:
        obs, r, term, trunc, info = env.step(pol.predict(obs)[0])
        errs.append(info["tip_error"])
        if term or trunc:
            break
    core = follow_path(spiral_path(), step=0.006, n_steps=125)
    assert info["is_success"] and len(errs) == 126
    np.testing.assert_allclose(errs, core.tip_error, atol=1e-11)


def test_bad_actions():
    env = make(backend="kinematic")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4, dtype=np.float32))
    _, _, _, _, info = env.step(np.array([2.0, -3.0, 0.5], dtype=np.float32))
    assert info["action_clipped"] == 2


def _reference_command(env, a, feed0, q_prev, record):
    """The env's action mapping as its docstring states it, written out independently of
    the compiled step: clip, feed, commanded joints held at the limit, and the body
    (replayed from ``record``, a FeedRecord written here, or the 2n joints with the
    sections in the guide tube straight). -> (feed, q (2n,), clipped, limit hits)."""
    r = env.robot
    clipped = int(np.count_nonzero(np.abs(a) > 1.0))
    a = np.clip(a, -1.0, 1.0)
    df = a[0] * env.feed_step if env.allow_retraction else (a[0] + 1.0) / 2 * env.feed_step
    feed = float(np.clip(feed0 + df, 0.0, env.max_feed))
    terminal = env.action_mode == "terminal"
    moved = (q_prev[-2:] if terminal else q_prev) + a[1:] * env.max_joint_step
    hits = int(np.count_nonzero(np.abs(moved) > r.joint_limit))
    moved = np.clip(moved, -r.joint_limit, r.joint_limit)
    if terminal:
        record.write(feed, moved)
        q = record.replay(feed, guide_tolerance=1e-12)
    else:
        from cdslm_gym.sim.robot_spec import PORT_TOLERANCE

        q = moved.copy()
        for k in range(r.n_sections):  # joint centre K_k at x = feed - (n - k) L, free
            # once within PORT_TOLERANCE of the guide exit x = -L
            if feed - (r.n_sections - 1 - k) * r.link_length <= -PORT_TOLERANCE:
                q[2 * k:2 * k + 2] = 0.0
    return feed, q, clipped, hits


@settings(max_examples=25, deadline=None)
@given(mode=st.sampled_from(["terminal", "full"]), retraction=st.booleans(),
       seed=st.integers(0, 2**16), scale=st.floats(0.2, 1.6))
def test_action_mapping_matches_its_statement(mode, retraction, seed, scale):
    """Any action sequence (in and out of [-1, 1], retracting or not, terminal or all 2n
    joints): the feed, the 2n joint angles, the clipped and limit-hit counts of every step
    are those of the mapping as stated, computed independently; a non-finite action
    raises and changes nothing."""
    from cdslm_gym.tipfollow import FeedRecord

    env = make(backend="kinematic", action_mode=mode, allow_retraction=retraction).unwrapped
    env.reset(seed=0)
    record = FeedRecord(env.robot)
    rng = np.random.default_rng(seed)
    feed, q = 0.0, np.zeros(env.robot.n_joints)
    for k in range(60):
        a = rng.uniform(-scale, scale, env.action_space.shape)
        if not retraction and k % 3:
            a[0] = abs(a[0])  # mostly forward, to leave the guide tube
        if k == 30:
            bad = a.copy()
            bad[-1] = np.nan
            with pytest.raises(ValueError, match="finite"):
                env.step(bad.astype(np.float32))
            assert env.physics.feed == feed and np.array_equal(env.physics.q, q)
        a32 = a.astype(np.float32)
        _, _, _, _, info = env.step(a32)
        feed, q, clipped, hits = _reference_command(env, a32.astype(np.float64), feed, q,
                                                    record)
        assert env.physics.feed == pytest.approx(feed, abs=1e-15)
        np.testing.assert_allclose(env.physics.q, q, rtol=0, atol=1e-15)
        assert (info["action_clipped"], info["limit_clipped"]) == (clipped, hits)
        assert info["feed"] == env.physics.feed
    if mode == "terminal":
        np.testing.assert_array_equal(env.record.feeds, record.feeds)


@pytest.mark.parametrize("kwargs,match", [
    (dict(backend="bullet"), "backend"),
    (dict(action_mode="half"), "action_mode"),
    (dict(feed_step=0.0), "feed_step"),
    (dict(max_feed=2.0), "max_feed"),
    pytest.param(dict(render_mode="ascii"), "render_mode", marks=pytest.mark.filterwarnings(
        "ignore:.*render_mode='ascii' that is not in the possible")),  # gym.make's, before ours
])
def test_bad_kwargs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_full_action_mode():
    env = make(backend="kinematic", action_mode="full")
    assert env.action_space.shape == (15,)
    env.reset(seed=0)
    obs, r, *_ = env.step(np.zeros(15, dtype=np.float32))
    assert np.isfinite(r)


@pytest.mark.parametrize("backend", BACKENDS)
def test_render_rgb_array_not_blank(backend):
    env = make(backend=backend, render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([1.0, 0.2, 0.1], dtype=np.float32))
    frame = env.render()
    assert frame.shape == (96, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0
    env.close()


def test_pickle_and_vector_envs():
    env = make(backend="kinematic")
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    o1, _ = clone.reset(seed=4)
    o2, _ = env.reset(seed=4)
    np.testing.assert_array_equal(o1, o2)
    venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, vectorization_mode="async",
                        backend="kinematic")
    obs, _ = venv.reset(seed=0)
    obs, r, *_ = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert obs.shape == (2, 33) and r.shape == (2,)
    venv.close()


def test_sb3_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes each worker process import cdslm_gym (which registers the ids)
    venv = make_vec_env("cdslm_gym:cdslm_gym/TipFollow-v0", n_envs=2, vec_env_cls=SubprocVecEnv,
                        env_kwargs={"backend": "kinematic"})
    obs = venv.reset()
    obs, r, done, info = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert obs.shape == (2, 33) and "tip_error" in info[0]
    venv.close()


def test_configs_load_and_make():
    from pathlib import Path

    from cdslm_gym.tools.config import load_env_config

    files = sorted(Path(__file__).parent.parent.joinpath("configs").glob("*.yaml"))
    env_files = [f for f in files if "env_id" in f.read_text()]
    assert len(env_files) >= 4
    for f in env_files:
        cfg = load_env_config(f)
        assert cfg.env_id in cdslm_gym.envs.ALL_ENV_IDS
    env = load_env_config(env_files[-1]).make()
    env.reset(seed=0)
    env.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_after_an_episode_gives_a_fresh_envs_data(backend):
    """An env reset after steps (its model's saved start state restored) holds the same
    MuJoCo data as a fresh env's first reset, and the same observation."""
    used = make(backend=backend).unwrapped
    used.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(30):
        used.step(rng.uniform(-1, 1, 3))
    obs_used, _ = used.reset(seed=0)
    fresh = make(backend=backend).unwrapped
    obs_fresh, _ = fresh.reset(seed=0)
    np.testing.assert_array_equal(obs_used, obs_fresh)
    for k in ("time", "qpos", "qvel", "qacc", "act", "ctrl", "qacc_warmstart", "xpos",
              "site_xpos", "geom_xpos", "ten_length", "actuator_force"):
        np.testing.assert_array_equal(getattr(used.data, k), getattr(fresh.data, k),
                                      err_msg=k)


@pytest.mark.parametrize("backend", BACKENDS)
def test_baseline_never_collides_on_obstacle_courses(backend):
    """The exact baseline completes 20 generated courses (all kinds) without a contact, in
    both backends: the courses are designed around the physics' body too."""
    env = make("cdslm_gym/ObstacleCourse-v0", backend=backend)
    pol = YardstickPolicy(env)
    kinds = set()
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        kinds.add(env.unwrapped.course.kind)
        min_clear = info["clearance"]
        while True:
            obs, r, term, trunc, info = env.step(pol.predict(obs)[0])
            min_clear = min(min_clear, info["clearance"])
            assert not info["collision"], (seed, info["feed"])
            if term or trunc:
                break
        assert term and info["feed"] == env.unwrapped.max_feed, seed
        if backend == "kinematic":  # in the physics the sag leaves the tip off the path
            assert info["is_success"], seed
        assert min_clear >= 0.0099, (seed, min_clear)
    assert kinds == {"pipe", "plates", "forest"}


def test_obstacle_course_physics_design():
    """course_physics: the course keeps the baseline's physics states, the baseline on the
    course with its obstacles passes through exactly those states (no obstacle comes near
    enough for a contact), and both backends get the same course; course_physics=False
    gives the course of the kinematic reference alone, on the same path."""
    from cdslm_gym.courses import make_obstacle_course

    env = make("cdslm_gym/ObstacleCourse-v0", backend="mujoco").unwrapped
    kin = make("cdslm_gym/ObstacleCourse-v0", backend="kinematic").unwrapped
    plain = make("cdslm_gym/ObstacleCourse-v0", backend="mujoco", course_physics=False).unwrapped
    pol = YardstickPolicy(env)
    for seed in (3, 4):
        env.reset(seed=seed)
        kin.reset(seed=seed)
        plain.reset(seed=seed)
        assert kin.course.to_dict() == env.course.to_dict()
        assert plain.course.extra_configurations is None
        assert plain.course.to_dict() == make_obstacle_course(
            np.random.default_rng(seed), robot=env.robot).to_dict()
        np.testing.assert_array_equal(plain.path.vertices, env.path.vertices)
        assert plain.course.to_dict()["obstacles"] != env.course.to_dict()["obstacles"]
        sim = env.sim
        states = [sim.data.qpos.copy()]
        sim.trajectory = states
        while not env.step(pol.action(env))[2]:
            pass
        sim.trajectory = None
        feeds, angles = env.course.extra_configurations
        q = np.array(states)
        np.testing.assert_array_equal(q[:, sim.index.feed_qpos], feeds)
        np.testing.assert_array_equal(q[:, sim.index.joint_qpos], angles)
        assert feeds[-1] == pytest.approx(env.max_feed, abs=5e-3)  # the slide lags a little
    with pytest.raises(TypeError, match="course_physics"):
        make("cdslm_gym/ObstacleCourse-v0", course_physics="yes")


@pytest.mark.parametrize("env_id", cdslm_gym.ENV_IDS)
def test_reference_tip_errors_are_exact_distances(env_id):
    """The reference's tip errors (from the local search at each tip's own arc) equal the
    exact batched Path.distance."""
    env = make(env_id, backend="kinematic").unwrapped
    for seed in range(2):
        env.reset(seed=seed)
        ref = env.reference
        np.testing.assert_allclose(ref.tip_errors, env.path.distance(ref.key_points[:, -1]),
                                   rtol=0, atol=1e-10)


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_free_water_keeps_its_one_model_across_resets(backend):
    """TipFollow's world has no scene (None): every reset, fixed or random path, steps the
    model built at the first one (none is compiled again)."""
    for kw in ({}, {"random_path": True}):
        env = make("cdslm_gym/TipFollow-v1", backend=backend, **kw).unwrapped
        env.reset(seed=0)
        sim = env.sim
        for _ in range(3):
            env.step(env.action_space.sample())
            env.reset()
            assert env.sim is sim
        env.close()


def test_obstacle_course_pool_reuses_its_courses_and_models():
    """num_courses: every reset is one of course start..start+N-1, course k is
    make_obstacle_course(default_rng(k)) whatever the env, and a course seen again comes
    with the model built for it."""
    from cdslm_gym.courses import make_obstacle_course

    env = make("cdslm_gym/ObstacleCourse-v0", backend="kinematic", num_courses=2,
               start_course=7).unwrapped
    seen, sims = set(), {}
    env.reset(seed=0)
    for _ in range(8):
        k = env.course_index
        assert k in (7, 8)
        seen.add(k)
        assert sims.setdefault(k, env.sim) is env.sim
        env.step(np.array([1.0, 0.0, 0.0]))
        env.reset()
    assert seen == {7, 8}
    fresh = make_obstacle_course(np.random.default_rng(8), robot=env.robot,
                                 also_clear=env.baseline_states)
    assert env.courses[8].to_dict() == fresh.to_dict()
    with pytest.raises(ValueError, match="num_courses"):
        make("cdslm_gym/ObstacleCourse-v0", num_courses=0)


def test_obstacle_course_seeding_gives_the_same_scene():
    a = make("cdslm_gym/ObstacleCourse-v0", backend="kinematic").unwrapped
    b = make("cdslm_gym/ObstacleCourse-v0", backend="kinematic").unwrapped
    a.reset(seed=11)
    b.reset(seed=11)
    assert a.course.to_dict() == b.course.to_dict()
    a.reset(seed=12)
    assert a.course.to_dict() != b.course.to_dict()


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = make(backend="kinematic", render_mode="rgb_array", width=64, height=64, max_feed=0.06)
    folder = tmp_path / "videos"  # not there yet: RecordVideo warns on an existing folder
    env = RecordVideo(env, str(folder), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.array([1.0, 0.0, 0.0], dtype=np.float32))
        done = term or trunc
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_obstacle_course_env_reuses_the_course_reference():
    """ObstacleCourse's reward reference is the course's own table (no second follower),
    the same as the one the env would build, and the observed clearance is the MuJoCo
    distance of the old search."""
    from cdslm_gym.tipfollow import ReferenceTable

    env = make("cdslm_gym/ObstacleCourse-v0", backend="kinematic").unwrapped
    env.reset(seed=3)
    assert env.reference is env.course.reference_table
    fresh = ReferenceTable(env.path, env.robot, max_feed=min(env.course.max_feed,
                                                             feed_limit(env.path, env.robot)))
    np.testing.assert_allclose(env.reference.key_points, fresh.key_points, rtol=0, atol=1e-12)
    assert env.max_feed == fresh.max_feed
    ix, cap = env.sim.index, env.clearance_radius
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, r, term, trunc, info = env.step(np.r_[1.0, rng.uniform(-0.3, 0.3, 2)])
        old = ix.min_distance(env.sim.model, env.sim.data, ix.robot_geoms, ix.world_geoms,
                              cap)[0]
        assert info["clearance"] == pytest.approx(min(old, cap), abs=1e-9)
        if term or trunc:
            break
