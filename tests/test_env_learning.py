"""The env's learning features (issue #14): residual action modes on the exact baseline,
the body observation, and domain randomization of the physics."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import cdslm_gym  # noqa: F401 - registers the ids
from cdslm_gym.envs import CDSLMEnv
from cdslm_gym.envs.baseline import YardstickPolicy, baseline_follower
from cdslm_gym.envs.randomization import PRESETS, RandomizationConfig
from cdslm_gym.tools.config import load_env_config

SCALARS = ("tip_error", "reference_tip_error", "progress", "collision", "clearance", "feed",
           "body_deviation", "action_clipped", "limit_clipped", "diverged", "is_success",
           "reward_tip", "reward_body", "reward_progress", "reward_collision", "reward_limit")


def _make(task: str, **kw):
    if task == "ObstacleCourse":
        kw.setdefault("course_physics", False)  # a course in a fraction of the time
    return gym.make(f"cdslm_gym/{task}-v0", **kw).unwrapped


# ---------------------------------------------------------------- residual control
@pytest.mark.parametrize("task", ["TipFollow", "ObstacleCourse"])
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
@pytest.mark.parametrize("mode", ["terminal", "full"])
def test_zero_residual_is_the_baseline_to_the_bit(task, backend, mode):
    plain = _make(task, backend=backend, action_mode=mode)
    resid = _make(task, backend=backend, action_mode=f"residual_{mode}")
    assert resid.action_space.shape == plain.action_space.shape
    o1, _ = plain.reset(seed=3)
    o2, _ = resid.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    policy = YardstickPolicy(plain)
    zero = np.zeros(resid.action_space.shape, dtype=np.float32)
    for _ in range(40):
        a = policy.action(plain)
        o1, r1, te1, tr1, i1 = plain.step(a)
        o2, r2, te2, tr2, i2 = resid.step(zero)
        np.testing.assert_array_equal(o1, o2)
        assert (te1, tr1) == (te2, tr2)
        for k in SCALARS:
            assert i1[k] == i2[k], k
        np.testing.assert_array_equal(i1["tip_position"], i2["tip_position"])
        np.testing.assert_array_equal(i2["baseline_action"], a)  # the two named terms
        np.testing.assert_array_equal(i2["residual"], np.zeros_like(a))
        # the correction's effort is the agent's (zero), the baseline's is the plain's
        assert i2["reward_ctrl"] == 0.0
        assert r1 - i1["reward_ctrl"] == pytest.approx(r2, abs=1e-12)
        if te1:
            break
    assert plain.physics.feed == resid.physics.feed
    np.testing.assert_array_equal(plain.physics.q, resid.physics.q)
    plain.close()
    resid.close()


def test_residual_scale_maps_as_documented():
    scale = 0.5
    env = CDSLMEnv(backend="kinematic", action_mode="residual_terminal",
                   residual_scale=scale)
    env.reset(seed=0)
    follower = baseline_follower(env.physics)
    for _ in range(5):
        env.step(np.zeros(3))
    p = env.physics
    feed0, q0 = p.feed, p.q.copy()
    base = env.baseline_action(follower)
    a = np.array([-0.6, 0.4, 3.0])  # the last one out of range: clipped to 1 and counted
    _, _, _, _, info = env.step(a)
    np.testing.assert_array_equal(info["baseline_action"], base)
    np.testing.assert_array_equal(info["residual"], scale * np.clip(a, -1, 1))
    command = np.clip(base + scale * np.clip(a, -1, 1), -1, 1)
    assert p.feed == pytest.approx(feed0 + (command[0] + 1) / 2 * env.feed_step, abs=1e-9)
    np.testing.assert_allclose(p.q[-2:], q0[-2:] + command[1:] * env.max_joint_step,
                               atol=1e-12)
    assert info["action_clipped"] >= 1
    assert info["reward_ctrl"] == pytest.approx(-env.ctrl_weight * (0.36 + 0.16 + 1.0))
    # a +-1 feed correction spans scale of the plain range: scale * feed_step / 2 m
    assert scale * env.feed_step / 2 == pytest.approx(scale * 2 / 2 * env.feed_step / 2)



@pytest.mark.parametrize("env_id, kw, base", [
    ("cdslm_gym/TipFollow-v0", {"random_path": True}, "integral"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True, "randomize": "default"}, "integral"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True}, "retimed"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True}, "retimed_tip"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True, "randomize": "default"}, "aimed"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True, "randomize": "default",
                                "command_tube": True}, "tube"),
    ("cdslm_gym/TipFollow-v1", {"random_path": True, "randomize": "default",
                                "command_tube": True}, "tip"),
])
def test_zero_residual_on_a_peer_base_is_that_peer_to_the_bit(env_id, kw, base):
    from cdslm_gym.envs.peers import make_peer

    plain = gym.make(env_id, action_mode="full", **kw)
    resid = gym.make(env_id, action_mode="residual_full", residual_base=base, **kw)
    peer = make_peer(base, plain)
    zero = np.zeros(resid.action_space.shape)
    for seed in (5, 6):  # two episodes: the integral starts afresh
        o1, _ = plain.reset(seed=seed)
        o2, _ = resid.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        for t in range(400):
            a = peer.predict(o1, episode_start=np.array([t == 0]))[0]
            o1, r1, te1, tr1, i1 = plain.step(a)
            o2, r2, te2, tr2, i2 = resid.step(zero)
            np.testing.assert_array_equal(i2["baseline_action"], a)
            np.testing.assert_array_equal(o1, o2)
            assert (te1, tr1, i1["tip_error"]) == (te2, tr2, i2["tip_error"])
            if te1 or tr1:
                break
        assert t > 20
        if base == "integral":
            assert np.any(peer.integral != 0.0)
        if base in ("tube", "tip"):  # the sections in the tube were commanded
            assert np.any(peer.term.tube_integral != 0.0)
        if base in ("tip", "retimed_tip"):  # the tip term moved the setpoints
            assert np.any(peer.term.tip.offset != 0.0)
    # and the base matters: the peer's tip error differs from the open-loop baseline's
    exact = gym.make(env_id, action_mode="residual_full", **kw)
    exact.reset(seed=6)
    for _ in range(20):
        i3 = exact.step(zero)[4]
    resid.reset(seed=6)
    for _ in range(20):
        i2 = resid.step(zero)[4]
    assert i2["tip_error"] != i3["tip_error"]



@pytest.mark.parametrize("base, kw", [("integral", {}), ("tube", {"command_tube": True})])
def test_a_setpoint_correction_is_held_where_a_command_correction_is_undone(base, kw):
    """residual_setpoint: a zero correction is the peer to the bit; a correction held on a
    joint moves its measured angle by residual_scale * a * max_joint_step and keeps it
    there, where added to the command (the default) the peer's integral term undoes it."""
    env_id, scale, a_j = "cdslm_gym/TipFollow-v1", 0.25, 0.2

    def run(setpoint, value):
        env = gym.make(env_id, action_mode="residual_full", residual_base=base,
                       residual_scale=scale, residual_setpoint=setpoint, **kw)
        env.reset(seed=3)
        a = np.zeros(env.action_space.shape)
        a[-2] = value  # the terminal section's first joint
        q, infos = [], []
        for _ in range(60):
            _, _, term, trunc, info = env.step(a)
            q.append(env.unwrapped.physics.sim.joint_angles()[-2])
            infos.append(info)
            assert not (term or trunc)
        step = env.unwrapped.action_config.max_joint_step
        env.close()
        return np.array(q), infos, step

    q_plain, i_plain, step = run(False, 0.0)
    q_zero, i_zero, _ = run(True, 0.0)
    np.testing.assert_array_equal(q_zero, q_plain)  # zero: the peer to the bit
    for x, y in zip(i_zero, i_plain, strict=True):
        np.testing.assert_array_equal(x["baseline_action"], y["baseline_action"])
    held, infos, _ = run(True, a_j)
    added, _, _ = run(False, a_j)
    want = scale * a_j * step
    assert abs((held - q_zero)[-10:] - want).max() < 0.05 * want  # held
    assert abs((added - q_zero)[-10:]).max() < 0.05 * want  # undone by the integral
    for info in infos:  # the joint entries are in the setpoint, not in the residual
        assert np.all(info["residual"][1:] == 0.0)


