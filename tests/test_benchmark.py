"""The benchmark at scale (#16): the grid on a real Ray cluster started as a separate
process, interrupted and resumed, a failing trial retried and reported, the rliable
statistics against rliable's own functions, RL Zoo's --optimize with a journal storage, and
the library free of the scale extra."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SPIRAL = str(ROOT / "configs" / "tipfollow_spiral_kinematic.yaml")
#: A trial of one PPO rollout (2 envs x 32 steps), then the held-out suite.
TINY = ["--algos", "ppo", "--tasks", SPIRAL, "--budgets", "64", "--n-envs", "2",
        "--params", "n_steps:32", "batch_size:32", "n_epochs:1"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    # RAY_AUTH_MODE: Ray 2.60's token authentication is off for the throwaway cluster
    # (loopback only), so that no token is written to ~/.ray
    env.update(RAY_USAGE_STATS_ENABLED="0", PYTHONWARNINGS="ignore", RAY_AUTH_MODE="disabled",
               RAY_DEDUP_LOGS="0", TUNE_DISABLE_AUTO_CALLBACK_LOGGERS="1")
    return env


def _bench(*args, timeout=900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "agents.benchmark", *args], cwd=ROOT,
                          env=_env(), capture_output=True, text=True, timeout=timeout)


def _trials(folder: Path) -> list[dict]:
    with open(folder / "trials.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _log_lines(folder: Path, trial: str, word: str) -> int:
    log = folder / "trials" / trial / "attempts.log"
    return sum(ln.endswith(f" {word}") for ln in log.read_text().splitlines())


# ----------------------------------------------------------------------------- the library
def test_library_does_not_import_the_scale_extra():
    """cdslm_gym, agents.train and agents.benchmark's module import none of ray, rliable,
    optuna (they are the ``scale`` extra, imported where they are used)."""
    code = ("import sys, cdslm_gym, agents.train, agents.benchmark, agents.leaderboard\n"
            "print([m for m in ('ray', 'rliable', 'optuna') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_pyproject_scale_extra_in_all():
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    names = {s.split("[")[0].split("=")[0].split("<")[0].split(">")[0] for s in extras["scale"]}
    assert {"ray", "rliable", "optuna"} <= names
    assert any("scale" in s for s in extras["all"])


# ----------------------------------------------------------------------------- statistics
def test_aggregate_against_rliable_on_known_numbers():
    """IQM, its interval, P(X > Y) and the performance profile of a fixed score table are
    rliable's own numbers (same generator), and the IQM is the known trimmed mean."""
    pytest.importorskip("rliable", reason="rliable is not installed: pip install -e '.[scale]'")
    from rliable import library as rly
    from rliable import metrics

    from agents.leaderboard import aggregate, format_leaderboard

    a = np.arange(1.0, 9.0)  # IQM of 1..8: the mean of 3, 4, 5, 6 = 4.5
    b = np.array([0.5, 0.9, 1.0, 1.1, 1.2, 1.3, 40.0, 0.1])
    rows = [{"task": "T", "method": m, "metric": "rmse_score", "score": v, "seed": i}
            for m, arr in (("A", a), ("B", b)) for i, v in enumerate(arr)]
    agg = aggregate(rows, reps=200, seed=7)
    got = {r["method"]: r for r in agg.rows}
    assert got["A"]["iqm"] == pytest.approx(4.5)
    assert got["B"]["iqm"] == pytest.approx(np.mean([0.9, 1.0, 1.1, 1.2]))
    assert got["B"]["n"] == 8 and got["B"]["median"] == pytest.approx(1.05)
    runs = {"A": a[:, None], "B": b[:, None]}
    # rliable's stratified bootstrap draws from numpy's global generator (whatever
    # random_state says): aggregate seeds it, and so does the reference here
    np.random.seed(7)  # noqa: NPY002
    point, interval = rly.get_interval_estimates(
        runs, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=200,
        random_state=np.random.RandomState(7))
    for m in "AB":
        assert got[m]["iqm"] == pytest.approx(point[m][0])
        assert (got[m]["iqm_low"], got[m]["iqm_high"]) == pytest.approx(tuple(interval[m][:, 0]))
        assert got[m]["iqm_low"] <= got[m]["iqm"] <= got[m]["iqm_high"]
    imp = {(r["x"], r["y"]): r for r in agg.improvement}
    assert imp["A", "B"]["p"] == pytest.approx(
        metrics.probability_of_improvement(runs["A"], runs["B"]))
    # each pair once; P(A > B) by hand: A's runs 1..8 against B's, ties counting half
    wins = sum((x > y) + 0.5 * (x == y) for x in a for y in b) / 64
    assert list(imp) == [("A", "B")] and imp["A", "B"]["p"] == pytest.approx(wins)
    assert imp["A", "B"]["p_low"] <= imp["A", "B"]["p"] <= imp["A", "B"]["p_high"]
    taus, prof, _ = agg.profiles["T", "rmse_score"]
    ref, _ = rly.create_performance_profile(runs, taus, reps=50)
    for m in "AB":
        np.testing.assert_allclose(prof[m], ref[m])
    again = aggregate(rows, reps=200, seed=7)
    assert again.rows == agg.rows and again.improvement == agg.improvement
    text = format_leaderboard(agg, [{"task": "T", "method": m, "status": "complete",
                                     "tip_rmse_mm": 1.0, "baseline_tip_rmse_mm": 1.0,
                                     "wall_time_s": 1.0} for m in "AB"])
    assert f"| A | 1 / 0 / 0 | 4.5 [{got['A']['iqm_low']:.3g}, " in text


