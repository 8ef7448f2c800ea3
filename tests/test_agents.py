"""The training, evaluation and comparison scripts (agents/): smoke runs with tiny networks
on short episodes, the baseline against the core, and the RL Zoo path."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import cdslm_gym  # noqa: E402
from agents import compare as compare_cli  # noqa: E402
from agents import evaluate as ev  # noqa: E402
from agents import train as tr  # noqa: E402
from agents.common import (  # noqa: E402
    HYPERPARAMS_DIR,
    REPO_ROOT,
    load_hyperparams,
    prepare_hyperparams,
    resolve_env,
)
from cdslm_gym.core.paths import spiral_path  # noqa: E402
from cdslm_gym.tipfollow import follow_path  # noqa: E402

KINEMATIC = REPO_ROOT / "configs" / "tipfollow_spiral_kinematic.yaml"
SHORT = {"max_feed": 0.12}  # 20 steps at full feed: short episodes, fast smoke runs
TINY = {
    "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 32, "n_epochs": 1,
            "policy_kwargs": {"net_arch": [8]}},
    "sac": {"learning_starts": 64, "buffer_size": 1000, "batch_size": 32,
            "policy_kwargs": {"net_arch": [8]}},
    "td3": {"learning_starts": 64, "buffer_size": 1000, "batch_size": 32,
            "policy_kwargs": {"net_arch": [8]}},
}


def tiny_run(algo, out, *, seed=0, timesteps=256):
    """Train a tiny run; return its folder and the trained model as it was in memory."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Keep(BaseCallback):
        def _on_step(self):
            return True

    keep = Keep()
    run = tr.train(algo, config=KINEMATIC, env_kwargs=SHORT, overrides=TINY[algo],
                   seed=seed, timesteps=timesteps, out=out, eval_freq=128, eval_episodes=1,
                   save_freq=128, progress_bar=False, callbacks=[keep])
    return run, keep.model


@pytest.fixture(scope="module")
def ppo_trained(tmp_path_factory):
    return tiny_run("ppo", tmp_path_factory.mktemp("runs") / "ppo")


@pytest.fixture(scope="module")
def ppo_run(ppo_trained):
    return ppo_trained[0]


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_train_smoke_saves_and_reloads(algo, tmp_path, ppo_trained):
    run, trained = ppo_trained if algo == "ppo" else tiny_run(algo, tmp_path / algo)
    for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "learning_curve.csv",
                 "learning_curve.png", "eval/evaluations.npz", "best/best_model.zip",
                 "best/vecnormalize.pkl", "monitor/0.monitor.csv"):
        assert (run / name).is_file(), name
    assert list((run / "checkpoints").glob(f"{algo}_*_steps.zip"))
    assert list((run / "tb").iterdir())
    cfg = tr.load_run_config(run)
    assert cfg["algo"] == algo and cfg["seed"] == 0 and cfg["timesteps"] == 256
    assert cfg["env"]["env_id"] == "cdslm_gym/TipFollow-v0"
    assert cfg["env"]["env_kwargs"] == {"backend": "kinematic", "max_feed": 0.12,
                                        "feed_step": 0.006}
    assert cfg["hyperparams"]["policy_kwargs"] == {"net_arch": [8]}
    assert cfg["versions"]["stable_baselines3"] and cfg["trained_timesteps"] >= 256
    with open(run / "learning_curve.csv") as fh:
        t = [int(row["timesteps"]) for row in csv.DictReader(fh)]
    assert t and t == sorted(t) and t[-1] <= cfg["trained_timesteps"]

    # the saved model and statistics, loaded as evaluate loads them, act as the trained ones
    env = resolve_env(config=cfg["env"]).make()
    obs = [env.reset(seed=s)[0] for s in range(3)]
    obs += [env.step(env.action_space.sample())[0] for _ in range(5)]
    reloaded = ev.agent_method(ev.load_agent(run)).bind(env)
    vn = trained.get_vec_normalize_env()
    for o in obs:
        a = trained.predict(vn.normalize_obs(o), deterministic=True)[0]
        np.testing.assert_array_equal(reloaded(o), a)
        assert a.shape == (3,) and np.all(np.abs(a) <= 1)