@pytest.mark.parametrize("retraction", [False, True])
def test_a_slowing_feed_correction_still_ends_the_path(retraction):
    """The feed's correction is dropped on the step where the base's feed reaches
    max_feed: a policy that keeps slowing the feed ends the episode with the path instead
    of approaching its end in ever shorter steps until the step limit."""
    env = gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", action_mode="residual_full",
                   allow_retraction=retraction)
    env.reset(seed=0)
    u = env.unwrapped
    slow = np.zeros(env.action_space.shape)
    slow[0] = -1.0
    pace = 1.0 - u.action_config.residual_scale / (1.0 if retraction else 2.0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(slow)
        steps += 1
        if term or trunc:
            break
        assert info["residual"][0] == -u.action_config.residual_scale
    assert term and not trunc and u.physics.feed == u.physics.max_feed
    assert steps == math.ceil(u.physics.max_feed / (pace * u.feed_step) - 1e-9)
    assert info["residual"][0] == 0.0  # the last step: the base's feed, uncorrected


def test_residual_options_are_validated():
    with pytest.raises(ValueError, match="action_mode"):
        CDSLMEnv(backend="kinematic", action_mode="residual")
    for bad in (0.0, -0.1, 2.5, math.nan):
        with pytest.raises(ValueError, match="residual_scale"):
            CDSLMEnv(backend="kinematic", action_mode="residual_full", residual_scale=bad)
    with pytest.raises(ValueError, match="residual_scale = 0.5 has no effect"):
        CDSLMEnv(backend="kinematic", residual_scale=0.5)
    with pytest.raises(ValueError, match="residual_base"):
        CDSLMEnv(backend="kinematic", action_mode="residual_full", residual_base="pid")
    with pytest.raises(ValueError, match="needs action_mode='residual_full'"):
        CDSLMEnv(backend="kinematic", action_mode="residual_terminal",
                 residual_base="integral")
    with pytest.raises(ValueError, match="needs action_mode='residual_full'"):
        CDSLMEnv(backend="kinematic", residual_base="integral")
    with pytest.raises(TypeError, match="observe_body must be a bool"):
        CDSLMEnv(backend="kinematic", observe_body="False")
    for base in ("exact", "retimed", "aimed"):
        with pytest.raises(ValueError, match="residual_setpoint=True needs residual_base"):
            CDSLMEnv(backend="kinematic", action_mode="residual_full", residual_base=base,
                     residual_setpoint=True)
    with pytest.raises(TypeError, match="residual_setpoint must be a bool"):
        CDSLMEnv(backend="kinematic", action_mode="residual_full", residual_base="integral",
                 residual_setpoint="yes")
    env = CDSLMEnv(backend="kinematic", action_mode="residual_terminal")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0]))