def test_aggregate_refuses_bad_scores():
    pytest.importorskip("rliable", reason="rliable is not installed: pip install -e '.[scale]'")
    from agents.leaderboard import aggregate

    row = {"task": "T", "method": "A", "metric": "rmse_score", "score": float("inf"),
           "trial": "x"}
    with pytest.raises(ValueError, match="trial x.*non-finite"):
        aggregate([row])
    with pytest.raises(ValueError, match="metric must be one of"):
        aggregate([{**row, "score": 1.0, "metric": "speed"}])
    with pytest.raises(ValueError, match="reps must be"):
        aggregate([{**row, "score": 1.0}], reps=1)


def test_grid_is_checked_before_anything_runs(tmp_path):
    from agents.benchmark import parse_budgets, plan_grid

    trials = plan_grid(["ppo", "residual-ppo", "sac"], [SPIRAL], [0, 1],
                       ["1000", "sac:500"], backends=["mujoco"],
                       randomize=["none", "default"],
                       overrides={"ppo.n_steps": 32, "sac.learning_starts": 10})
    assert len(trials) == 3 * 2 * 2
    res = [t for t in trials if t["algorithm"] == "residual-ppo"][0]
    assert res["env_kwargs"] == {"action_mode": "residual_full", "residual_base": "integral",
                                 "observe_body": True}
    assert res["overrides"] == {"n_steps": 32} and res["method"] == "residual-ppo (1k)"
    sac = [t for t in trials if t["algorithm"] == "sac"]
    assert {t["budget"] for t in sac} == {500} and sac[0]["overrides"] == {"learning_starts": 10}
    assert {t["randomize"] for t in trials} == {None, "default"}
    assert parse_budgets(["2e5"], ["ppo"]) == {"ppo": [200000]}
    for bad, msg in ((["dqn"], "not one of"), (["ppo", "ppo"], "twice")):
        with pytest.raises(ValueError, match=msg):
            plan_grid(bad, [SPIRAL], [0], ["10"])
    with pytest.raises(ValueError, match="no budget for 'ppo'"):
        plan_grid(["ppo"], [SPIRAL], [0], ["sac:10"])
    with pytest.raises(ValueError, match="takes no keyword 'nope'"):
        plan_grid(["ppo"], [SPIRAL], [0], ["10"], env_kwargs={"nope": 1})
    with pytest.raises(ValueError, match="needs backend='mujoco'"):  # the env's own check
        plan_grid(["ppo"], [SPIRAL], [0], ["10"], randomize=["default"])
    from agents.benchmark import check_run_args

    out = tmp_path / "b"
    with pytest.raises(ValueError, match="--address must be auto, ray://HOST:PORT or "
                       "HOST:PORT, got 'nowhere'"):
        check_run_args(out, address="nowhere", num_cpus=None, cpus_per_trial=1,
                       max_failures=0, max_concurrent=0, resume=False)
    with pytest.raises(ValueError, match="holds no benchmark"):
        check_run_args(out, address=None, num_cpus=2, cpus_per_trial=1, max_failures=0,
                       max_concurrent=0, resume=True)
    out.mkdir()
    (out / "benchmark.yaml").write_text("trials: []\n")
    r = _bench("run", "--out", str(out), *TINY, "--seeds", "0", timeout=120)
    assert r.returncode == 2 and "already holds a benchmark; pass --resume" in r.stderr
    r = _bench("run", "--out", str(out), "--resume", "--seeds", "0", timeout=120)
    assert r.returncode == 2 and "drop --seeds" in r.stderr


