"""The model-predictive search (cdslm_gym.envs.mpc) and its teacher: with no search it is
its base to the bit, it leaves the simulator where it found it, its cost is the tip error
the step then has, and it takes the integral peer's error down on a training path of the
-v0 physics (the pair drive's play, which only the simulator's state shows)."""

import gymnasium as gym
import numpy as np
import pytest

import cdslm_gym  # noqa: F401
from cdslm_gym.envs.baseline import baseline_action, baseline_follower
from cdslm_gym.envs.mpc import MPCSearch
from cdslm_gym.envs.peers import IntegralPeer, MPCPeer
from cdslm_gym.envs.teacher import MPCTeacher

V0 = "cdslm_gym/TipFollow-v0"
FULL = dict(backend="mujoco", action_mode="full", random_path=True)
RESIDUAL = dict(backend="mujoco", action_mode="residual_full", residual_base="integral",
                observe_body=True, random_path=True)
SEED = 201  # a training episode (random path of reset seed 201)


@pytest.fixture(scope="module")
def env():
    return gym.make(V0, **FULL)


def run(env, policy, seed=SEED, steps=None):
    obs, _ = env.reset(seed=seed)
    policy.reset()
    tips, done = [], False
    while not done and (steps is None or len(tips) < steps):
        a, _ = policy.predict(obs)
        obs, _, term, trunc, info = env.step(a)
        tips.append(info["tip_error"])
        done = term or trunc
    return np.array(tips)


class Exact:
    """The full-mode exact baseline as a policy (the reference for base='exact')."""

    def __init__(self, env):
        self.env, self.follower = env.unwrapped, None

    def reset(self):
        self.follower = baseline_follower(self.env.physics)

    def predict(self, obs):
        return baseline_action(self.env.physics, self.follower), None


def test_no_search_is_the_base_to_the_bit(env):
    steps = 40
    np.testing.assert_array_equal(run(env, MPCPeer(env, iterations=0), steps=steps),
                                  run(env, IntegralPeer(env), steps=steps))
    np.testing.assert_array_equal(run(env, MPCPeer(env, base="exact", iterations=0),
                                      steps=steps), run(env, Exact(env), steps=steps))


def test_the_search_leaves_the_simulator_where_it_found_it(env):
    peer = MPCPeer(env, candidates=6, iterations=1)
    run(env, peer, steps=30)
    sim = env.unwrapped.physics.sim
    before, qpos = sim.save_state(), sim.data.qpos.copy()
    peer.action()
    np.testing.assert_array_equal(sim.save_state(), before)
    np.testing.assert_array_equal(sim.data.qpos, qpos)


def test_the_cost_is_the_tip_error_the_step_then_has(env):
    run(env, IntegralPeer(env), steps=30)
    u = env.unwrapped
    physics = u.physics
    follower = baseline_follower(physics)
    search = MPCSearch(horizon=1)
    base = baseline_action(physics, follower)
    d = np.random.default_rng(0).uniform(-0.25, 0.25, base.size - 1)
    state = physics.sim.save_state()
    cost = search.cost(physics, follower, base, None, d, state)
    physics.sim.restore(state)
    a = base.copy()
    a[1:] += d
    env.step(np.clip(a, -1.0, 1.0))
    e = physics.sim.key_points()[-1] - follower.key_points(physics.feed)[-1]
    assert cost == float(e @ e)


def test_the_search_takes_the_integral_peers_error_down(env):
    # measured (round 2, session 20): 23.3 mm for the integral peer, 7.8 with the search
    peer = float(np.sqrt(np.mean(run(env, IntegralPeer(env)) ** 2)))
    mpc = float(np.sqrt(np.mean(run(env, MPCPeer(env)) ** 2)))
    assert mpc < 0.5 * peer


def test_the_preview_is_the_base_the_step_takes():
    env = gym.make(V0, **RESIDUAL)
    env.reset(seed=SEED)
    zero = np.zeros(env.action_space.shape, np.float32)
    for _ in range(20):
        env.step(zero)
    residual = env.unwrapped.residual_command
    a1, c1 = residual.preview(env.unwrapped.physics)
    a2, c2 = residual.preview(env.unwrapped.physics)  # the base's state did not move
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(c1, c2)
    *_, info = env.step(zero)
    np.testing.assert_array_equal(info["baseline_action"], a1)


def test_the_teachers_labels_replay_to_its_figure():
    env = gym.make(V0, **RESIDUAL)
    teacher = MPCTeacher(env, candidates=8, iterations=1)
    demo = teacher.teach(SEED)
    assert np.all(np.abs(demo.actions) <= 1.0) and np.all(demo.actions[:, 0] == 0.0)
    assert demo.env_steps == len(demo.actions) == len(demo.observations)
    env.reset(seed=SEED)
    tips = [env.step(a)[-1]["tip_error"] for a in demo.actions]
    assert float(np.sqrt(np.mean(np.square(tips)))) == demo.rmse[0]
    # a policy's run is labelled, not the teacher's own: DAgger's states
    zero = teacher.teach(SEED, initial=lambda obs: np.zeros(env.action_space.shape))
    base = teacher.rollout(SEED, lambda obs: np.zeros(env.action_space.shape))[0]
    assert zero.rmse[0] == float(np.sqrt(np.mean(base ** 2))) > demo.rmse[0]


def test_what_the_search_cannot_serve_is_refused(env):
    with pytest.raises(ValueError, match="horizon"):
        MPCSearch(horizon=0)
    with pytest.raises(ValueError, match="limit"):
        MPCSearch(limit=0.0)
    with pytest.raises(ValueError, match="action_mode='full'"):
        MPCPeer(gym.make(V0, backend="mujoco"))
    with pytest.raises(ValueError, match="backend='mujoco'"):
        MPCPeer(gym.make(V0, backend="kinematic", action_mode="full"))
    with pytest.raises(ValueError, match="base must be"):
        MPCPeer(env, base="retimed")
    with pytest.raises(ValueError, match="obstacles"):
        MPCPeer(gym.make("cdslm_gym/ObstacleCourse-v0", backend="mujoco",
                         action_mode="full", num_courses=1))
    with pytest.raises(ValueError, match="residual_base='integral' or 'exact'"):
        MPCTeacher(gym.make(V0, **{**RESIDUAL, "residual_base": "retimed"}))
    with pytest.raises(ValueError, match="residual_full"):
        MPCTeacher(env)
    with pytest.raises(ValueError, match="limit"):
        MPCTeacher(gym.make(V0, **RESIDUAL), limit=0.5)
