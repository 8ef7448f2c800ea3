"""The batched MuJoCo-backend vector env (cdslm_gym.envs.vector_physics) against single
envs, step by step, to the bit."""

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.envs.vector import CheckedSyncVectorEnv, make_vector_env, sb3_vec_env
from cdslm_gym.envs.vector_physics import PhysicsVectorEnv


def _assert_same(a, b, where="info"):
    """Equal to the bit: arrays (object arrays element by element), dicts key by key."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert a.shape == b.shape, where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{where}[{i}]")
    elif a is None or b is None:
        assert a is b, where
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where, strict=True)


def _singles(n, env_id="cdslm_gym/TipFollow-v0", **kw):
    def single():
        return gym.make(env_id, **kw)
    return [single] * n


@pytest.mark.parametrize("kw", [
    {"max_feed": 0.12, "max_episode_steps": 400},  # terminated at the end: autoreset
    {"random_path": True, "max_feed": 0.12, "max_episode_steps": 30},  # truncated too
    {"action_mode": "full", "max_feed": 0.12, "max_episode_steps": 35},
    {"action_mode": "full", "random_path": True, "max_feed": 0.12, "max_episode_steps": 400},
    {"action_mode": "residual_terminal", "randomize": "default", "max_feed": 0.12,
     "max_episode_steps": 400},
    {"env_id": "cdslm_gym/TipFollow-v1", "random_path": True, "max_feed": 0.12},
], ids=["fixed-terminal", "random-terminal", "fixed-full", "random-full",
        "residual-randomized", "v1-tensioned"])
def test_batched_physics_equals_single_envs_to_the_bit(kw):
    """N = 4 arms, 200 steps of random actions (several episodes each, autoreset
    included): observations, rewards, episode ends and every info entry (final
    observations and infos too) equal to a SyncVectorEnv of the same single envs."""
    n = 4
    batched = PhysicsVectorEnv(_singles(n, **kw), nthread=2)
    serial = CheckedSyncVectorEnv(_singles(n, **kw),
                                  autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    _assert_same(batched.reset(seed=3), serial.reset(seed=3), "reset")
    rng = np.random.default_rng(0)
    dones = 0
    for t in range(200):
        a = rng.uniform(-1.0, 1.0, batched.action_space.shape)
        a[:, 0] = rng.uniform(0.3, 1.0, n)  # the feed goes on: episodes end
        got, want = batched.step(a), serial.step(a)
        _assert_same(got, want, f"step {t}")
        dones += int(np.sum(got[2] | got[3]))
    assert dones >= n
    batched.close()
    serial.close()


def test_make_vec_mujoco_is_the_batched_env_and_trains_with_sb3():
    from stable_baselines3 import PPO

    v = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, max_feed=0.05)
    assert isinstance(v, PhysicsVectorEnv)
    assert v.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    venv = sb3_vec_env(v)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1,
                policy_kwargs={"net_arch": [8]}, seed=0)
    model.learn(64)
    assert model.num_timesteps == 64
    venv.reset()
    done_infos = []
    for _ in range(20):  # 0.05 m at most 6 mm a step
        _, _, d, infos = venv.step(np.ones((2, 3), dtype=np.float32))
        done_infos += [inf for flag, inf in zip(d, infos, strict=True) if flag]
    assert len(done_infos) >= 2
    assert done_infos[0]["terminal_observation"].shape == (33,)
    venv.close()


def test_unbatched_options_warn_with_their_names():
    with pytest.warns(UserWarning, match=r"allow_retraction=True.*not batched"):
        v = make_vector_env(2, backend="kinematic", allow_retraction=True)
    assert type(v) is CheckedSyncVectorEnv
    with pytest.warns(UserWarning, match="render_mode='rgb_array'"):
        make_vector_env(1, render_mode="rgb_array").close()
    with pytest.raises(ValueError, match="nthread"):
        PhysicsVectorEnv(_singles(2), nthread=3)