# ----------------------------------------------------------------------------- Ray
def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


@pytest.fixture(scope="module")
def ray_cluster():
    """A real Ray head (``ray start --head --num-cpus 2 --block``) in its own process
    group on free ports with a short temp dir; its address. Stopped at the end whatever
    happens: SIGTERM to ``ray start --block`` (which stops the processes it started), then
    SIGKILL to the group. ``ray stop --force`` is not used: it stops every Ray process of
    the user on the machine, other people's clusters included."""
    pytest.importorskip("ray", reason="ray is not installed: pip install -e '.[scale]'")
    pytest.importorskip("ray.tune", reason="ray[tune] is not installed: pip install -e "
                        "'.[scale]'")
    ports = _free_ports(8)
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    cmd = ["ray", "start", "--head", "--block", "--num-cpus", "2", "--port", str(ports[0]),
           "--node-ip-address", "127.0.0.1", "--include-dashboard=false",
           "--temp-dir", temp, "--disable-usage-stats",
           "--node-manager-port", str(ports[1]), "--object-manager-port", str(ports[2]),
           "--ray-client-server-port", str(ports[3]), "--metrics-export-port", str(ports[4]),
           "--dashboard-agent-listen-port", str(ports[5]),
           "--dashboard-agent-grpc-port", str(ports[6]),
           "--runtime-env-agent-port", str(ports[7])]
    log = open(Path(temp) / "ray-start.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                            start_new_session=True)
    address = f"127.0.0.1:{ports[0]}"
    try:
        deadline = time.monotonic() + 90
        while True:
            ok = subprocess.run(["ray", "status", "--address", address], env=_env(),
                                capture_output=True, text=True, timeout=60)
            # the GCS answers before the node has joined (and a loaded machine can time
            # the node out after that): ready once the node's 2 CPUs are listed
            if ok.returncode == 0 and "/2.0 CPU" in ok.stdout and proc.poll() is None:
                break
            if proc.poll() is not None or time.monotonic() > deadline:
                log.flush()
                pytest.fail(f"ray start failed:\n{(Path(temp) / 'ray-start.log').read_text()}")
            time.sleep(1)
        yield address
    finally:
        try:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            log.close()
            shutil.rmtree(temp, ignore_errors=True)


def test_tiny_grid_end_to_end_on_a_cluster(ray_cluster, tmp_path):
    """Two trials on the cluster by address: each trained and evaluated on the held-out
    suite into its own folder, trials.csv / scores.csv / leaderboard.md / plots written,
    the ratio the trial's own held-out report's."""
    out = tmp_path / "bench"
    r = _bench("run", "--out", str(out), "--address", ray_cluster, *TINY, "--seeds", "0", "1")
    assert r.returncode == 0, r.stderr[-4000:] + r.stdout[-4000:]
    rows = _trials(out)
    assert [t["status"] for t in rows] == ["complete", "complete"]
    assert {t["seed"] for t in rows} == {"0", "1"}
    for t in rows:
        tdir = out / "trials" / t["trial"]
        assert (tdir / "run" / "model.zip").is_file()
        assert _log_lines(out, t["trial"], "started") == 1
        with open(tdir / "heldout" / "metrics.csv", newline="") as fh:
            held = list(csv.DictReader(fh))
        policy, base = held[0], next(h for h in held if h["method"].startswith("baseline"))
        assert float(t["tip_rmse_mm"]) == pytest.approx(float(policy["tip_rmse_mm"]))
        assert float(t["rmse_ratio"]) == pytest.approx(
            float(policy["tip_rmse_mm"]) / float(base["tip_rmse_mm"]))
        assert float(t["score"]) == pytest.approx(1 / float(t["rmse_ratio"]))
        assert int(t["cases"]) == 9 and int(t["budget"]) == 64
        assert int(t["trained_timesteps"]) >= 64 and float(t["wall_time_s"]) > 0
    with open(out / "scores.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 2
    board = (out / "leaderboard.md").read_text()
    assert "ppo (64) | 2 / 0 / 0 |" in board and ray_cluster in board
    assert sorted(p.name for p in (out / "plots").glob("*.png")) == [
        "iqm_tipfollow_spiral_kinematic_rmse_score.png",
        "profile_tipfollow_spiral_kinematic_rmse_score.png"]


def test_interrupted_benchmark_resumes_without_rerunning(ray_cluster, tmp_path):
    """The driver is killed once its first trial has finished (one trial at a time);
    --resume finishes the rest: every trial finished exactly once, none lost, the
    finished one never started again."""
    out = tmp_path / "bench"
    cmd = [sys.executable, "-m", "agents.benchmark", "run", "--out", str(out), "--address",
           ray_cluster, "--max-concurrent", "1", "--no-plots", *TINY, "--seeds", "0", "1"]
    driver = subprocess.Popen(cmd, cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 600
        while not list(out.glob("trials/*/result.json")):
            assert driver.poll() is None, "the driver ended before a trial finished"
            assert time.monotonic() < deadline, "no trial finished in 600 s"
            time.sleep(0.2)
    finally:
        os.killpg(driver.pid, signal.SIGKILL)
        driver.wait()
    first = json.loads(next(out.glob("trials/*/result.json")).read_text())["trial"]
    assert not (out / "trials.csv").exists()  # the driver died before its report
    r = _bench("run", "--out", str(out), "--address", ray_cluster, "--resume", "--no-plots")
    assert r.returncode == 0, r.stderr[-4000:] + r.stdout[-4000:]
    rows = _trials(out)
    assert len(rows) == 2 and all(t["status"] == "complete" for t in rows)
    assert len(list(out.glob("trials/*/run/model.zip"))) == 2
    for t in rows:
        assert _log_lines(out, t["trial"], "finished") == 1, t["trial"]
    assert _log_lines(out, first, "started") == 1
    board = (out / "leaderboard.md").read_text()
    assert "2 trials: 2 complete" in board and "over 2 session(s)" in board


def test_failing_trial_is_retried_then_reported(ray_cluster, tmp_path):
    """A trial that raises (PPO refuses batch_size 1 when the model is built, inside the
    trial) runs 1 + max_failures times and is reported with its error; the benchmark
    itself finishes."""
    out = tmp_path / "bench"
    r = _bench("run", "--out", str(out), "--address", ray_cluster, "--max-failures", "1",
               "--algos", "ppo", "--tasks", SPIRAL, "--budgets", "64", "--n-envs", "2",
               "--params", "n_steps:32", "batch_size:1", "--seeds", "0")
    assert r.returncode == 0, r.stderr[-4000:] + r.stdout[-4000:]
    (t,) = _trials(out)
    assert t["status"] == "error" and t["attempts"] == "2"
    assert "batch_size" in t["error"] and t["error"].startswith("AssertionError")
    assert (out / "trials" / t["trial"] / "error.txt").read_text().count("--- attempt") == 2
    assert not (out / "scores.csv").read_text().strip().splitlines()[1:]
    board = (out / "leaderboard.md").read_text()
    assert "0 / 1 / 0" in board and "Failed trials" in board and t["trial"] in board


# ----------------------------------------------------------------------------- RL Zoo
def test_rl_zoo_optimize_with_a_journal_storage(tmp_path):
    """RL Zoo's own --optimize route with a journal file (``--storage <file>.log``): two
    trials of a tiny TD3 budget end up in the study, readable with optuna's
    JournalStorage."""
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is not installed: pip install -e '.[train]'")
    optuna = pytest.importorskip("optuna", reason="optuna is not installed: pip install -e "
                                 "'.[scale]'")
    journal = tmp_path / "optuna" / "td3.log"
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "td3", "--env",
           "cdslm_gym/TipFollow-v0", "--gym-packages", "cdslm_gym", "--conf-file",
           str(ROOT / "configs" / "hyperparams" / "td3.yml"), "--env-kwargs",
           "backend:'kinematic'", "-params", "learning_starts:190", "--optimize",
           "--n-trials", "2", "--n-timesteps", "200", "--n-evaluations", "1",
           "--eval-episodes", "1", "--sampler", "random", "--pruner", "none",
           "--storage", str(journal), "--study-name", "tiny", "-f", str(tmp_path / "logs"),
           "--no-optim-plots", "--seed", "0", "--verbose", "0"]
    r = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:] + r.stdout[-4000:]
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(study_name="tiny", storage=optuna.storages.JournalStorage(
        JournalFileBackend(str(journal))))
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(done) == 2 and all(np.isfinite(t.value) for t in done)
    assert {"learning_rate", "batch_size_pow"} <= set(done[0].params)