def test_train_on_the_batched_vector_env(tmp_path):
    """``vec_env="batched"``: the training envs are one TipFollowVectorEnv, episodes reach the
    learning curve with their tracking statistics, and evaluation (VecNormalize synced)
    runs."""
    import csv

    run = tr.train("ppo", config=KINEMATIC, env_kwargs=SHORT, overrides={**TINY["ppo"],
                   "n_envs": 4}, timesteps=512, out=tmp_path / "b", eval_freq=256,
                   eval_episodes=1, save_freq=0, progress_bar=False, vec_env="batched")
    with open(run / "learning_curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 4  # 20-step episodes, 4 envs, 512 steps
    assert all(float(r["tip_rmse_mm"]) > 0 and int(r["length"]) > 0 for r in rows)
    assert (run / "model.zip").exists()


def test_key_values_parse_python_and_yaml_spellings():
    from agents.common import parse_key_values

    assert parse_key_values(["num_courses:None", "a:null", "b:3", "c:0.5", "d:True",
                             "e:pipe"]) == {"num_courses": None, "a": None, "b": 3, "c": 0.5,
                                            "d": True, "e": "pipe"}


def test_same_seed_same_run(tmp_path, ppo_run):
    import torch

    again, _ = tiny_run("ppo", tmp_path / "again")
    m1, m2 = (ev.load_agent(r).model for r in (ppo_run, again))
    for (k, p1), p2 in zip(m1.policy.state_dict().items(), m2.policy.state_dict().values(),
                           strict=True):
        assert torch.equal(p1, p2), k
    c1, c2 = ((r / "learning_curve.csv").read_text().splitlines() for r in (ppo_run, again))
    strip = lambda lines: [line.rsplit(",", 1)[0] for line in lines]  # noqa: E731 (wall time)
    assert strip(c1) == strip(c2)


def test_evaluate_writes_table_and_plots(tmp_path, ppo_run):
    out = tmp_path / "report"
    rows = ev.evaluate(ppo_run, episodes=2, out=out)
    assert [r["method"] for r in rows] == [f"ppo ({ppo_run.name})", "baseline (exact)"]
    for r in rows:
        assert r["episodes"] == 2 and r["tip_max_mm"] >= r["tip_rmse_mm"] >= r["tip_mean_mm"] > 0
        assert 0 <= r["success_rate"] <= 1 and 0 <= r["progress"] <= 1 and r["policy_ms"] > 0
    base = rows[1]
    assert base["success_rate"] == 1 and base["progress"] == pytest.approx(1.0)
    assert base["tip_rmse_mm"] < 1e-3 and base["episode_length"] == 20
    report = (out / "report.md").read_text()
    assert "| method | tip RMSE (mm)" in report and "baseline (exact)" in report
    with open(out / "metrics.csv") as fh:
        assert [r["method"] for r in csv.DictReader(fh)] == [r["method"] for r in rows]
    with open(out / "steps.csv") as fh:
        steps = list(csv.DictReader(fh))
    assert len(steps) == sum(2 * (1 + r["episode_length"]) for r in rows)
    for png in ("trajectory_3d.png", "tip_error_vs_feed.png"):
        assert (out / png).stat().st_size > 10_000


def test_baseline_equals_the_core_in_the_kinematic_backend():
    core = follow_path(spiral_path(), step=0.006, n_steps=125, method="exact")
    setup = resolve_env("cdslm_gym/TipFollow-v0", backend="kinematic")
    (log,) = ev.run_episodes(setup, ev.baseline_method("exact"), [0])
    assert log.is_success and log.length == 125
    np.testing.assert_allclose(log.tip_error, core.tip_error, rtol=0, atol=1e-11)
    (row,) = ev.evaluate(None, "cdslm_gym/TipFollow-v0", backend="kinematic", episodes=1,
                         peers=())
    assert row["tip_rmse_mm"] == pytest.approx(1e3 * core.tip_rmse, rel=0, abs=1e-8)
    assert row["tip_max_mm"] == pytest.approx(1e3 * core.tip_error[1:].max(), rel=0, abs=1e-8)



@pytest.mark.parametrize("base, extra", [("exact", {}), ("integral", {}),
                                         ("integral", {"residual_setpoint": True})])
def test_scripted_methods_run_plainly_in_a_residual_env(base, extra):
    """On a residual config the baseline and the peers command plainly (the baseline's
    action added to the baseline's would be neither; a setpoint residual's option
    dropped with the others): the same episodes as on the plain config, and the
    residual's zero correction is the baseline (exact base) or the integral peer
    (integral base) to the bit."""
    kw = {"random_path": True, "randomize": "default"}
    resid = resolve_env("cdslm_gym/TipFollow-v1", env_kwargs={
        **kw, "action_mode": "residual_full", "residual_base": base,
        "residual_scale": 0.1, **extra})
    plain = resolve_env("cdslm_gym/TipFollow-v1", env_kwargs={**kw, "action_mode": "full"})
    for method in (ev.baseline_method("exact"), ev.peer_method("integral")):
        (a,) = ev.run_episodes(resid, method, [10_000_101])
        (b,) = ev.run_episodes(plain, method, [10_000_101])
        np.testing.assert_array_equal(a.tip_error, b.tip_error)
    zero = ev.Method("zero", lambda env: (lambda obs: np.zeros(env.action_space.shape)))
    (z,) = ev.run_episodes(resid, zero, [10_000_101])
    same = ev.baseline_method("exact") if base == "exact" else ev.peer_method("integral")
    (r,) = ev.run_episodes(plain, same, [10_000_101])
    np.testing.assert_array_equal(z.tip_error, r.tip_error)

def test_cli_compare_and_baseline_only(tmp_path, ppo_run, capsys):
    out = tmp_path / "cmp"
    assert compare_cli.main(["--models", str(ppo_run), str(ppo_run), "--episodes", "1",
                             "--out", str(out), "--baseline-method", "exact", "yardstick",
                             "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "baseline (yardstick)" in printed and f"ppo ({ppo_run.name}) #2" in printed
    with open(out / "metrics.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 11  # 2 models, 2 baselines, 7 peers
    out = tmp_path / "base"
    assert ev.main(["--model", "baseline", "--config", str(KINEMATIC), "--env-kwargs",
                    "max_feed:0.12", "--episodes", "1", "--out", str(out)]) == 0
    assert (out / "report.md").is_file() and (out / "trajectory_3d.png").is_file()


def test_checkpoints_load_with_their_own_statistics(tmp_path, ppo_run):
    import shutil

    ckpt = sorted((ppo_run / "checkpoints").glob("ppo_*_steps.zip"))[-1]
    agent = ev.load_agent(ckpt)
    assert agent.vecnormalize.name == ckpt.name.replace("ppo_", "ppo_vecnormalize_")[:-4] + ".npz"
    assert agent.run_dir == ppo_run and agent.name.endswith(f"[{ckpt.stem}]")
    for name in ("config.yaml", "model.zip"):  # a model without its statistics
        shutil.copy(ppo_run / name, tmp_path / name)
    with pytest.raises(ValueError, match="statistics"):
        ev.load_agent(tmp_path)


def test_bad_arguments_say_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="algo must be one of"):
        tr.train("a2c", "cdslm_gym/TipFollow-v0", out=tmp_path)
    with pytest.raises(ValueError, match="disagrees"):
        resolve_env("cdslm_gym/ObstacleCourse-v0", config=KINEMATIC)
    with pytest.raises(ValueError, match="no model file"):
        ev.evaluate(tmp_path, episodes=1)
    with pytest.raises(ValueError, match="method must be one of"):
        ev.evaluate(None, "cdslm_gym/TipFollow-v0", baseline_method="optimization",
                    backend="kinematic")
    with pytest.raises(ValueError, match="not supported"):
        prepare_hyperparams({"frame_stack": 4})


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_hyperparameter_files_are_rl_zoo_format(algo):
    table = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    assert set(cdslm_gym.ENV_IDS) <= set(table)
    for env_id in cdslm_gym.ENV_IDS:
        raw = load_hyperparams(algo, "cdslm_gym:" + env_id)
        assert raw["policy"] == "MlpPolicy" and float(raw["n_timesteps"]) >= 1e5
        prep = prepare_hyperparams(raw)
        assert prep.normalize is not None and prep.normalize.get("norm_obs", True)
        assert prep.normalize.get("norm_reward", True) == (algo == "ppo")
        assert isinstance(prep.model_kwargs["policy_kwargs"], dict)
        assert (prep.noise == ("normal", 0.1)) == (algo == "td3")
        assert (prep.action_noise(3) is None) == (algo != "td3")
    prep = prepare_hyperparams({"learning_rate": "lin_1e-3"})
    assert prep.model_kwargs["learning_rate"](0.5) == pytest.approx(5e-4)


def test_backend_entries_come_first_for_their_backend(tmp_path):
    """``<env id>@<backend>`` entries override the plain one for that backend only, and
    agents.train records the entry it used."""
    table = {"cdslm_gym/TipFollow-v0": {"n_steps": 64},
             "cdslm_gym/TipFollow-v0@kinematic": {"n_steps": 32}, "default": {"n_steps": 16}}
    env = "cdslm_gym/TipFollow-v0"
    assert load_hyperparams("ppo", env, table, backend="kinematic") == {"n_steps": 32}
    assert load_hyperparams("ppo", env, table, backend="mujoco") == {"n_steps": 64}
    assert load_hyperparams("ppo", env, table) == {"n_steps": 64}
    assert load_hyperparams("ppo", "cdslm_gym/ObstacleCourse-v0", table,
                            backend="kinematic") == {"n_steps": 16}
    ppo = yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text())
    for env_id in cdslm_gym.ENV_IDS:
        kin = prepare_hyperparams(load_hyperparams("ppo", env_id, backend="kinematic"))
        phys = prepare_hyperparams(load_hyperparams("ppo", env_id, backend="mujoco"))
        assert f"{env_id}@kinematic" in ppo
        assert kin.model_kwargs["policy_kwargs"]["log_std_init"] < \
            phys.model_kwargs["policy_kwargs"]["log_std_init"]
    small = {"n_steps": 32, "batch_size": 32, "n_epochs": 1}
    table = {env: {**small, "gamma": 0.99}, f"{env}@kinematic": {**small, "gamma": 0.9}}
    for backend, gamma in (("kinematic", 0.9), ("mujoco", 0.99)):
        run = tr.train("ppo", env, hyperparams=table, backend=backend, timesteps=32,
                       env_kwargs={"max_feed": 0.05}, out=tmp_path / backend, eval_freq=0,
                       save_freq=0, progress_bar=False, tensorboard=False)
        assert tr.load_run_config(run)["hyperparams"]["gamma"] == gamma


def test_rl_zoo3_trains_from_our_hyperparameter_file(tmp_path):
    pytest.importorskip("rl_zoo3")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--gym-packages", "cdslm_gym",
           "--env", "cdslm_gym/TipFollow-v0", "--algo", "ppo",
           "--conf-file", str(HYPERPARAMS_DIR / "ppo.yml"), "-n", "256", "-f", str(tmp_path),
           "--seed", "0", "--device", "cpu", "--num-threads", "1", "--eval-freq", "-1",
           "--env-kwargs", "backend:'kinematic'", "max_feed:0.12",
           "-params", "n_envs:1", "n_steps:128", "batch_size:64", "n_epochs:1",
           "policy_kwargs:dict(net_arch=[8])"]
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    run = tmp_path / "ppo" / "cdslm_gym-TipFollow-v0_1"
    assert (run / "cdslm_gym-TipFollow-v0.zip").is_file()
    assert (run / "cdslm_gym-TipFollow-v0" / "vecnormalize.pkl").is_file()
    args = yaml.unsafe_load((run / "cdslm_gym-TipFollow-v0" / "args.yml").read_text())
    assert dict(args["env_kwargs"]) == {"backend": "kinematic", "max_feed": 0.12}
    with open(run / "0.monitor.csv") as fh:
        assert len(fh.readlines()) > 2  # header lines and finished episodes


@pytest.mark.slow
def test_demo_runs_end_to_end(tmp_path, capsys):
    from agents import demo

    assert demo.main(["--timesteps", "2048", "--out", str(tmp_path), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "baseline (exact)" in printed and str(tmp_path / "report" / "report.md") in printed


@pytest.mark.skipif(not Path(REPO_ROOT, "cdslm_gym", "courses.py").exists(),
                    reason="cdslm_gym.courses not written yet")
def test_obstacle_course_baseline_evaluates(tmp_path):
    rows = ev.evaluate(None, config=REPO_ROOT / "configs" / "obstacle_course_kinematic.yaml",
                       episodes=1, seed=3, out=tmp_path, plots=False)
    assert rows[0]["collisions"] == 0 and rows[0]["success_rate"] == 1


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_zero_init_action_starts_at_the_base_controller(algo, tmp_path):
    """``zero_init_action: true``: before any update the deterministic action is exactly 0
    in every state, so that in a residual mode the untrained policy is the baseline to the
    bit (residual policy learning's initialisation)."""
    from agents.common import zero_action_layer

    cfg = REPO_ROOT / "configs" / "tipfollow_residual_kinematic.yaml"
    plan_env = resolve_env(config=cfg, env_kwargs=SHORT)
    env = plan_env.make()
    prep = prepare_hyperparams({**TINY[algo], "zero_init_action": True})
    assert prep.zero_init_action and "zero_init_action" not in prep.model_kwargs
    model = tr.algo_class(algo)(env=env, seed=0, **{k: v for k, v in prep.model_kwargs.items()
                                                   if k != "n_envs"})
    zero_action_layer(model)
    obs, _ = env.reset(seed=3)
    for _ in range(15):
        a = model.predict(obs, deterministic=True)[0]
        np.testing.assert_array_equal(a, np.zeros_like(a))
        obs, _, term, trunc, info = env.step(a)
        np.testing.assert_array_equal(info["residual"], np.zeros_like(a))
        if term or trunc:
            break
    with pytest.raises(ValueError, match="zero_init_action must be true or false"):
        prepare_hyperparams({"zero_init_action": "yes"})


def test_critic_warmup_trains_the_value_function_alone_first(tmp_path):
    """``critic_warmup: N``: through the first N timesteps the policy's own parameters
    (policy net, action layer, log-std) stay as initialised while the value function
    learns; after them both learn. Bad values are refused before any work."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from agents.common import actor_parameters

    seen = {}

    class Watch(BaseCallback):
        def _on_training_start(self):
            seen["actor0"] = [p.detach().clone() for p in actor_parameters(self.model)]
            seen["value0"] = [p.detach().clone()
                              for p in self.model.policy.value_net.parameters()]

        def _on_rollout_start(self):
            if self.model.num_timesteps == 256:  # after two updates, inside the warm-up
                seen["actor1"] = [p.detach().clone() for p in actor_parameters(self.model)]
                seen["value1"] = [p.detach().clone()
                                  for p in self.model.policy.value_net.parameters()]

        def _on_step(self):
            return True

    watch = Watch()
    tr.train("ppo", config=KINEMATIC, env_kwargs=SHORT,
             overrides={**TINY["ppo"], "critic_warmup": 300}, seed=0, timesteps=512,
             out=tmp_path / "run", eval_freq=0, save_freq=0, progress_bar=False,
             callbacks=[watch])
    same = lambda a, b: all(torch.equal(x, y) for x, y in zip(a, b, strict=True))  # noqa: E731
    assert same(seen["actor0"], seen["actor1"])
    assert not same(seen["value0"], seen["value1"])
    assert not same(seen["actor0"], [p.detach() for p in actor_parameters(watch.model)])
    for bad in (-1, "50k", True, 2.5):
        with pytest.raises(ValueError, match="critic_warmup must be an int"):
            prepare_hyperparams({"critic_warmup": bad})
    assert prepare_hyperparams({"critic_warmup": 5e4}).critic_warmup == 50_000
    with pytest.raises(ValueError, match="critic_warmup needs an on-policy"):
        tr.train("sac", config=KINEMATIC, env_kwargs=SHORT,
                 overrides={**TINY["sac"], "critic_warmup": 300}, timesteps=64,
                 out=tmp_path / "sac", progress_bar=False)
    assert not (tmp_path / "sac").exists()
