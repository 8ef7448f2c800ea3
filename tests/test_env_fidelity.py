"""Issue #13 on the env side: the tensioned drive and the paper's control period in the
envs, the -v1 ids and their Version History, the drive's info, the feed limited by the
racks' rate, and ``cdslm-gym physics``."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cdslm_gym  # noqa: F401
from cdslm_gym.envs import CDSLMEnv, PhysicsConfig
from cdslm_gym.envs.baseline import YardstickPolicy
from cdslm_gym.envs.config import PHYSICS_VERSIONS
from cdslm_gym.envs.tasks.obstacle_course import ObstacleCourseEnv
from cdslm_gym.envs.tasks.reach import ReachEnv
from cdslm_gym.envs.tasks.tip_follow import TipFollowEnv

TASKS = {"TipFollow": CDSLMEnv, "ObstacleCourse": ObstacleCourseEnv, "Reach": ReachEnv}
V1 = dict(drive="tensioned", control_period="paper", timestep=0.008)


def _history(cls) -> dict[str, str]:
    """The docstring's Version History entries by version."""
    text = cls.__doc__.split("## Version History", 1)[1]
    entries = re.split(r"\n\s*\* (v\d+):", "\n" + text)
    return {entries[i]: entries[i + 1] for i in range(1, len(entries) - 1, 2)}


@pytest.mark.parametrize("task", TASKS)
def test_version_history_matches_registry(task):
    history = _history(TASKS[task])
    registered = {v for v in PHYSICS_VERSIONS if f"cdslm_gym/{task}-{v}" in gym.registry}
    assert set(history) == registered == {"v0", "v1"}
    for version, physics in PHYSICS_VERSIONS.items():
        spec = gym.spec(f"cdslm_gym/{task}-{version}")
        for key, value in physics.items():  # the docstring names every changed default
            assert spec.kwargs[key] == value
            named = (f'``{key}="{value}"``' if isinstance(value, str)  # numbers apart from
                     else f"``{key}`` {value!r}")  # their name: doc tests read name=number
            assert named in history[version]
        kin = gym.spec(f"cdslm_gym/{task}Kinematic-{version}")  # the per-backend id too
        assert kin.kwargs == {**spec.kwargs, "backend": "kinematic"}
    assert PHYSICS_VERSIONS["v1"] == V1


def test_v1_makes_with_documented_defaults():
    env = gym.make("cdslm_gym/TipFollow-v1").unwrapped
    cfg = env.physics_config
    assert (cfg.drive, cfg.control_period, cfg.timestep, cfg.control_substeps) == \
        ("tensioned", 0.16, 0.008, 20)
    assert env.control_period == pytest.approx(0.16)
    assert env.sim.physics.feedforward and env.sim.physics.pretension == 300.0
    assert env.sim.n_substeps == 20
    v0 = gym.make("cdslm_gym/TipFollow-v0").unwrapped.physics_config
    assert (v0.drive, v0.control_period, v0.timestep) == ("pair", 0.02, 0.004)
    env.close()


def test_config_checks():
    assert PhysicsConfig(control_period="paper").control_substeps == 40
    with pytest.raises(ValueError, match="control_period"):
        PhysicsConfig(control_period=0.021)
    with pytest.raises(ValueError, match="control_period"):
        PhysicsConfig(control_period="fast")
    with pytest.raises(ValueError, match="tensioned drive only"):
        PhysicsConfig(drive="pair", drive_options={"motor_speed": 100.0})
    with pytest.raises(ValueError, match="unknown keys"):
        PhysicsConfig(drive="tensioned", drive_options={"stiffness": 1.0})
    with pytest.raises(ValueError, match="pretension"):
        PhysicsConfig(drive="tensioned", drive_options={"pretension": -1.0})
    assert PhysicsConfig(drive="pair", drive_options={"pretension": 80.0}) \
        .robot_physics().pretension == 80.0


def _baseline_episode(env, steps=None):
    pol = YardstickPolicy(env)
    obs, info = env.reset(seed=0)
    infos = [info]
    for _ in range(steps or 10_000):
        obs, _, term, _, info = env.step(pol.predict(obs)[0])
        infos.append(info)
        if term:
            break
    return infos


