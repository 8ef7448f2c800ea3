"""agents.distill: the fit recovers a known map, the run folder is an SB3 policy that
agents.evaluate loads and whose actions are the fitted network's, and bad arguments are
refused before any work."""

import csv

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import cdslm_gym  # noqa: E402, F401
from agents import distill as dl  # noqa: E402
from agents.methods import agent_method, load_agent  # noqa: E402

CONFIG = "configs/tipfollow_residual_v1.yaml"
KW = ["residual_base:retimed", "num_paths:20"]


def test_the_fit_recovers_a_smooth_map():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6000, 6)) * [1.0, 10.0, 0.01, 1.0, 1.0, 3.0] + 5.0
    x = (obs - 5.0) / [1.0, 10.0, 0.01, 1.0, 1.0, 3.0]
    a = rng.normal(size=(6, 4)) * 0.5
    act = np.hstack([np.full((6000, 1), 0.3), 0.8 * np.tanh(x @ a)]).astype(np.float32)
    groups = np.repeat(np.arange(60), 100)
    weights, mean, var, fig = dl.fit_mean(obs, act, groups, net_arch=(32, 32), epochs=60,
                                          seed=0)
    assert fig["val_r2"] > 0.97
    pred = dl.MLPMean(weights, mean, var)(obs)
    assert np.all(pred[:, 0] == 0.0)  # the feed's output is held at 0
    r2 = 1 - np.mean((pred[:, 1:] - act[:, 1:]) ** 2) / np.mean(act[:, 1:].var(0))
    assert r2 > 0.97


def test_a_distilled_run_is_a_policy_that_evaluate_loads(tmp_path):
    out = tmp_path / "run"
    assert dl.main(["--config", dl_config(), "--env-kwargs", *KW, "--episodes", "3",
                    "--rounds", "2", "--iterations", "2", "--epochs", "3", "--workers", "1",
                    "--net-arch", "16", "16", "--seed", "1", "--out", str(out)]) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["status"] == "complete" and cfg["method"] == "distilled"
    assert cfg["distill"]["reset_seeds"] == [100_000, 100_002]
    rows = list(csv.DictReader(open(out / "distill.csv")))
    assert [r["round"] for r in rows] == ["0", "1"]
    assert int(rows[-1]["env_steps"]) == cfg["trained_timesteps"]
    env = gym.make(cfg["env"]["env_id"], **cfg["env"]["env_kwargs"])
    lengths = 0
    for seed in (100_000, 100_001, 100_002):  # the base's episodes: the teacher's lengths
        env.reset(seed=seed)
        done = False
        while not done:
            *_, term, trunc, _ = env.step(np.zeros(15, np.float32))
            done, lengths = term or trunc, lengths + 1
    # each round: 3 episodes, 2 runs each
    assert [int(r["env_steps"]) for r in rows] == [2 * lengths, 4 * lengths]
    agent = load_agent(out)
    assert agent.name == "distilled (run)"
    predict = agent_method(agent).bind(env)
    # the numpy copy that teaches DAgger's rounds is the SB3 policy
    pol = agent.model.policy
    linears = [m for m in pol.mlp_extractor.policy_net if hasattr(m, "weight")]
    weights = [(m.weight.detach().numpy(), m.bias.detach().numpy())
               for m in [*linears, pol.action_net]]
    stats = np.load(out / "vecnormalize.npz")
    copy = dl.MLPMean(weights, stats["obs_mean"], stats["obs_var"])
    obs, _ = env.reset(seed=5)
    for _ in range(20):
        a = predict(obs)
        assert a[0] == 0.0
        np.testing.assert_allclose(a, copy(obs), rtol=0, atol=1e-5)
        obs, *_ = env.step(a)