# ---------------------------------------------------------------- body observation
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_body_observation_entries_are_the_physics(backend):
    env = CDSLMEnv(backend=backend, observe_body=True)
    plain = CDSLMEnv(backend=backend)
    n = env.robot.n_sections
    s = env.observation_structure
    for name, size in (("body_joint_angles", 2 * n), ("body_joint_commands", 2 * n),
                       ("body_key_point_deviation", 3 * (n + 1)),
                       ("body_cable_slack", 4 * n)):
        assert s[name].stop - s[name].start == size
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 11 * n + 3
    obs, _ = env.reset(seed=0)
    plain.reset(seed=0)
    policy = YardstickPolicy(env)
    ix = env.sim.index
    for _ in range(60):
        obs, *_ = env.step(policy.action(env))
        o_plain, *_ = plain.step(policy.action(plain))
        # the default entries first, unchanged
        np.testing.assert_array_equal(obs[:o_plain.size], o_plain)
        assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
        d, m = env.data, env.metrics
        np.testing.assert_array_equal(obs[s["body_joint_angles"]],
                                      d.qpos[ix.joint_qpos].astype(np.float32))
        np.testing.assert_array_equal(obs[s["body_joint_commands"]],
                                      env.physics.q.astype(np.float32))
        dev = env.sim.key_points() - m.reference_key_points
        np.testing.assert_array_equal(obs[s["body_key_point_deviation"]],
                                      dev.ravel().astype(np.float32))
        slack = obs[s["body_cable_slack"]].reshape(n, 4)
        if backend == "mujoco":
            want = np.maximum(d.ctrl[ix.cable_actuators] - d.ten_length[ix.cable_tendons],
                              0.0)
        else:
            q = env.physics.q
            want = env.geometric_slack_many(q[0::2], q[1::2])
        np.testing.assert_array_equal(slack, want.astype(np.float32))
        # the terminal section's are the default observation's cable_slack
        np.testing.assert_array_equal(slack[-1], obs[s["cable_slack"]])
    if backend == "kinematic":
        np.testing.assert_array_equal(obs[s["body_joint_angles"]],
                                      obs[s["body_joint_commands"]])
    assert np.ptp(obs[s["body_key_point_deviation"]]) > 0


