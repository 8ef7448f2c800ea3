"""Issue #17, the env side: bad input raises the exact error, naming the input, before
anything is built or stepped."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import yaml

import cdslm_gym  # noqa: F401  (registers the envs)
from cdslm_gym.core.paths import SplinePath
from cdslm_gym.envs import ObstacleCourseEnv, TipFollowEnv
from cdslm_gym.envs.config import ActionConfig, PhysicsConfig, check_bool
from cdslm_gym.envs.task import TASK_SPECS
from cdslm_gym.envs.tasks.reach import ReachEnv
from cdslm_gym.envs.vector import (
    CheckedAsyncVectorEnv,
    CheckedSyncVectorEnv,
    TipFollowVectorEnv,
)
from cdslm_gym.tipfollow.results import follow_path

KIN = dict(backend="kinematic")
BAD_BOOLS = ["False", "no", 0, 1, None, 1.0]

# (env class, the bool argument, other arguments)
BOOL_ARGS = [(TipFollowEnv, name, KIN) for name in
             ("allow_retraction", "terminate_on_collision", "terminate_on_divergence",
              "random_path")] + [
    (TipFollowEnv, "water", {}),
    (ObstacleCourseEnv, "course_physics", KIN),
    (ObstacleCourseEnv, "terminate_on_collision", KIN),
    (ObstacleCourseEnv, "random_path", KIN),
    (ReachEnv, "terminate_on_success", KIN),
    (ReachEnv, "observe_plan", KIN),
    (ReachEnv, "terminate_on_collision", KIN),
]


@pytest.mark.parametrize("cls,name,kw", BOOL_ARGS, ids=lambda v: getattr(v, "__name__", v)
                         if not isinstance(v, dict) else "")
@pytest.mark.parametrize("value", BAD_BOOLS, ids=repr)
def test_bool_arguments_refuse_non_bools(cls, name, kw, value):
    with pytest.raises(TypeError, match=rf"{name} must be a bool.*{value!r}"):
        cls(**kw, **{name: value})


@pytest.mark.parametrize("cls,name,value", [
    (TipFollowEnv, "allow_retraction", np.True_), (TipFollowEnv, "random_path", np.True_),
    (TipFollowEnv, "terminate_on_collision", np.False_),
    (TipFollowEnv, "terminate_on_divergence", np.False_), (TipFollowEnv, "water", np.True_),
    (ObstacleCourseEnv, "course_physics", np.False_),
    (ObstacleCourseEnv, "random_path", np.True_),
    (ReachEnv, "terminate_on_success", np.False_), (ReachEnv, "observe_plan", np.True_)],
    ids=str)
def test_bool_arguments_take_numpy_bools(cls, name, value):
    env = cls(**KIN, **{name: value})
    got = getattr(env.task, name) if hasattr(env.task, name) else getattr(env, name)
    assert got is bool(value)


def test_config_dataclasses_refuse_non_bools():
    with pytest.raises(TypeError, match="water must be a bool.*'False'"):
        PhysicsConfig(water="False")
    with pytest.raises(TypeError, match="allow_retraction must be a bool.*'no'"):
        ActionConfig(allow_retraction="no")
    assert ActionConfig(allow_retraction=np.True_).allow_retraction is True
    assert check_bool("x", np.bool_(False)) is False


def test_quoted_yaml_bools_are_refused():
    kwargs = yaml.safe_load('backend: kinematic\nallow_retraction: "False"\n')
    with pytest.raises(TypeError, match="allow_retraction must be a bool.*'False'"):
        gym.make("cdslm_gym/TipFollow-v0", **kwargs)
    kwargs = yaml.safe_load("backend: kinematic\nallow_retraction: false\n")
    assert gym.make("cdslm_gym/TipFollow-v0", **kwargs).unwrapped.allow_retraction is False


# ---------------------------------------------------------------------- no effect
@pytest.mark.parametrize("kw,match", [
    (dict(water=False, current=(0.1, 0.0, 0.0)), "current=.*without water"),
    (dict(backend="kinematic", current=(0.0, 0.2, 0.0)), "current=.*backend='kinematic'"),
    (dict(backend="kinematic", water=False), "water=False.*backend='kinematic'"),
    (dict(backend="kinematic", random_path=True, path=[[0, 0, 0], [0.5, 0, 0], [1, 0, 0]]),
     "path= has no effect with random_path=True"),
])
def test_options_without_effect_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        TipFollowEnv(**kw)


def test_harmless_defaults_pass_where_they_have_no_effect():
    env = TipFollowEnv(backend="kinematic", current=(0, 0, 0), water=True)
    assert env.physics_config.current == (0.0, 0.0, 0.0)
    # the course is designed in the physics model: its water matters in either backend
    env = ObstacleCourseEnv(backend="kinematic", current=(0.1, 0.0, 0.0))
    assert env.physics_config.current == (0.1, 0.0, 0.0)
    with pytest.raises(ValueError, match="current=.*backend='kinematic'"):
        ObstacleCourseEnv(backend="kinematic", current=(0.1, 0.0, 0.0), course_physics=False)


@pytest.mark.parametrize("kw,match", [
    (dict(path=[[0, 0, 0], [0.5, 0, 0], [1, 0, 0]]), "path=.*no effect with ObstacleCourse"),
    (dict(max_feed=0.5), "max_feed=0.5 has no effect with ObstacleCourse"),
    (dict(random_path=False), "random_path=False has no effect with ObstacleCourse"),
])
def test_obstacle_course_refuses_path_options(kw, match):
    with pytest.raises(ValueError, match=match):
        ObstacleCourseEnv(backend="kinematic", **kw)


# ---------------------------------------------------------------------- sizes
def test_huge_paths_are_refused_before_any_allocation(monkeypatch):
    import cdslm_gym.envs.task as task

    def no_build(*a, **k):
        raise AssertionError("the path was built")

    monkeypatch.setattr(task, "as_path", no_build)
    far = [[0, 0, 0], [1e6, 0, 0], [2e6, 1e6, 0]]
    with pytest.raises(ValueError, match=r"path has a coordinate of 2e\+06 m, beyond the 100 m"):
        TipFollowEnv(path=far, backend="kinematic")
    square = [[0, 0, 0], [60, 0, 0], [60, 60, 0], [0, 60, 0], [0, 0, 60]]  # 265 m
    with pytest.raises(ValueError, match=r"path length 264\.\d+ m exceeds 100 times"):
        TipFollowEnv(path=square, backend="kinematic")


def test_a_long_path_object_is_refused():
    line = SplinePath(np.array([[0, 0, 0], [50, 0, 0], [99, 0, 0]], float), resolution=0.05)
    with pytest.raises(ValueError, match=r"path length 99 m.*"):
        TipFollowEnv(path=line, backend="kinematic", robot=dict(n_sections=2))


def test_follow_path_refuses_a_path_shorter_than_one_step():
    short = np.array([[0, 0, 0], [0.001, 0, 0], [0.003, 0, 0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning on the way
        with pytest.raises(ValueError, match=r"path length 0\.003 m .*step = 0\.006 m"):
            follow_path(short, step=0.006)


def test_n_sections_one_names_the_registered_max_feed():
    with pytest.raises(ValueError, match=r"n_sections \* link_length = 1 \* 0\.15 = 0\.15 m, "
                                         r"got 0\.75.*max_feed=None"):
        gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", robot=dict(n_sections=1))
    env = gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", robot=dict(n_sections=1),
                   max_feed=None)
    env.reset(seed=0)
    assert env.unwrapped.max_feed <= 0.15


# ---------------------------------------------------------------------- actions
def test_complex_action_is_a_type_error_and_nothing_steps():
    env = TipFollowEnv(backend="kinematic")
    env.reset(seed=0)
    feed, q = env.physics.feed, env.physics.q.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning
        with pytest.raises(TypeError, match="action must be an array of real numbers"):
            env.step(np.array([1.0, 0.0, 0.0j + 1e-3j]))
        with pytest.raises(TypeError, match="action must be an array of real numbers"):
            env.step(["a", "b", "c"])
    assert env.physics.feed == feed and np.array_equal(env.physics.q, q)


def test_step_after_terminated_warns_once_per_episode():
    env = TipFollowEnv(backend="kinematic", max_feed=0.012)
    for _ in range(2):  # and again after a reset
        env.reset(seed=0)
        a = np.array([1.0, 0.0, 0.0])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            terminated = False
            while not terminated:
                terminated = env.step(a)[2]
        with pytest.warns(UserWarning, match="already returned terminated = True") as rec:
            env.step(a)
            env.step(a)
        assert len([w for w in rec if "terminated" in str(w.message)]) == 1


# ---------------------------------------------------------------------- vector envs
def _state(venv):
    return [(e.unwrapped.physics.feed, e.unwrapped.data.qpos.copy(), e.unwrapped.data.time)
            for e in venv.envs]


def test_sync_fallback_checks_the_batch_before_any_env_steps():
    venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="mujoco")
    assert isinstance(venv, CheckedSyncVectorEnv)
    venv.reset(seed=0)
    before = _state(venv)
    bad = np.zeros((2, 3), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"actions must be finite, .* for env 1"):
        venv.step(bad)
    with pytest.raises(TypeError, match="actions must be an array of real numbers"):
        venv.step(np.zeros((2, 3), complex))
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 3\)"):
        venv.step(np.zeros((3, 3)))
    for (f0, q0, t0), (f1, q1, t1) in zip(before, _state(venv), strict=True):
        assert f0 == f1 and t0 == t1 and np.array_equal(q0, q1)
    venv.step(np.zeros((2, 3), np.float32))  # and it goes on
    venv.close()


def test_batched_env_checks_the_batch_before_any_env_steps():
    venv = TipFollowVectorEnv(2)
    venv.reset(seed=0)
    good = np.full((2, 3), 0.5)
    bad = good.copy()
    bad[1, 0] = np.inf
    with pytest.raises(ValueError, match=r"for env 1"):
        venv.step(bad)
    with pytest.raises(TypeError, match="real numbers"):
        venv.step(good.astype(complex))
    obs = venv.step(good)[0]
    fresh = TipFollowVectorEnv(2)
    fresh.reset(seed=0)
    np.testing.assert_array_equal(obs, fresh.step(good)[0])


def test_vector_bools_are_checked_before_the_batched_choice():
    with pytest.raises(TypeError, match="random_path must be a bool.*'False'"):
        gym.make_vec("cdslm_gym/TipFollowKinematic-v0", num_envs=2, random_path="False")
    with pytest.raises(TypeError, match="allow_retraction must be a bool"):
        TipFollowVectorEnv(2, allow_retraction="no")


def test_async_entry_point_checks_in_the_main_process():
    venv = gym.make_vec("cdslm_gym/TipFollowKinematic-v0", num_envs=2,
                        vectorization_mode="vector_entry_point", asynchronous=True)
    try:
        assert isinstance(venv, CheckedAsyncVectorEnv)
        venv.reset(seed=0)
        bad = np.zeros((2, 3))
        bad[1, 1] = np.nan
        # our message (naming env 1), raised here: a worker's would name no env index
        with pytest.raises(ValueError, match=r"for env 1; no env has stepped"):
            venv.step(bad)
        obs = venv.step(np.zeros((2, 3)))[0]  # nothing was sent: the env goes on
        assert obs.shape == (2, venv.single_observation_space.shape[0])
    finally:
        venv.close()


# ---------------------------------------------------------------------- ids per backend
@pytest.mark.parametrize("task", ["TipFollow", "ObstacleCourse", "Reach"])
def test_an_id_per_backend(task):
    plain, kin = TASK_SPECS[f"cdslm_gym/{task}-v0"], TASK_SPECS[f"cdslm_gym/{task}Kinematic-v0"]
    assert kin["kwargs"] == {**plain.get("kwargs", {}), "backend": "kinematic"}
    assert kin["max_episode_steps"] == plain["max_episode_steps"]
    assert "backend" not in plain.get("kwargs", {})
    env = gym.make(f"cdslm_gym/{task}Kinematic-v0")
    assert env.unwrapped.physics_config.backend == "kinematic"
    assert gym.make(f"cdslm_gym/{task}-v0").unwrapped.physics_config.backend == "mujoco"


def test_kinematic_vector_id_batches():
    venv = gym.make_vec("cdslm_gym/TipFollowKinematic-v0", num_envs=2)
    assert isinstance(venv, TipFollowVectorEnv) and venv.max_episode_steps == 400


@pytest.mark.parametrize("env_id", ["cdslm_gym/TipFollowKinematic-v0",
                                    "cdslm_gym/ReachKinematic-v0",
                                    "cdslm_gym/ObstacleCourseKinematic-v0"])
def test_torchrl_takes_the_kinematic_ids(env_id):
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv, GymWrapper
    from torchrl.envs.utils import check_env_specs

    env = GymWrapper(gym.make(env_id))
    check_env_specs(env, seed=0)
    env.close()
    if env_id.startswith("cdslm_gym/TipFollow"):  # the id alone, TorchRL's own way
        env = GymEnv(env_id)
        assert env._env.unwrapped.physics_config.backend == "kinematic"
        env.close()


# ---------------------------------------------------------------------- random paths
def test_random_path_without_max_feed_resets():
    env = TipFollowEnv(random_path=True, backend="kinematic")
    for seed in range(3):
        env.reset(seed=seed)
        assert env.max_feed == pytest.approx(0.75 * env.robot.total_length)
        assert env.reference.feeds[-1] <= env.max_feed + 1e-12


def test_a_short_fixed_path_without_max_feed_resets():
    env = TipFollowEnv(path=[[0, 0, 0], [0.3, 0, 0], [0.6, 0.05, 0]], backend="kinematic")
    env.reset(seed=0)
    assert 0.0 < env.max_feed <= env.path.length
    assert env.reference.feeds[-1] <= env.max_feed + 1e-12


@pytest.mark.parametrize("kwargs", [
    {},
    {"action_mode": "full", "command_tube": True, "feed_step": 0.004},
    {"action_mode": "residual_terminal", "residual_scale": 0.1, "allow_retraction": True},
    {"action_mode": "residual_full", "residual_base": "tube", "command_tube": True,
     "max_joint_step": 0.1},
])
def test_the_plain_action_keeps_the_steps_and_drops_the_rest(kwargs):
    act = ActionConfig(**kwargs)
    plain = act.plain()
    assert plain.action_mode == act.plain_mode == plain.plain_mode
    assert (plain.feed_step, plain.max_joint_step, plain.allow_retraction) == (
        act.feed_step, act.max_joint_step, act.allow_retraction)
    assert not plain.residual and plain.residual_base == "exact" and not plain.command_tube
    assert plain.plain() == plain
    if not act.residual and not act.command_tube:
        assert plain == act  # a plain config is its own plain form
