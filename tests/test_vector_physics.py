"""The batched MuJoCo-backend vector env (cdslm_gym.envs.vector_physics) against single
envs, step by step, to the bit."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cdslm_gym  # noqa: F401
from cdslm_gym.envs.vector import CheckedSyncVectorEnv, make_vector_env, sb3_vec_env
from cdslm_gym.envs.vector_physics import PhysicsVectorEnv, merge_infos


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
    {"action_mode": "residual_full", "random_path": True, "num_paths": 3, "max_feed": 0.12,
     "max_episode_steps": 400},  # a set of paths the arms share
], ids=["fixed-terminal", "random-terminal", "fixed-full", "random-full",
        "residual-randomized", "v1-tensioned", "path-set-residual"])
def test_batched_physics_equals_single_envs_to_the_bit(kw):
    """N = 4 arms, 200 steps of random actions (several episodes each, autoreset
    included): observations, rewards, episode ends and every info entry (final
    observations and infos too) equal to a SyncVectorEnv of the same single envs."""
    n = 4
    batched = PhysicsVectorEnv(_singles(n, **kw), nthread=2)
    serial = CheckedSyncVectorEnv(_singles(n, **kw),
                                  autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    rng = np.random.default_rng(0)
    # the feed goes on: episodes end
    assert _lockstep(batched, serial, 3, 200, rng, lambda: rng.uniform(0.3, 1.0, n)) >= n


def _lockstep(batched, serial, seed, steps, rng, feed) -> int:
    """Reset both vector envs with ``seed`` and step them ``steps`` times with the same
    random actions (the feed column ``feed()``), every return equal to the bit; both
    closed. Returns the episode ends met."""
    _assert_same(batched.reset(seed=seed), serial.reset(seed=seed), "reset")
    ends = 0
    for t in range(steps):
        a = rng.uniform(-1.0, 1.0, batched.action_space.shape)
        a[:, 0] = feed()
        got, want = batched.step(a), serial.step(a)
        _assert_same(got, want, f"step {t}")
        ends += int(np.sum(got[2] | got[3]))
    batched.close()
    serial.close()
    return ends


class _FailingStep(gym.Wrapper):
    """Counts its steps; raises on a step while ``fail`` is set."""

    def __init__(self, env, name):
        super().__init__(env)
        self.name, self.fail, self.steps = name, False, 0

    def step(self, action):
        if self.fail:
            raise RuntimeError(f"env {self.name} failed")
        self.steps += 1
        return super().step(action)


@pytest.mark.parametrize("nthread", [1, 2])
def test_an_env_error_is_raised_after_every_other_env_stepped(nthread):
    """An error inside two envs' steps: every other env has stepped when the first
    failing env's error (in env order) is raised; the vector env goes on after a reset."""
    fns = [lambda i=i: _FailingStep(gym.make("cdslm_gym/TipFollow-v0", max_feed=0.05), i)
           for i in range(5)]
    v = PhysicsVectorEnv(fns, nthread=nthread)
    v.reset(seed=0)
    v.envs[3].fail = v.envs[1].fail = True
    with pytest.raises(RuntimeError, match="env 1 failed"):
        v.step(np.full((5, 3), 0.5))
    assert [e.steps for e in v.envs] == [1, 0, 1, 0, 1]
    v.envs[3].fail = v.envs[1].fail = False
    v.reset(seed=0)
    v.step(np.full((5, 3), 0.5))
    assert [e.steps for e in v.envs] == [2, 1, 2, 1, 2]
    v.close()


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


# --------------------------------------------------------------------- the vector info
_LEAVES = (st.integers(-5, 5), st.floats(-1e3, 1e3), st.booleans(),
           st.builds(np.float32, st.floats(-1.0, 1.0, width=32)),
           st.builds(np.int64, st.integers(-9, 9)), st.text(max_size=2), st.none(),
           st.builds(lambda x: np.full(3, x), st.floats(-1.0, 1.0)),
           st.builds(lambda x: np.full(2, x, dtype=np.float32), st.floats(-1.0, 1.0, width=32)),
           # one key, values of two types or dtypes across envs (cast as _add_info casts)
           st.one_of(st.integers(-5, 5), st.floats(-1e3, 1e3)),
           st.one_of(st.builds(np.float64, st.floats(-1, 1)), st.floats(-1, 1)),
           st.one_of(st.builds(lambda x: np.full(2, x), st.floats(-1, 1)),
                     st.builds(lambda x: np.full(2, x, dtype=np.float32),
                               st.floats(-1, 1, width=32))))