# ---------------------------------------------------------------- randomization
_FIELDS_CHANGED = {
    "current": {"wind"},
    "payload": {"body_mass", "body_ipos", "body_inertia", "body_iquat", "body_gravcomp"},
    "density": {"density", "body_gravcomp"},
    "cable_stiffness": {"actuator_gainprm", "actuator_biasprm"},
    "joint_damping": {"dof_damping"},
    "frictionloss": {"dof_frictionloss"},
    "pretension": {"actuator_biasprm"},
}
_MODEL_FIELDS = ("body_mass", "body_ipos", "body_inertia", "body_iquat", "body_gravcomp",
                 "actuator_gainprm", "actuator_biasprm", "dof_damping", "dof_frictionloss")


def _model_fields(model) -> dict:
    out = {name: getattr(model, name).copy() for name in _MODEL_FIELDS}
    out["wind"], out["density"] = model.opt.wind.copy(), np.array(model.opt.density)
    return out


def _changed(a: dict, b: dict) -> set:
    return {k for k in a if not np.array_equal(a[k], b[k])}


@pytest.fixture(scope="module")
def nominal_fields():
    env = CDSLMEnv()
    env.reset(seed=0)
    return _model_fields(env.model), env.physics.tip_body


@pytest.mark.parametrize("field", sorted(_FIELDS_CHANGED))
def test_each_randomized_field_changes_the_model_field_it_claims(field, nominal_fields):
    nominal, tip = nominal_fields
    value = PRESETS["default"].__dict__[field]
    env = CDSLMEnv(randomize={field: value})
    _, info = env.reset(seed=1)
    draw = info["physics_draw"]
    now = _model_fields(env.model)
    assert _changed(nominal, now) == _FIELDS_CHANGED[field]
    m, ix = env.model, env.sim.index
    joints, cables = ix.joint_dof, ix.cable_actuators.ravel()
    if field == "current":
        np.testing.assert_allclose(np.linalg.norm(m.opt.wind), draw["current_speed"])
        assert 0 < draw["current_speed"] <= value
    elif field == "payload":
        assert m.body_mass[tip] == pytest.approx(nominal["body_mass"][tip] + draw["payload"])
        # the link's buoyancy force is kept: gravcomp x mass
        assert m.body_gravcomp[tip] * m.body_mass[tip] == pytest.approx(
            nominal["body_gravcomp"][tip] * nominal["body_mass"][tip])
        assert _changed({k: v[tip] for k, v in nominal.items() if k.startswith("body")},
                        {k: v[tip] for k, v in now.items() if k.startswith("body")}) == \
            _FIELDS_CHANGED["payload"]
    elif field == "density":
        f = draw["water_density"] / nominal["density"]
        assert abs(f - 1) <= value
        np.testing.assert_allclose(m.body_gravcomp, nominal["body_gravcomp"] * f)
    elif field == "cable_stiffness":
        kp = m.actuator_gainprm[cables, 0]
        np.testing.assert_allclose(kp, nominal["actuator_gainprm"][cables, 0]
                                   * draw["cable_stiffness_scale"])
        np.testing.assert_allclose(m.actuator_biasprm[cables, 1], -kp)
        # the same pretension on the straight cable: kp' (h - ctrl) - bias0 = T0
        o = env.robot.disc_spacing - ix.rest_straight
        t0 = nominal["actuator_gainprm"][cables, 0] * o
        np.testing.assert_allclose(kp * o - m.actuator_biasprm[cables, 0], t0, rtol=1e-9)
    elif field == "joint_damping":
        f = m.dof_damping[joints] / nominal["dof_damping"][joints]
        assert np.all(np.abs(f - 1) <= value) and np.ptp(f) < 1e-12
        np.testing.assert_array_equal(m.dof_damping[joints], draw["joint_damping"])
    elif field == "frictionloss":
        fr = m.dof_frictionloss[joints]
        assert np.all((fr >= 0) & (fr <= value)) and np.ptp(fr) > 0
    elif field == "pretension":
        o = env.robot.disc_spacing - ix.rest_straight
        kp = m.actuator_gainprm[cables, 0]
        np.testing.assert_allclose(kp * o - m.actuator_biasprm[cables, 0], draw["pretension"])
    env.close()