def test_info_has_tensions_and_limits():
    env = TipFollowEnv(max_feed=0.2, **V1)
    infos = _baseline_episode(env)
    for info in infos:
        t = info["cable_tensions"]
        assert t.shape == (7, 4) and np.all(t > 0.0)  # taut: the 300 N preload holds
        assert set(info["drive_limits"]) == {"speed", "travel", "torque", "slack", "tension"}
        assert info["feed_limited"] == 0 and info["feed_scale"] == 1.0
    assert infos[-1]["cable_tensions"] is not env.sim.cable_tensions()  # a copy
    np.testing.assert_array_equal(infos[-1]["cable_tensions"], env.sim.cable_tensions())
    # none in the kinematic backend (no drive) or with the v0 drives (their info unchanged)
    for kw in (dict(V1, backend="kinematic"), {}):
        info = TipFollowEnv(max_feed=0.2, **kw).reset(seed=0)[1]
        assert "cable_tensions" not in info and "feed_limited" not in info


def test_same_steady_state_at_both_periods():
    """The same commands (a bend, then held) reach the same configuration at 20 and 160 ms."""
    finals = []
    for period, hold in ((0.02, 400), (0.16, 50)):
        env = TipFollowEnv(max_feed=0.5, drive="tensioned", control_period=period,
                           action_mode="full")
        env.reset(seed=0)
        a = np.zeros(env.action_space.shape)
        a[0] = 1.0  # 6 mm per step
        for _ in range(70):  # to 0.42 m: sections 5..7 out of the guide
            env.step(a)
        a[0], a[-4:] = -1.0, (0.5, -0.3, 0.4, 0.2)
        env.step(a)
        a[-4:] = 0.0
        for _ in range(hold):  # held for 8 s
            env.step(a)
        finals.append((env.sim.joint_angles(), env.sim.key_points()))
        assert np.abs(env.sim.data.qvel).max() < 1e-4
    np.testing.assert_allclose(finals[0][0], finals[1][0], atol=1e-5)
    np.testing.assert_allclose(finals[0][1], finals[1][1], atol=3e-5)  # m


def test_feed_limited_by_rack_rate():
    speed = 60.0  # rad/s: 1.03 mm of rack per 0.16 s, slower than the spiral needs
    env = TipFollowEnv(max_feed=0.75, **V1, drive_options={"motor_speed": speed})
    per_rad = 0.018 / (2 * 84)  # Eq. 1, D / (2 I)
    max_step = speed * per_rad * env.control_period
    pol = YardstickPolicy(env)
    obs, _ = env.reset(seed=0)
    rack = env.sim.rack_displacements()
    limited, last = 0, 0
    for _ in range(600):
        feed0 = env.physics.feed
        obs, _, term, _, info = env.step(pol.predict(obs)[0])
        new = env.sim.rack_displacements()
        assert np.abs(new - rack).max() <= max_step * (1 + 1e-12)
        rack = new
        assert info["feed_limited"] in (last, last + 1)  # counted, step by step
        if info["feed_limited"] > last:
            limited += 1
            assert 0.0 <= info["feed_scale"] < 1.0
            assert env.physics.feed - feed0 < env.action_config.feed_step
        last = info["feed_limited"]
        if term:
            break
    assert limited > 0 and info["feed_limited"] == limited
    assert info["drive_limits"]["speed"] == 0  # the env's limit kept the drive within it
    assert term  # the spiral still completed, in more steps


@pytest.mark.parametrize("env_id", ["cdslm_gym/TipFollow-v1", "cdslm_gym/Reach-v1"])
def test_env_checker_v1(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    env.close()


def test_physics_command_quick(tmp_path, capsys):
    from cdslm_gym.tools.cli import main
    from cdslm_gym.tools.physics_table import GOAL

    assert main(["physics", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "explained within 10 %" in out
    import json

    data = json.loads((tmp_path / "physics.json").read_text())
    parts = data["parts"]
    assert parts["residual_share"] <= GOAL
    assert abs(parts["sum_mm"] - parts["total_mm"]) <= GOAL * parts["total_mm"]
    assert parts["parts_mm"]["backlash"] == 0.0
    assert (tmp_path / "physics.csv").exists()
