"""Run folders that never lie (agents.runfolder): a training run killed with SIGTERM or
SIGKILL at several points, or refused at its start, leaves the previous run in place and
untouched, and agents.evaluate refuses what the killed run left; the observation statistics
are loaded from plain arrays, a pickle only on request."""

import hashlib
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from agents import evaluate as ev  # noqa: E402
from agents import train as tr  # noqa: E402
from agents.common import REPO_ROOT  # noqa: E402
from agents.runfolder import INCOMPLETE, load_run_config, load_vecnormalize  # noqa: E402

KINEMATIC = REPO_ROOT / "configs" / "tipfollow_spiral_kinematic.yaml"
TINY_ARGS = ["--algo", "ppo", "--config", str(KINEMATIC), "--env-kwargs", "max_feed:0.12",
             "--params", "n_envs:2", "n_steps:64", "batch_size:32", "n_epochs:1",
             "policy_kwargs:dict(net_arch=[8])", "--eval-freq", "128", "--eval-episodes", "1",
             "--save-freq", "128", "--no-progress", "--no-tensorboard"]


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def assert_consistent(run):
    """The folder holds a finished run whose config describes its model."""
    cfg = load_run_config(run)
    assert cfg["status"] == "complete"
    agent = ev.load_agent(run)
    assert agent.model.num_timesteps == cfg["trained_timesteps"]
    assert agent.vecnormalize is not None and agent.vecnormalize.suffix == ".npz"
    return cfg


@pytest.fixture(scope="module")
def old_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rf") / "run"
    assert tr.main([*TINY_ARGS, "--timesteps", "256", "--out", str(out)]) == 0
    return out