def _rollout(env, seed, steps=30):
    obs, info = env.reset(seed=seed)
    policy = YardstickPolicy(env)
    out = [obs]
    for _ in range(steps):
        obs, r, *_ = env.step(policy.action(env))
        out.append(np.append(obs, r))
    return info.get("physics_draw"), np.concatenate(out)


def test_randomization_same_seed_same_draw_and_rollout():
    a, b = CDSLMEnv(randomize="default"), CDSLMEnv(randomize="default")
    draw_a, roll_a = _rollout(a, 7)
    draw_b, roll_b = _rollout(b, 7)
    assert draw_a == draw_b
    np.testing.assert_array_equal(roll_a, roll_b)
    draw_c, roll_c = _rollout(b, 8)
    assert draw_c != draw_a
    assert draw_c["payload"] != draw_a["payload"]
    nominal = CDSLMEnv()
    _, roll_n = _rollout(nominal, 7)
    assert not np.array_equal(roll_n, roll_a)  # the draw changes the dynamics


def test_randomization_restores_the_nominal_model(nominal_fields):
    nominal, _ = nominal_fields
    env = CDSLMEnv(randomize="default")
    for seed in (1, 2, 3):  # draws do not accumulate
        env.reset(seed=seed)
        assert _changed(nominal, _model_fields(env.model))
    _, info = env.reset(seed=4, options={"randomize": False})
    assert "physics_draw" not in info
    assert not _changed(nominal, _model_fields(env.model))
    # the nominal episode's rollout is the plain env's, to the bit
    _, roll = _rollout(CDSLMEnv(), 4)
    env.reset(seed=4, options={"randomize": False})
    policy = YardstickPolicy(env)
    out = [env.physics.obs]
    for _ in range(30):
        obs, r, *_ = env.step(policy.action(env))
        out.append(np.append(obs, r))
    np.testing.assert_array_equal(np.concatenate(out), roll)


def test_randomization_refused_where_it_cannot_apply():
    with pytest.raises(ValueError, match="backend='mujoco'"):
        CDSLMEnv(backend="kinematic", randomize="default")
    CDSLMEnv(backend="kinematic", randomize="off")  # the default is fine
    with pytest.raises(ValueError, match="water=True"):
        CDSLMEnv(water=False, randomize={"current": 0.1})
    for field, bad in (("current", -0.1), ("payload", 6.0), ("density", 0.6),
                       ("cable_stiffness", 1.0), ("frictionloss", math.inf),
                       ("pretension", 1.5), ("joint_damping", -1)):
        with pytest.raises(ValueError, match=f"RandomizationConfig.{field}"):
            RandomizationConfig(**{field: bad})
    with pytest.raises(ValueError, match="unknown fields"):
        CDSLMEnv(randomize={"gravity": 0.1})
    with pytest.raises(ValueError, match="randomize must be one of"):
        CDSLMEnv(randomize="wild")
    with pytest.raises(TypeError, match="randomize"):
        CDSLMEnv(randomize=3)
    # the bools: what YAML makes of "off" / "on" (--env-kwargs randomize:off)
    from agents.common import parse_key_values

    assert parse_key_values(["randomize:off"]) == {"randomize": False}
    assert CDSLMEnv(backend="kinematic", randomize=False).randomization == PRESETS["off"]
    assert CDSLMEnv(randomize=True).randomization == PRESETS["default"]


