"""The env's layers: argument groups, physics, tasks and their registration."""

import pickle

import numpy as np
import pytest

from cdslm_gym.envs import CDSLMEnv, ObstacleCourseEnv, PhysicsConfig, RewardConfig, TipFollowEnv
from cdslm_gym.envs.task import REWARD_NAMES, TASK_SPECS, total_reward


def _rollout(env, n=20):
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(n):
        obs, r, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out += [obs, np.array([r])]
    return np.concatenate(out)


def test_groups_equal_flat_kwargs():
    flat = TipFollowEnv(backend="kinematic", tip_weight=0.5, n_lookahead=3, feed_step=0.004)
    grouped = TipFollowEnv(physics=PhysicsConfig(backend="kinematic"),
                           reward={"tip_weight": 0.5}, observation={"n_lookahead": 3},
                           action={"feed_step": 0.004})
    assert flat.reward_config == grouped.reward_config
    assert flat.physics_config == grouped.physics_config
    np.testing.assert_array_equal(_rollout(flat), _rollout(grouped))
    again = pickle.loads(pickle.dumps(grouped))
    np.testing.assert_array_equal(_rollout(again), _rollout(flat))


def test_group_beside_its_flat_kwargs_is_refused():
    with pytest.raises(ValueError, match="tip_weight"):
        CDSLMEnv(reward=RewardConfig(), tip_weight=0.3)
    with pytest.raises(TypeError, match="reward"):
        CDSLMEnv(reward=3)
    with pytest.raises(ValueError, match="tip_scale"):
        RewardConfig(tip_scale=0.0)


def test_tasks_register_their_ids():
    assert set(TASK_SPECS) >= {"cdslm_gym/TipFollow-v0", "cdslm_gym/ObstacleCourse-v0"}
    assert TASK_SPECS["cdslm_gym/TipFollow-v0"]["entry_point"].endswith(":TipFollowEnv")
    assert ObstacleCourseEnv.task_class.reward_names == REWARD_NAMES


def test_reward_is_the_sum_of_the_task_terms():
    env = TipFollowEnv(backend="kinematic")
    env.reset(seed=0)
    _, r, *_, info = env.step(np.array([0.5, 0.3, -0.2]))
    assert r == total_reward({k: info[k] for k in REWARD_NAMES})
    # the physics is what the env reads: one home for the state
    assert info["feed"] == env.physics.feed and env.metrics is env.physics.metrics
