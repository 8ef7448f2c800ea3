"""The batched kinematic TipFollow (cdslm_gym.envs.vector) against single envs, step by step."""

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.core.paths import PolylinePath, SplinePath, spiral_path
from cdslm_gym.envs.vector import TipFollowVectorEnv, make_vector_env, sb3_vec_env

KEYS = ("tip_error", "reference_tip_error", "progress", "feed", "body_deviation", "clearance",
        "action_clipped", "limit_clipped", "is_success", "reward_tip", "reward_body",
        "reward_progress", "reward_limit", "reward_ctrl")


def _singles(n, **kw):
    return [gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", **kw) for _ in range(n)]


@pytest.mark.parametrize("kw", [
    {"max_feed": 0.75, "max_episode_steps": 400},  # long episodes: the record grows past 64
    {"max_feed": 0.1, "max_episode_steps": 400},  # terminated at the end: autoreset
    {"max_feed": 0.75, "max_episode_steps": 23},  # truncated: autoreset
    {"max_feed": 0.3, "max_episode_steps": 400, "path": spiral_path(1.2),
     "command_chain": "paper"},
    # random paths: arm i's path from its own seed (seed + i), a new one at each autoreset
    {"random_path": True, "max_feed": 0.1, "max_episode_steps": 400},
    {"random_path": True, "max_feed": None, "max_episode_steps": 37},
    # a set of 3 paths, 2 kept in memory: the arms share it, paths are drawn again
    {"random_path": True, "max_feed": 0.1, "max_episode_steps": 400, "num_paths": 3,
     "path_memory": 2},
], ids=["long", "terminated", "truncated", "paper-chain", "random-terminated",
        "random-truncated", "path-set"])
def test_batched_steps_equal_single_envs(kw):
    """Same actions, same everything: observations, rewards, episode ends, every info key,
    the final observation of a finished episode and the fresh one after it; with random
    paths each arm's path is the one a single env draws from the same seed (and, after
    an autoreset, from the same generator)."""
    n = 5
    kw = dict(kw)
    steps = kw.pop("max_episode_steps")
    venv = TipFollowVectorEnv(n, max_episode_steps=steps, **kw)
    singles = _singles(n, max_episode_steps=steps, **kw)
    obs, _ = venv.reset(seed=7)
    # seeded as Gymnasium's SyncVectorEnv seeds its envs: seed + i (a fixed path ignores it)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=7 + i)[0])
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(150):
        a = rng.uniform(-1.2, 1.2, (n, 3)).astype(np.float32)  # some out of range: clipped
        a[:, 1:] *= 0.4
        a[0, 0] = 1.0  # env 0 at full feed, the others at random feeds
        obs, rew, term, trunc, info = venv.step(a)
        assert venv.observation_space.contains(obs)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(a[i])
            assert (term[i], trunc[i]) == (te, tr)
            assert rew[i] == pytest.approx(r, abs=1e-12)
            src = info["final_info"] if te or tr else info
            for key in KEYS + (("path_index",) if "num_paths" in kw else ()):
                assert src[key][i] == pytest.approx(inf[key], abs=1e-12), key
            np.testing.assert_allclose(src["tip_position"][i], inf["tip_position"], atol=1e-12)
            if te or tr:
                finished += 1
                assert info["_final_obs"][i]
                np.testing.assert_allclose(info["final_obs"][i], o, atol=1e-6)
                o, _ = env.reset()
            np.testing.assert_allclose(obs[i], o, atol=1e-6)
            if kw.get("random_path"):
                assert venv._arms[i].path is not None
                np.testing.assert_array_equal(venv._arms[i].path.vertices,
                                              env.unwrapped.path.vertices)
    if kw["max_feed"] is None or kw["max_feed"] < 0.75 or steps < 400:
        assert finished >= n


def test_make_vec_routes_by_backend():
    v = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=3, backend="kinematic")
    assert isinstance(v.unwrapped, TipFollowVectorEnv)
    assert v.unwrapped.max_episode_steps == 400 and v.unwrapped.max_feed == 0.75
    s = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2)  # mujoco: single envs, synced
    assert isinstance(s, gym.vector.SyncVectorEnv)
    assert s.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = s.reset(seed=0)
    assert obs.shape == (2, 33)
    with pytest.warns(UserWarning, match="allow_retraction=True is not batched"):
        unbatched = make_vector_env(2, backend="kinematic", allow_retraction=True)
    assert isinstance(unbatched, gym.vector.SyncVectorEnv)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # batched: no fallback, no warning
        r = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                         random_path=True)
    assert isinstance(r.unwrapped, TipFollowVectorEnv) and r.unwrapped.random_path
    assert r.unwrapped.max_feed is None  # each arm's own
    r.close()
    s.close()


@pytest.mark.parametrize("kw, match", [
    ({"backend": "mujoco"}, "backend"), ({"action_mode": "full"}, "action_mode"),
    ({"allow_retraction": True}, "allow_retraction"),
])
def test_unbatched_options_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        TipFollowVectorEnv(2, **kw)
    with pytest.raises(ValueError, match="num_envs"):
        TipFollowVectorEnv(0)


def test_bad_actions_raise_before_any_work():
    v = TipFollowVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        v.step(np.zeros((2, 3)))
    v.reset(seed=0)
    feed = v._feed.copy()
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((3, 3)))
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="env 1"):
        v.step(bad)
    np.testing.assert_array_equal(v._feed, feed)


@pytest.mark.parametrize("path", [
    spiral_path(), SplinePath([[0, 0, 0], [0.1, 0.05, 0], [0.2, -0.05, 0.05], [0.35, 0, 0.1]]),
    PolylinePath([[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0], [0.4, 0.3, 0.2]])],
    ids=lambda p: p.name)
def test_closest_near_many_equals_the_scalar_search(path):
    """Near points (Newton), far points (window, KD-tree) and corners (no Newton)."""
    rng = np.random.default_rng(5)
    for scale in (0.003, 0.05, 0.3):
        s = rng.uniform(0.0, path.length, 200)
        pts = path.point_at(s) + rng.normal(scale=scale, size=(200, 3))
        hints = np.clip(s + rng.uniform(-0.01, 0.01, 200), 0.0, path.length)
        d, a = path.closest_near_many(pts, hints)
        ref = np.array([path.closest_near(p, h) for p, h in zip(pts, hints, strict=True)])
        np.testing.assert_allclose(d, ref[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a, ref[:, 1], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        path.closest_near_many(np.zeros((3, 2)), np.zeros(3))


def test_sb3_ppo_trains_on_the_batched_env():
    from stable_baselines3 import PPO

    venv = sb3_vec_env(TipFollowVectorEnv(4, max_feed=0.05, max_episode_steps=400))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1,
                policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(128)
    assert model.num_timesteps == 128
    venv.reset()
    done_infos = []
    for _ in range(20):  # 0.05 m at most 6 mm a step: every env finishes within 20 steps
        _, _, dones, infos = venv.step(np.ones((4, 3), dtype=np.float32))
        done_infos += [inf for d, inf in zip(dones, infos, strict=True) if d]
    assert len(done_infos) >= 4
    for inf in done_infos:
        assert inf["terminal_observation"].shape == (33,)
        assert inf["TimeLimit.truncated"] is False and inf["is_success"] in (True, False)