def test_yaml_config_maps_to_the_new_options():
    cfg = load_env_config(Path(__file__).parents[1] / "configs" / "tipfollow_random_dr.yaml")
    env = cfg.make().unwrapped
    assert env.randomization == PRESETS["default"] and env.task.random_path
    _, info = env.reset(seed=0)
    assert set(info["physics_draw"]) >= {"current", "payload", "water_density"}
    cfg = load_env_config({"env_id": "cdslm_gym/TipFollow-v0", "env_kwargs": {
        "backend": "mujoco", "randomize": {"payload": 0.1},
        "action": {"action_mode": "residual_full", "residual_scale": 0.5},
        "observation": {"observe_body": True}}})
    env = cfg.make().unwrapped
    assert env.randomization == RandomizationConfig(payload=0.1)
    assert env.action_config.residual_scale == 0.5 and env.observe_body
    assert env.action_space.shape == (1 + 2 * env.robot.n_sections,)


# ---------------------------------------------------------------- checkers
@pytest.mark.parametrize("kw", [
    {"action_mode": "residual_terminal", "observe_body": True, "randomize": "default"},
    {"action_mode": "residual_full", "backend": "kinematic", "observe_body": True},
    {"action_mode": "residual_full", "backend": "kinematic", "observe_body": True,
     "observe_history": 2},
    {"backend": "kinematic", "observe_feed_remaining": True, "observe_history": 1},
    {"backend": "kinematic", "observe_section_exits": True, "observe_body": True},
])
def test_env_checker_passes_for_the_new_modes(kw):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("cdslm_gym/TipFollow-v0", **kw)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check(env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("backend, body", [("kinematic", False), ("mujoco", True)])
def test_observe_history_appends_the_earlier_frames_newest_first(backend, body):
    """``observe_history=h``: the observation is the plain one (that of the same env
    without history, to the bit) followed by the h before it, newest first; at reset h
    copies of the reset observation; the structure names each frame's entries, with the
    plain entries' bounds."""
    h = 3
    kw = {"backend": backend, "observe_body": body, "max_feed": 0.06}
    env = gym.make("cdslm_gym/TipFollow-v1", observe_history=h, **kw)
    plain = gym.make("cdslm_gym/TipFollow-v1", **kw)
    d = plain.observation_space.shape[0]
    assert env.observation_space.shape == (d * (h + 1),)
    np.testing.assert_array_equal(env.observation_space.low[d:2 * d], plain.observation_space.low)
    s, p = env.unwrapped.observation_structure, plain.unwrapped.observation_structure
    for name, sl in p.items():
        assert s[name] == sl
        assert s[f"{name}[t-{h}]"] == slice(sl.start + h * d, sl.stop + h * d)
    frames = [plain.reset(seed=4)[0]]
    obs, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs, np.tile(frames[0], h + 1))
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, _, term, trunc, _ = env.step(a)
        o, _, pterm, ptrunc, _ = plain.step(a)
        assert (term, trunc) == (pterm, ptrunc)
        frames.insert(0, o)
        want = (frames + [frames[-1]] * h)[:h + 1]
        np.testing.assert_array_equal(obs, np.concatenate(want))
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    with pytest.raises(ValueError, match="observe_history"):
        gym.make("cdslm_gym/TipFollow-v1", backend="kinematic", observe_history=17)