@st.composite
def _env_infos(draw):
    """A few envs' infos as an env makes them: each key of one kind in every env that has
    it (a number of one type, an array of one shape, an object, or a nested dict; or, to
    check the casts, of two types or shapes), some keys missing in some envs, or none."""
    n = draw(st.integers(1, 5))
    keys = draw(st.lists(st.sampled_from("abcdef"), unique=True, max_size=5))
    kinds = {k: draw(st.integers(0, len(_LEAVES))) for k in keys}  # the last: nested
    every = draw(st.booleans())  # every env has every key (merge_infos' one-call path)
    infos = []
    for _ in range(n):
        info = {}
        for k in keys:
            if every or draw(st.booleans()):
                kind = kinds[k]
                info[k] = {"x": draw(_LEAVES[1])} if kind == len(_LEAVES) \
                    else draw(_LEAVES[kind])
        infos.append(info)
    return infos


@settings(max_examples=200, deadline=None)
@given(_env_infos())
def test_merge_infos_equals_gymnasiums_fold_of_add_info(infos):
    """merge_infos (key by key) builds what Gymnasium's VectorEnv._add_info builds env by
    env: the same keys, arrays, dtypes and masks, on top of a final_obs/final_info start
    made by _add_info itself."""
    n = len(infos)
    vec = gym.vector.VectorEnv()
    vec.num_envs = n
    start = vec._add_info({}, {"final_obs": np.zeros(2), "final_info": {"a": 1.0}}, n - 1)
    want = dict(start)
    for i, info in enumerate(infos):
        want = vec._add_info(want, info, i)
    got = merge_infos(n, infos, start)
    _assert_same(got, want)


@pytest.mark.parametrize("kw", [
    {"max_feed": 0.08, "max_episode_steps": 25},
    {"env_id": "cdslm_gym/TipFollow-v1", "randomize": "default", "max_feed": 0.1,
     "max_episode_steps": 12},
], ids=["v0", "v1-randomized"])
def test_sb3_infos_of_the_batched_env_equal_the_generic_adapters(kw):
    """The SB3 adapter's fast path (PhysicsVectorEnv.step_sb3: the envs' own infos) gives
    what its generic path makes of the batched info (sb3_vec_env over a SyncVectorEnv of
    the same envs), autoresets and the tensioned drive's nested drive_limits included."""
    n = 3
    fast = sb3_vec_env(PhysicsVectorEnv(_singles(n, **kw), nthread=2))
    generic = sb3_vec_env(CheckedSyncVectorEnv(
        _singles(n, **kw), autoreset_mode=gym.vector.AutoresetMode.SAME_STEP))
    for v in (fast, generic):
        v.seed(5)
    _assert_same(fast.reset(), generic.reset(), "reset")
    rng = np.random.default_rng(1)
    ends = 0
    for t in range(40):
        a = rng.uniform(-1.0, 1.0, (n, 3))
        a[:, 0] = 1.0
        got, want = fast.step(a), generic.step(a)
        assert len(got[3]) == len(want[3]) == n
        for i in range(n):
            assert list(got[3][i]) == list(want[3][i]), f"step {t} env {i} keys"
            _assert_same(got[3][i], want[3][i], f"step {t} env {i}")
        _assert_same(got[:3], want[:3], f"step {t}")
        ends += int(np.sum(got[2]))
    assert ends >= n
    fast.close()
    generic.close()


def test_obstacle_course_make_vec_is_batched_in_the_physics_and_equals_single_envs(tmp_path):
    """ObstacleCourse's vector entry point: the batched physics env for the mujoco
    backend (a pool of cached courses shared through the disk), equal to a SyncVectorEnv
    of the same single envs to the bit, autoresets included; the kinematic backend falls
    back to single envs with a warning naming it."""
    kw = dict(num_courses=2, course_kind="pipe", course_cache=tmp_path, course_progress=False)
    batched = gym.make_vec("cdslm_gym/ObstacleCourse-v1", num_envs=3, **kw)
    assert isinstance(batched, PhysicsVectorEnv)
    serial = CheckedSyncVectorEnv(_singles(3, "cdslm_gym/ObstacleCourse-v1", **kw),
                                  autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert _lockstep(batched, serial, 4, 60, np.random.default_rng(2), lambda: 1.0) >= 3
    with pytest.warns(UserWarning, match=r"ObstacleCourse with backend='kinematic'.*not batched"):
        v = gym.make_vec("cdslm_gym/ObstacleCourse-v1", num_envs=2, backend="kinematic", **kw)
    assert type(v) is CheckedSyncVectorEnv
    v.close()


def test_a_v1_batch_is_made_of_v1_envs_without_v0s_deprecation_warning():
    """The vector entry points make each arm under the id of the version whose physics the
    batch carries: a v1 batch's arms are v1 envs, and nothing warns that v0 is out of
    date."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        v = gym.make_vec("cdslm_gym/TipFollow-v1", num_envs=2)
    assert v.envs[0].spec.id == "cdslm_gym/TipFollow-v1"
    v.close()
