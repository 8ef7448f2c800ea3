"""TipFollow's set of random paths (num_paths): path k is the random smooth path of seed k,
drawn once and kept with its reference; an episode on it is the episode on that path
given as a fixed path, to the bit."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.courses import random_smooth_path
from cdslm_gym.envs.suites import RESERVED_SEED_START
from cdslm_gym.envs.tasks.tip_follow import path_set
from cdslm_gym.tipfollow import TipFollower


def _rollout(env, seed, steps=25):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = [obs]
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        a[0] = 1.0
        obs, r, term, trunc, inf = env.step(a)
        out += [obs, np.array([r, inf["tip_error"], inf["reference_tip_error"]])]
        if term or trunc:
            break
    return info, out


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_an_episode_on_set_path_k_is_the_episode_on_that_path(backend):
    env = gym.make("cdslm_gym/TipFollow-v1", backend=backend, random_path=True, num_paths=4,
                   start_path=20)
    info, got = _rollout(env, seed=3)
    k = info["path_index"]
    assert k in range(20, 24) and env.unwrapped.path_index == k
    robot = RobotConfig()
    path = random_smooth_path(np.random.default_rng(k), robot=robot)
    np.testing.assert_array_equal(env.unwrapped.path.vertices, path.vertices)
    fixed = gym.make("cdslm_gym/TipFollow-v1", backend=backend, path=path)
    _, want = _rollout(fixed, seed=3)
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_set_draws_from_the_env_generator_and_is_shared():
    kw = dict(backend="kinematic", random_path=True, num_paths=5)
    a, b = (gym.make("cdslm_gym/TipFollow-v0", **kw) for _ in range(2))
    seen_a = [a.reset(seed=0)[1]["path_index"]] + [a.reset()[1]["path_index"]
                                                   for _ in range(11)]
    seen_b = [b.reset(seed=0)[1]["path_index"]] + [b.reset()[1]["path_index"]
                                                   for _ in range(11)]
    assert seen_a == seen_b and set(seen_a) <= set(range(5)) and len(set(seen_a)) > 1
    assert a.unwrapped.task.paths is b.unwrapped.task.paths  # one set per process
    # a path met again is the same object: no second tip-following
    first = {}
    for _ in range(10):
        _, info = a.reset()
        k = info["path_index"]
        assert first.setdefault(k, a.unwrapped.path) is a.unwrapped.path


def test_path_memory_keeps_the_last_used_and_draws_the_rest_again():
    s = path_set(RobotConfig(), 0.6, 5e-4, 2)  # max feed 0.6: a set of this test's own
    p0, r0 = s.world(900_000)
    s.world(900_001)
    assert s.world(900_000)[0] is p0  # used again: now the most recent
    s.world(900_002)  # lets 900_001 go, the least recently used
    assert len(s) == 2 and s.built == 3
    assert s.world(900_000)[0] is p0
    s.world(900_001)  # drawn again: lets 900_002 go
    s.world(900_002)  # drawn again: lets 900_000 go
    assert s.built == 5
    q0, rq = s.world(900_000)  # the same path, drawn again
    assert s.built == 6 and q0 is not p0
    np.testing.assert_array_equal(p0.vertices, q0.vertices)
    np.testing.assert_array_equal(r0.joint_angles, rq.joint_angles)


def test_ensure_paths_draws_the_whole_set_once():
    env = gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", random_path=True,
                   num_paths=3, start_path=500)
    task = env.unwrapped.task
    assert list(task.path_indices) == [500, 501, 502]
    task.ensure_paths()
    assert task.ensure_paths() == 0


def test_pickles_with_its_set():
    env = gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", random_path=True,
                   num_paths=2, start_path=7).unwrapped
    clone = pickle.loads(pickle.dumps(env))
    assert (clone.task.num_paths, clone.task.start_path) == (2, 7)


@pytest.mark.parametrize("kw, match", [
    ({"num_paths": 3}, "needs random_path=True"),
    ({"random_path": True, "num_paths": 0}, "num_paths"),
    ({"random_path": True, "start_path": 5}, "no effect without a path set"),
    ({"random_path": True, "path_memory": 5}, "no effect without a path set"),
    ({"random_path": True, "num_paths": 10, "start_path": RESERVED_SEED_START - 5},
     "reserved for evaluation"),
    ({"random_path": True, "num_paths": 10, "path_memory": 0}, "path_memory"),
    ({"path_options": {"max_heading": 1.3}}, "needs random_path=True"),
    ({"random_path": True, "path_options": {"heading": 1.3}}, "unknown names"),
    ({"random_path": True, "path_options": {"max_heading": 1.6}}, "max_heading"),
    ({"random_path": True, "path_options": {"max_turn": 0.0}}, "max_turn"),
    ({"random_path": True, "path_options": {"length": 0.5}}, "length"),
    ({"random_path": True, "path_options": {"max_joint_angle": 1.2}}, "max_joint_angle"),
])
def test_bad_path_set_arguments_raise_before_any_work(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", **kw)


_WIDE = {"max_initial_angle": 1.0, "max_heading": 1.4, "max_turn": 0.7}


def _max_heading(path) -> float:
    d = np.diff(path.vertices, axis=0)
    return float(np.max(np.arccos(d[:, 0] / np.linalg.norm(d, axis=1))))


@pytest.mark.parametrize("num_paths", [None, 6])
def test_path_options_shape_the_random_paths_fresh_or_from_a_set(num_paths):
    """The env's paths are ``random_smooth_path(rng, **path_options)``: a fresh path the
    draw of the reset seed's generator, a set's path k the draw of ``default_rng(k)``; the
    wide options give paths that leave the default 70 deg envelope, which no default path
    does, and a set of another shape is another set."""
    kw = dict(backend="kinematic", random_path=True, num_paths=num_paths)
    env = gym.make("cdslm_gym/TipFollow-v1", path_options=_WIDE, **kw)
    plain = gym.make("cdslm_gym/TipFollow-v1", **kw)
    wide_headings, plain_headings = [], []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        plain.reset(seed=seed)
        k = seed if num_paths is None else info["path_index"]
        want = random_smooth_path(np.random.default_rng(k), **_WIDE)
        np.testing.assert_array_equal(env.unwrapped.path.vertices, want.vertices)
        wide_headings.append(_max_heading(env.unwrapped.path))
        plain_headings.append(_max_heading(plain.unwrapped.path))
    seventy = np.radians(70.0)
    assert max(wide_headings) > seventy >= max(plain_headings)
    if num_paths is not None:
        assert env.unwrapped.task.paths is not plain.unwrapped.task.paths
        assert env.unwrapped.task.paths.options == _WIDE


def test_the_suite_keeps_its_own_path_shape():
    """A run trained with ``path_options`` evaluates the held-out random cases on the
    default shape: the case turns the options off."""
    from cdslm_gym.envs.suites import SUITES

    (c,) = [c for c in SUITES["heldout"] if c.name == "random-10000100"]
    trained = {"backend": "kinematic", "random_path": True, "path_options": _WIDE}
    env = gym.make(c.env_id, **{**trained, **c.overrides()})
    env.reset(seed=c.seed)
    want = random_smooth_path(np.random.default_rng(c.seed))
    np.testing.assert_array_equal(env.unwrapped.path.vertices, want.vertices)


def test_a_path_whose_far_end_breaks_the_joint_limits_serves_its_episode():
    """Path 348 of the wide shape is followable within 50 deg up to the episode's max
    feed (its check) but would bend joint 13 past 60 deg at feed 0.91 m, beyond it: its
    reference is built to the max feed, the far end never asked."""
    from cdslm_gym.envs.baseline import feed_limit

    robot = RobotConfig()
    path = random_smooth_path(np.random.default_rng(348), robot=robot, **_WIDE)
    assert feed_limit(path, robot, 0.7875) == 0.7875
    with pytest.raises(ValueError, match="joint limits"):
        TipFollower(path, robot).solve(0.9105)
    ps = path_set(robot, 0.7875, 2.5e-4, 4, _WIDE)
    _, reference = ps.world(348)
    assert reference.max_feed == 0.7875