@pytest.mark.parametrize("env_id, kw", [
    ("cdslm_gym/TipFollow-v1", {"backend": "kinematic", "max_feed": 0.0375}),
    ("cdslm_gym/TipFollow-v1", {"backend": "mujoco", "observe_body": True,
                                "max_feed": 0.0375, "action_mode": "residual_full"}),
    ("cdslm_gym/ObstacleCourse-v1", {"backend": "kinematic", "num_courses": 1}),
])
def test_observe_feed_remaining_is_the_feed_left_capped_at_two_steps(env_id, kw):
    """``observe_feed_remaining``: the observation is the plain one (to the bit) and then
    ``min(max_feed - feed, 2 feed_step)``, here measured from the env's own feed and max
    feed; 2 steps until the last two, then the partial last step's remainder, then 0."""
    env = gym.make(env_id, observe_feed_remaining=True, **kw)
    plain = gym.make(env_id, **kw)
    s = env.unwrapped.observation_structure
    d = plain.observation_space.shape[0]
    step = env.unwrapped.action_config.feed_step
    assert s["feed_remaining"] == slice(d, d + 1) and env.observation_space.shape == (d + 1,)
    assert env.observation_space.low[-1] == 0.0
    assert env.observation_space.high[-1] == np.float32(2 * step)
    obs, _ = env.reset(seed=5)
    o, _ = plain.reset(seed=5)
    policy = YardstickPolicy(env)
    seen = []
    while True:
        np.testing.assert_array_equal(obs[:d], o)
        u = env.unwrapped
        want = min(u.max_feed - u.physics.feed, 2 * step)
        assert obs[-1] == np.float32(want) and env.observation_space.contains(obs)
        seen.append(float(obs[-1]))
        # the baseline's action (a zero correction in the residual mode) to the end
        a = (np.zeros(env.action_space.shape) if "residual" in kw.get("action_mode", "")
             else policy.action(u))
        obs, _, term, trunc, _ = env.step(a)
        o, _, pterm, ptrunc, _ = plain.step(a)
        assert (term, trunc) == (pterm, ptrunc)
        if term or trunc:
            break
    np.testing.assert_array_equal(obs[:d], o)
    assert obs[-1] == 0.0 and term
    assert seen[0] == pytest.approx(2 * step)
    # the last two steps before the end are the only ones that see less than two
    assert sum(v < 2 * step - 1e-9 for v in seen) <= 2


def test_observe_section_exits_marks_where_the_reference_starts_to_bend_a_section():
    """``observe_section_exits``: the plain observation (to the bit), then the feed to the
    next multiple of L and since the last one, capped at two steps; the feeds where both
    are 0 are exactly those where a section still straight in the exact reference bends
    one step later (the record replayed into it), and the entries count the steps
    between."""
    kw = {"backend": "kinematic", "random_path": True}
    env = gym.make("cdslm_gym/TipFollow-v1", observe_section_exits=True, **kw)
    plain = gym.make("cdslm_gym/TipFollow-v1", **kw)
    u = env.unwrapped
    step, link = u.action_config.feed_step, u.robot.link_length
    s = u.observation_structure
    assert list(s)[-2:] == ["feed_to_section_exit", "feed_since_section_exit"]
    obs, _ = env.reset(seed=3)
    o, _ = plain.reset(seed=3)
    policy, follower = YardstickPolicy(env), u.baseline_follower()
    d = o.shape[0]
    at_exit, bends = [], []
    while True:
        np.testing.assert_array_equal(obs[:d], o)
        assert env.observation_space.contains(obs)
        f = u.physics.feed
        to_exit, since = obs[s["feed_to_section_exit"]][0], obs[s["feed_since_section_exit"]][0]
        if to_exit == 0.0 and since == 0.0:
            at_exit.append(round(f / link, 9))
        # a section straight now and bent one step on: the reference starts to bend it
        now = follower.joint_angles(f).reshape(-1, 2)
        nxt = follower.joint_angles(min(f + step, u.max_feed)).reshape(-1, 2)
        if np.any(np.all(now == 0.0, axis=1) & np.any(nxt != 0.0, axis=1)) and f > 0:
            bends.append(round(f / link, 9))
        if 0.0 < to_exit < 2 * step:
            assert to_exit == np.float32(np.ceil(f / link - 1e-9) * link - f)
        if 0.0 < since < 2 * step:
            assert since == np.float32(f - np.floor(f / link + 1e-9) * link)
        a = policy.action(u)
        obs, _, term, trunc, _ = env.step(a)
        o, *_ = plain.step(a)
        if term or trunc:
            break
    assert at_exit == [1.0, 2.0, 3.0, 4.0] and bends == at_exit


def test_vector_env_falls_back_for_the_new_options():
    with pytest.warns(UserWarning, match="observe_history=2 is not batched"):
        venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                            observe_history=2)
    venv.close()
    with pytest.warns(UserWarning, match="observe_body=True is not batched"):
        venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                            observe_body=True)
    assert isinstance(venv, gym.vector.SyncVectorEnv)
    venv.close()
    with pytest.warns(UserWarning, match="observe_section_exits=True is not batched"):
        venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                            observe_section_exits=True)
    venv.close()
    with pytest.warns(UserWarning, match="observe_feed_remaining=True is not batched"):
        venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                            observe_feed_remaining=True)
    venv.close()
    assert mujoco.mjtDisableBit  # mujoco imported for the model's fields