def start_training(out, timesteps, cwd):
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    return subprocess.Popen([sys.executable, "-m", "agents.train", *TINY_ARGS, "--timesteps",
                             str(timesteps), "--out", str(out), "--overwrite"], cwd=cwd,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def wait_for(proc, ready, timeout=120.0):
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        assert time.monotonic() - t0 < timeout, "the run did not reach the point"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_run_leaves_the_previous_run_untouched(old_run, tmp_path, sig):
    """Killed as the staging folder appears (envs being built) and once checkpoints exist
    (training): the previous run is untouched and still evaluates; what the killed run left
    is marked incomplete and refused; the next run replaces it cleanly."""
    before = {name: digest(old_run / name) for name in ("config.yaml", "model.zip",
                                                        "vecnormalize.npz")}
    staging = old_run.with_name(old_run.name + ".incomplete")
    points = {"staging folder": lambda: (staging / "config.yaml").is_file(),
              "checkpoint": lambda: any((staging / "checkpoints").glob("*.npz"))}
    for point, ready in points.items():
        proc = start_training(old_run, 200_000, tmp_path)
        try:
            wait_for(proc, ready)
        finally:
            proc.send_signal(sig)
            proc.wait(timeout=60)
            proc.stderr.close()
        assert {n: digest(old_run / n) for n in before} == before, point
        assert_consistent(old_run)
        assert (staging / INCOMPLETE).is_file(), point
        with pytest.raises(ValueError, match="incomplete"):
            ev.load_agent(staging)
        ckpts = sorted((staging / "checkpoints").glob("ppo_*_steps.zip"))
        if ckpts:  # a checkpoint of the killed run names its run: incomplete
            with pytest.raises(ValueError, match="incomplete.*pass --unfinished"):
                ev.load_agent(ckpts[-1])
            # ... unless asked: whole once written, with its own statistics
            with pytest.warns(UserWarning, match="checkpoint of a run that has not finished"):
                agent = ev.load_agent(ckpts[-1], unfinished=True)
            assert agent.config["algo"] == "ppo" and agent.model_path == ckpts[-1]
            assert agent.vecnormalize is not None and agent.vecnormalize.parent == ckpts[-1].parent
            with pytest.warns(UserWarning, match="has not finished"):
                assert ev.main(["--model", str(ckpts[-1]), "--unfinished", "--episodes", "1",
                                "--no-peers", "--no-plots", "--out", str(tmp_path / "c")]) == 0
            with pytest.raises(ValueError, match="incomplete"):
                ev.load_agent(staging, unfinished=True)  # the folder: no final model
        assert ev.main(["--model", str(staging), "--episodes", "1", "--out",
                        str(tmp_path / "r")]) == 2
    # a finished run replaces the old one and the stale staging folder
    proc = start_training(old_run, 128, tmp_path)
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()[-2000:]
    proc.stderr.close()
    cfg = assert_consistent(old_run)
    assert cfg["timesteps"] == 128 and digest(old_run / "model.zip") != before["model.zip"]
    assert not staging.exists() and not old_run.with_name("run.replaced").exists()


def test_a_refused_start_changes_nothing(old_run, tmp_path, capsys):
    """Bad env kwargs, budgets, seeds and devices are refused before any file is written:
    the previous run stays as it was and no staging folder is left."""
    before = {p.name: digest(p) for p in old_run.iterdir() if p.is_file()}
    fresh = tmp_path / "fresh"
    for bad, words in ((["--env-kwargs", "n_stepz:64"], ["n_stepz", "max_feed"]),
                       (["--env-kwargs", "max_feed:-1"], ["max_feed"]),
                       (["--timesteps", "-5"], ["timesteps", "-5"]),
                       (["--n-envs", "0"], ["n_envs", "0"]),
                       (["--seed", "-1"], ["seed", "-1"]),
                       (["--device", "cuda:7"], ["cuda:7"]),
                       (["--params", "n_stepz:64"], ["n_stepz", "n_steps"])):
        for out in (old_run, fresh):
            args = [*TINY_ARGS, *bad, "--out", str(out), "--overwrite"]
            if "--timesteps" not in bad:
                args += ["--timesteps", "64"]
            assert tr.main(args) == 2, bad
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "Traceback" not in err[0], err
            assert err[0].startswith("agents.train: error:"), err
            for w in words:
                assert w in err[0], (bad, err)
        assert {p.name: digest(p) for p in old_run.iterdir() if p.is_file()} == before, bad
        assert not fresh.exists() and not fresh.with_name("fresh.incomplete").exists(), bad
        assert not old_run.with_name(old_run.name + ".incomplete").exists(), bad


def test_statistics_are_plain_arrays_and_a_pickle_needs_trust(old_run, tmp_path, capsys):
    import shutil

    with np.load(old_run / "vecnormalize.npz", allow_pickle=False) as data:
        assert int(data["format"]) == 1 and data["obs_mean"].ndim == 1
    run = tmp_path / "legacy"
    shutil.copytree(old_run, run)
    for p in run.rglob("*.npz"):
        if "vecnormalize" in p.name:
            p.unlink()
    with pytest.raises(ValueError, match="--trust-pickle"):
        ev.load_agent(run)
    assert ev.main(["--model", str(run), "--episodes", "1", "--out", str(tmp_path / "r"),
                    "--no-plots"]) == 2
    assert "--trust-pickle" in capsys.readouterr().err
    agent = ev.load_agent(run, trust_pickle=True)  # converts once
    assert agent.vecnormalize == run / "vecnormalize.npz" and agent.vecnormalize.is_file()
    # the converted statistics normalise exactly as the original ones
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = ev.resolve_env(config=agent.config["env"]).make()
    a = load_vecnormalize(old_run / "vecnormalize.npz", DummyVecEnv([lambda: env]))
    b = load_vecnormalize(run / "vecnormalize.npz", DummyVecEnv([lambda: env]))
    obs = env.reset(seed=0)[0]
    np.testing.assert_array_equal(a.normalize_obs(obs), b.normalize_obs(obs))
    env.close()


def test_old_run_folders_without_a_status_still_load(old_run, tmp_path):
    import shutil

    run = tmp_path / "older"
    shutil.copytree(old_run, run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    del cfg["status"]
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert ev.load_agent(run).config["algo"] == "ppo"
    cfg["status"] = "running"
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(ValueError, match="incomplete"):
        ev.load_agent(run)
