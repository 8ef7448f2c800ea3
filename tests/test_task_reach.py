"""cdslm_gym/Reach-v0: the third task (one file, one registration line, a config)."""

import inspect
import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

from cdslm_gym.envs.baseline import YardstickPolicy
from cdslm_gym.envs.task import TASK_SPECS
from cdslm_gym.envs.tasks.reach import REACH_REWARD_NAMES, ReachEnv, ReachPlan, plan_reach

BACKENDS = ("kinematic", "mujoco")
ENV_ID = "cdslm_gym/Reach-v0"


def make(**kw):
    return gym.make(ENV_ID, **kw)


def random_episode(env, seed, n=80):
    """Observations, rewards and infos of an episode (up to ``n`` steps) of random actions
    with the feed mostly forward."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [(obs, 0.0, info)]
    for _ in range(n):
        a = np.array([rng.uniform(0.0, 1.0), *rng.uniform(-1, 1, 2)], dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


def baseline_episode(env, seed):
    policy = YardstickPolicy(env)
    obs, info = env.reset(seed=seed)
    infos = [info]
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        infos.append(info)
        if term or trunc:
            return infos


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_rollout(backend):
    a = random_episode(make(backend=backend), 3, 30)
    b = random_episode(make(backend=backend), 3, 30)
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
        np.testing.assert_array_equal(ia["target"], ib["target"])
    other = make(backend=backend)
    other.reset(seed=4)
    assert not np.array_equal(other.unwrapped.target, make(backend=backend).reset(seed=3)[1]
                              ["target"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_observation_reward_and_info(backend):
    env = make(backend=backend)
    u = env.unwrapped
    steps = random_episode(env, 0)
    for obs, r, info in steps[1:]:
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert r == sum(info[t] for t in REACH_REWARD_NAMES)  # exactly, in their order
        assert info["target_distance"] == pytest.approx(
            np.linalg.norm(info["target"] - info["tip_position"]), abs=1e-12)
        s = u.observation_structure
        rot = u.metrics.tip_rotation if info is steps[-1][2] else None
        if rot is not None:  # the last state: the target in the tip frame
            np.testing.assert_allclose(obs[s["target"]],
                                       rot.T @ (info["target"] - info["tip_position"]),
                                       atol=1e-6)
        assert obs[s["target_distance"]][0] == np.float32(info["target_distance"])
    seen = np.array([o for o, _, _ in steps])
    for name, sl in u.observation_structure.items():
        if name == "clearance":  # free water: no obstacle within the cap
            assert np.all(seen[:, sl] == np.float32(u.clearance_radius))
            continue
        assert np.ptp(seen[:, sl], axis=0).min() > 0, name  # every entry moves


def test_the_plan_starts_at_the_port_along_x_and_ends_at_the_target():
    env = ReachEnv(backend="kinematic")
    for seed in range(5):
        _, info = env.reset(seed=seed)
        plan, target = env.path, env.target
        assert isinstance(plan, ReachPlan)
        np.testing.assert_array_equal(info["target"], target)
        np.testing.assert_allclose(plan.point_at(0.0), 0.0, atol=1e-15)
        np.testing.assert_allclose(plan.tangent_at(0.0), [1.0, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(plan.point_at(plan.target_arc), target, atol=1e-9)
        # straight on past the target, along the end tangent
        t_end = plan.tangent_at(plan.target_arc)
        np.testing.assert_allclose(plan.end, target + plan.run_out * t_end, atol=1e-9)
        assert plan.length == pytest.approx(plan.target_arc + plan.run_out, abs=1e-9)
        # the drawn region (the target scaled along its ray by under one feed step)
        x_lo, x_hi = env.task.target_x_range
        assert x_lo - env.feed_step <= target[0] <= x_hi + env.feed_step
        assert math.atan2(np.linalg.norm(target[1:]), target[0]) <= env.task.target_angle
        # reachable: the reference within max_joint_angle, max_feed whole feed steps
        assert np.abs(env.reference.joint_angles).max() <= env.task.max_joint_angle
        k = env.max_feed / env.feed_step
        assert abs(k - round(k)) < 1e-9 and env.max_feed <= env.robot.total_length


def test_the_exact_baseline_reaches_the_target_in_the_kinematic_backend():
    for seed in range(5):
        for kw in ({}, {"action_mode": "full"}, {"terminate_on_success": False}):
            env = make(backend="kinematic", **kw)
            infos = baseline_episode(env, seed)
            last = infos[-1]
            assert last["is_success"] and last["feed"] == pytest.approx(env.unwrapped.max_feed,
                                                                        abs=1e-12)
            assert last["target_distance"] < 1e-6, (seed, kw)
            assert max(i["tip_error"] for i in infos) < 1e-9  # m, the plan followed exactly
            assert max(i["body_deviation"] for i in infos) < 1e-9
            assert sum(i["reward_success"] for i in infos) == env.unwrapped.task.success_weight


def test_the_baseline_runs_in_the_physics():
    env = make(backend="mujoco")
    infos = baseline_episode(env, 0)
    assert infos[-1]["feed"] == pytest.approx(env.unwrapped.max_feed, abs=1e-12)
    # the pair drive's backlash sags the body off the plan: centimetres, not metres
    assert 1e-4 < infos[-1]["target_distance"] < 0.1


def test_plan_reach_rejects_what_it_cannot_follow():
    from cdslm_gym.core.robot import RobotConfig
    from cdslm_gym.envs.tasks.reach import UnreachableTarget

    robot = RobotConfig()
    with pytest.raises(UnreachableTarget) as exc:
        plan_reach([0.2, 0.2, 0.0], robot, max_joint_angle=math.radians(10.0))
    assert exc.value.reason == "joint angle"
    with pytest.raises(UnreachableTarget) as exc:
        plan_reach([1.2, 0.0, 0.0], robot, max_joint_angle=1.0)
    assert exc.value.reason == "too far"
    plan, max_feed, table = plan_reach([0.4, 0.1, 0.0], robot, max_joint_angle=1.0)
    assert table.max_feed == max_feed
    tip = table.follower.solve(max_feed).tip
    np.testing.assert_allclose(tip, [0.4, 0.1, 0.0], atol=1e-9)
    with pytest.raises(RuntimeError, match="no reachable target"):
        ReachEnv(backend="kinematic", max_joint_angle=math.radians(1.0), max_tries=3,
                 target_x_range=(0.25, 0.3)).reset(seed=0)


def test_bad_arguments():
    for name, value in (("path", [[0, 0, 0], [1, 0, 0]]), ("max_feed", 0.5),
                        ("success_tolerance", 0.01), ("random_path", True)):
        with pytest.raises(TypeError, match=name):
            ReachEnv(**{name: value})
    with pytest.raises(ValueError, match="target_angle"):
        ReachEnv(target_angle=2.0)
    with pytest.raises(ValueError, match=r"target_x_range\[1\]"):
        ReachEnv(target_x_range=(0.5, 0.3))
    with pytest.raises(ValueError, match="target_tolerance"):
        ReachEnv(target_tolerance=0.0)


def test_docstring_numbers_match_the_code():
    doc = ReachEnv.__doc__
    env = ReachEnv(backend="kinematic")
    assert "Box(-1, 1, (3,), float32)" in doc and env.action_space.shape == (3,)
    assert "(15,)" in doc and env.observation_space.shape == (15,)
    planned = ReachEnv(backend="kinematic", observe_plan=True, n_lookahead=4)
    assert "(15 + 3 * n_lookahead,)" in doc and planned.observation_space.shape == (27,)
    for e, names in ((env, set(env.observation_structure)),
                     (planned, set(planned.observation_structure))):
        for name, sl in e.observation_structure.items():
            row = re.search(rf"\| {name} \| (\S+) \|", doc)
            assert row, name
            size = row.group(1).replace("n_lookahead", str(e.n_lookahead))
            assert eval(size, {}) == sl.stop - sl.start, name
        assert names <= set(re.findall(r"^\s*\| (\w+) \| [\d*n_lookahead]+ \|", doc, re.M))
    for term in REACH_REWARD_NAMES:
        assert f"``{term} =" in doc
    params = inspect.signature(ReachEnv.__init__).parameters
    rows = re.findall(r"^\s*\| (\w+) \| ([^|]+?) \|", doc, re.M)
    checked = 0
    for name, value in rows:
        if name not in params:
            continue
        if value.endswith(" deg"):
            expected = math.radians(float(value[:-4]))
        elif value in ("True", "False"):
            expected = value == "True"
        else:
            expected = eval(value, {})
        assert params[name].default == pytest.approx(expected, rel=1e-15), name
        checked += 1
    assert checked == len(params) - 2  # all but self and **kwargs
    # the prose defaults of CDSLMEnv's keywords (collision_weight=10.0, ...)
    from cdslm_gym.envs import CDSLMEnv

    flat = inspect.signature(CDSLMEnv.__init__).parameters
    for name, value in re.findall(r"(\w+)=([\d.]+|True|False)\b", doc):
        if name in flat:
            assert str(flat[name].default) == value, name
    assert f"``max_episode_steps`` ({TASK_SPECS[ENV_ID]['max_episode_steps']})" in doc


@pytest.mark.parametrize("kw", [{"backend": "kinematic", "observe_plan": True},
                                {"backend": "kinematic", "action_mode": "full"},
                                {"backend": "mujoco"}])
def test_gymnasium_check_env(kw):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Gymnasium's note that Reach-v1 exists (issue #13) is not the env checker's
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        check_env(make(**kw).unwrapped, skip_render_check=True)


def test_pickle_and_config():
    from pathlib import Path

    from cdslm_gym.tools.config import load_env_config

    env = ReachEnv(backend="kinematic", target_angle=0.5)
    again = pickle.loads(pickle.dumps(env))
    assert again.task.target_angle == 0.5
    a, b = random_episode(env, 1, 10), random_episode(again, 1, 10)
    for (oa, ra, _), (ob, rb, _) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    cfg = load_env_config(Path(__file__).parent.parent / "configs" / "reach.yaml")
    assert cfg.env_id == ENV_ID
    made = cfg.make(backend="kinematic")
    _, info = made.reset(seed=0)
    assert made.unwrapped.task.target_x_range == (0.25, 0.7) and "target" in info


def test_agents_evaluate_the_baseline(tmp_path):
    from agents import evaluate as ev

    (row,) = ev.evaluate(None, ENV_ID, backend="kinematic", episodes=2, out=tmp_path,
                         plots=False)
    assert row["success_rate"] == 1.0 and row["tip_max_mm"] < 1e-5


def test_safety_terms_agree_with_the_path_tasks():
    """The collision, limit and ctrl terms: task.safety_terms (Reach's) and PathTask's
    inline copy of them on the path envs' step."""
    from cdslm_gym.envs.task import safety_terms
    from cdslm_gym.envs.tasks.tip_follow import TipFollowEnv

    path_task = TipFollowEnv(backend="kinematic", collision_weight=3.0, limit_weight=0.7,
                             ctrl_weight=0.2).task
    reach = ReachEnv(backend="kinematic", collision_weight=3.0, limit_weight=0.7,
                     ctrl_weight=0.2).task
    rng = np.random.default_rng(0)
    for _ in range(20):
        collision, hits = float(rng.integers(2)), int(rng.integers(3))
        slack, action_sq = rng.uniform(0, 1e-3), rng.uniform(0, 3)
        ours = path_task.reward_terms(0.0, 0.0, 0.0, collision, hits, slack, action_sq,
                                      math.exp)
        theirs = reach.reward_terms(0.1, 0.0, 0.0, collision, hits, slack, action_sq)
        shared = safety_terms(-3.0, -0.7, -0.2, collision, hits, slack, action_sq)
        for k, v in shared.items():
            assert ours[k] == v == theirs[k], k