def test_docstring_body_table_matches_the_structure():
    import re

    env = CDSLMEnv(backend="kinematic", observe_body=True)
    n = env.robot.n_sections
    doc = CDSLMEnv.__doc__
    sizes = {"2n": 2 * n, "3(n+1)": 3 * (n + 1), "4n": 4 * n}
    body = {k: sl for k, sl in env.observation_structure.items() if k.startswith("body_")}
    assert len(body) == 4
    for name, sl in body.items():
        size = re.search(rf"\| {name} \| (\S+) \|", doc).group(1)
        assert sizes[size] == sl.stop - sl.start, name
    assert "``11 n + 3`` entries" in doc
    assert sum(sl.stop - sl.start for sl in body.values()) == 11 * n + 3


# ---------------------------------------------------------------- the relative reward
@pytest.mark.parametrize("env_id, kw", [
    ("cdslm_gym/TipFollow-v0", dict(backend="kinematic", action_mode="residual_terminal",
                                    random_path=True, num_paths=3)),
    ("cdslm_gym/TipFollow-v1", dict(backend="mujoco", action_mode="residual_full",
                                    residual_base="integral", randomize="default",
                                    max_feed=0.3)),
])
def test_relative_reward_is_the_reward_less_the_bases_own(env_id, kw):
    """``relative_reward``: a zero correction earns 0 at every step, to the bit, and
    plays the base's episode; a correction earns its reward less the base's at the same
    step of the same world and physics draw (a plain env of the same kwargs, reset with
    the episode's seed, running the base alone, gives that base reward)."""
    env = gym.make(env_id, relative_reward=True, **kw)
    plain = gym.make(env_id, **kw)
    zero = np.zeros(env.action_space.shape)
    rng = np.random.default_rng(1)
    for episode in range(2):
        _, info = env.reset(seed=7 if episode == 0 else None)
        base_rewards = list(env.unwrapped._base_rewards)
        assert len(base_rewards) > 5
        plain.reset(seed=info["episode_seed"])  # the same episode, the base alone
        want = []
        while True:
            _, r, term, trunc, _ = plain.step(zero)
            want.append(r)
            if term or trunc:
                break
        assert base_rewards == want
        steps = 0
        while True:
            a = zero if episode == 0 else rng.uniform(-1, 1, env.action_space.shape)
            _, r, term, trunc, info = env.step(a)
            if episode == 0:
                assert r == 0.0
            total = sum(info[f"reward_{n}"] for n in
                        ("tip", "body", "progress", "collision", "limit", "ctrl"))
            assert r == pytest.approx(total - info["base_reward"], abs=1e-9)
            steps += 1
            if term or trunc:
                break
        if episode == 0:
            assert steps == len(base_rewards)
    env.close()
    plain.close()


def test_relative_reward_world_is_the_plain_envs_of_its_seed():
    """The base's run (the second env) and the episode meet the same world: the episode
    with a zero correction has the base's rewards step by step."""
    kw = dict(backend="kinematic", action_mode="residual_terminal", random_path=True,
              num_paths=4)
    env = gym.make("cdslm_gym/TipFollow-v0", relative_reward=True, **kw).unwrapped
    env.reset(seed=11)
    shadow = env._shadow
    assert np.array_equal(shadow.path.vertices, env.path.vertices)
    assert shadow.relative_reward is False
    env.close()
    assert env._shadow is None


def test_relative_reward_options_are_checked():
    with pytest.raises(ValueError, match="relative_reward=True needs a residual action mode"):
        gym.make("cdslm_gym/TipFollow-v0", backend="kinematic", relative_reward=True)
    with pytest.raises(TypeError, match="relative_reward"):
        gym.make("cdslm_gym/TipFollow-v0", backend="kinematic",
                 action_mode="residual_terminal", relative_reward="yes")
    with pytest.warns(UserWarning, match="relative_reward=True is not batched"):
        venv = gym.make_vec("cdslm_gym/TipFollow-v0", num_envs=2, backend="kinematic",
                            action_mode="residual_terminal", relative_reward=True)
    venv.close()