def test_the_output_scale_is_the_best_on_untaught_episodes(tmp_path):
    """--output-scales: the run keeps the scale with the least pooled tip RMSE over the
    validation episodes (reset seeds seed * 100000 + 50000 + i, never taught), and the
    saved policy's own closed-loop runs of those episodes give that scale's row again."""
    out = tmp_path / "run"
    assert dl.main(["--config", dl_config(), "--env-kwargs", *KW, "--episodes", "2",
                    "--rounds", "1", "--iterations", "2", "--epochs", "3", "--workers", "1",
                    "--net-arch", "16", "--seed", "2", "--output-scales", "0.5", "1",
                    "2", "--validation-episodes", "2", "--out", str(out)]) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    d = cfg["distill"]
    assert d["validation_seeds"] == [250_000, 250_001] and d["output_scales"] == [0.5, 1, 2]
    rows = list(csv.DictReader(open(out / "output_scale.csv")))
    assert [float(r["output_scale"]) for r in rows] == [0.5, 1.0, 2.0]
    rmse = {float(r["output_scale"]): float(r["tip_rmse_mm"]) for r in rows}
    assert d["output_scale"] == min(rmse, key=rmse.get)
    assert len(set(rmse.values())) == 3  # the scales did change the runs
    env = gym.make(cfg["env"]["env_id"], **cfg["env"]["env_kwargs"])
    predict = agent_method(load_agent(out)).bind(env)
    sq = []
    for seed in (250_000, 250_001):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            a = np.zeros(15, np.float32)
            a[1:] = np.clip(np.asarray(predict(obs), np.float32)[1:], -1, 1)
            obs, _, term, trunc, info = env.step(a)
            sq.append(info["tip_error"] ** 2)
            done = term or trunc
    assert 1e3 * np.sqrt(np.mean(sq)) == pytest.approx(rmse[d["output_scale"]], rel=1e-4)


def test_the_mpc_teacher_distils_into_a_run(tmp_path):
    out = tmp_path / "run"
    v0 = str(__import__("pathlib").Path(dl_config()).parent / "tipfollow_residual_v0.yaml")
    assert dl.main(["--config", v0, "--teacher", "mpc", "--teacher-kwargs", "candidates:4",
                    "iterations:1", "--episodes", "2", "--rounds", "1", "--epochs", "2",
                    "--workers", "1", "--net-arch", "8", "--seed", "2", "--out",
                    str(out)]) == 0
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["distill"]["teacher"] == "mpc"
    assert cfg["distill"]["teacher_kwargs"] == {"candidates": 4, "iterations": 1}
    # each step's look-ahead: horizon 2 x (4 candidates x 1 iteration + the zero one)
    assert cfg["distill"]["lookahead_periods"] == 10 * cfg["trained_timesteps"]
    rows = list(csv.DictReader(open(out / "distill.csv")))
    assert int(rows[0]["env_steps"]) == cfg["trained_timesteps"] > 0
    assert load_agent(out).name == "distilled (run)"


def dl_config():
    from pathlib import Path

    return str(Path(__file__).resolve().parent.parent / CONFIG)


@pytest.mark.parametrize("kwargs, match", [
    (dict(env_kwargs={"action_mode": "full"}), "action_mode must be 'residual_full'"),
    (dict(backend="kinematic"), "mujoco backend"),
    (dict(teacher="pid"), "teacher must be one of"),
    (dict(teacher_kwargs={"horizon": 2}), "teacher_kwargs are the MPC teacher's"),
    (dict(teacher="mpc"), "residual_base='integral' or 'exact'"),
    (dict(teacher="mpc", env_kwargs={"residual_base": "exact"}, teacher_kwargs={
        "horizon": 0}), "horizon"),
    (dict(seed=100), "seed"),
    (dict(episodes=0), "episodes"),
    (dict(rounds=21), "rounds"),
    (dict(gain=0.0), "gain"),
    (dict(net_arch=()), "net_arch"),
    (dict(net_arch=(64, 0)), r"net_arch\[1\]"),
    (dict(workers=0), "workers"),
    (dict(output_scales=[0.5, 0.0]), r"output_scales\[1\]"),
    (dict(output_scales=[2.5]), r"output_scales\[0\]"),
    (dict(output_scales=[]), "at least one scale"),
    (dict(output_scales=[1.0], validation_episodes=0), "validation_episodes"),
    (dict(output_scales=[1.0], episodes=60_000), "at most 50000"),
])
def test_bad_arguments_are_refused_before_any_work(tmp_path, kwargs, match):
    out = tmp_path / "run"
    env_kwargs = {"residual_base": "retimed", **kwargs.pop("env_kwargs", {})}
    with pytest.raises((ValueError, TypeError), match=match):
        dl.distill(config=dl_config(), env_kwargs=env_kwargs, out=out, **kwargs)
    assert not out.exists() and not (tmp_path / "run.incomplete").exists()
