"""The iterative-learning-control teacher (cdslm_gym.envs.teacher): its first run is the
residual base to the bit, its demonstration replays to its own figure, and its update
takes the tip's error down on a training path of the -v1 physics."""

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.envs.teacher import ILCTeacher

TIP = "cdslm_gym/TipFollow-v1"
RESIDUAL = dict(random_path=True, num_paths=20, action_mode="residual_full",
                residual_scale=0.01, observe_body=True, residual_base="retimed")


@pytest.fixture(scope="module")
def env():
    return gym.make(TIP, **RESIDUAL)


def replay(env, seed, actions):
    env.reset(seed=seed)
    tips = []
    for a in actions:
        *_, info = env.step(a)
        tips.append(info["tip_error"])
    return float(np.sqrt(np.mean(np.square(tips))))


def base_rmse(env, seed):
    env.reset(seed=seed)
    tips, done = [], False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        tips.append(info["tip_error"])
        done = term or trunc
    return float(np.sqrt(np.mean(np.square(tips))))


def test_the_update_halves_the_peers_error_on_a_training_path(env):
    demo = ILCTeacher(env, iterations=8).teach(2)
    # the first run is the retimed peer (the residual base, a zero correction), to the bit
    assert demo.rmse[0] == base_rmse(env, 2)
    # measured: 0.221 -> 0.069 mm at the eighth run (0.31x); every run better than the last
    assert demo.rmse[demo.best] < 0.5 * demo.rmse[0]
    assert np.all(np.diff(demo.rmse) < 0)
    assert demo.best > 0 and not demo.collision
    assert demo.rmse[demo.best] == min(demo.rmse)


def test_the_demonstration_replays_to_its_figure(env):
    demo = ILCTeacher(env, iterations=3).teach(1)
    t = len(demo.actions)
    assert demo.observations.shape == (t, env.observation_space.shape[0])
    assert demo.actions.shape == (t, env.action_space.shape[0])
    assert np.all(demo.actions[:, 0] == 0.0)  # the feed is left to the base
    assert np.abs(demo.actions).max() <= 1.0
    assert replay(env, 1, demo.actions) == demo.rmse[demo.best]
    assert demo.env_steps == 3 * t  # three runs of one path, all to its end


def test_an_initial_policy_starts_the_table(env):
    zero = ILCTeacher(env, iterations=1).teach(0, initial=lambda obs: np.zeros(15))
    assert zero.rmse[0] == base_rmse(env, 0)
    push = ILCTeacher(env, iterations=1).teach(0, initial=lambda obs: np.full(15, 0.5))
    assert np.all(push.actions[:, 1:] == 0.5) and np.all(push.actions[:, 0] == 0.0)
    assert push.rmse[0] != zero.rmse[0]


def test_a_rollout_is_the_policys_own_run(env):
    """rollout(seed, predict): the closed-loop run teach() starts from (its first figure),
    the feed's entry held at 0 whatever the policy says."""
    teacher = ILCTeacher(env, iterations=1)
    push = teacher.teach(0, initial=lambda obs: np.full(15, 0.5))
    tips, collision = teacher.rollout(0, lambda obs: np.full(15, 0.5))
    assert not collision and len(tips) == len(push.actions)
    assert float(np.sqrt(np.mean(tips ** 2))) == push.rmse[0]
    with pytest.raises(ValueError, match="seed"):
        teacher.rollout(-1, lambda obs: np.zeros(15))


def test_the_teacher_refuses_what_it_cannot_teach(env):
    with pytest.raises(ValueError, match="action_mode='residual_full'"):
        ILCTeacher(gym.make(TIP, action_mode="full"))
    with pytest.raises(ValueError, match="backend='mujoco'"):
        ILCTeacher(gym.make(TIP, **{**RESIDUAL, "backend": "kinematic"}))
    with pytest.raises(ValueError, match="iterations"):
        ILCTeacher(env, iterations=0)
    with pytest.raises(ValueError, match="gain"):
        ILCTeacher(env, gain=0.0)
    with pytest.raises(ValueError, match="seed"):
        ILCTeacher(env).teach(-1)
