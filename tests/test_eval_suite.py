"""The held-out evaluation suite (cdslm_gym.envs.suites) and agents.evaluate's --suite /
--path: deterministic, disjoint from every training seed by range, valid cases; the
report's ratio columns."""

import csv
import glob
import subprocess
import sys

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from agents import evaluate as ev  # noqa: E402
from agents import train as tr  # noqa: E402
from agents.common import HYPERPARAMS_DIR, REPO_ROOT, resolve_env  # noqa: E402
from agents.suite import evaluate_cases  # noqa: E402
from cdslm_gym.envs.suites import (  # noqa: E402
    RESERVED_SEED_START,
    RESERVED_SEED_STOP,
    SUITES,
    suite_cases,
)

HELDOUT = SUITES["heldout"]
SHORT = ["--backend", "kinematic", "--env-kwargs", "max_feed:0.06", "--no-plots"]


def test_every_id_has_cases_and_every_seed_is_reserved():
    import cdslm_gym

    assert {c.env_id for c in HELDOUT} == set(cdslm_gym.ENV_IDS)
    assert len({c.name for c in HELDOUT}) == len(HELDOUT)
    for c in HELDOUT:
        assert RESERVED_SEED_START <= c.seed < RESERVED_SEED_STOP, c
        start = c.env_kwargs.get("start_course")
        if start is not None:
            assert c.env_kwargs["num_courses"] == 1
            assert RESERVED_SEED_START <= start < RESERVED_SEED_STOP, c
    assert not any("spiral" in c.name for c in HELDOUT)


def test_training_never_reaches_the_reserved_range():
    # course pools of the configs, and the largest seed training uses by default
    for name in glob.glob(str(REPO_ROOT / "configs" / "*.yaml")):
        kw = (yaml.safe_load(open(name)) or {}).get("env_kwargs") or {}
        if kw.get("num_courses") is not None:
            assert kw.get("start_course", 0) + kw["num_courses"] <= RESERVED_SEED_START, name
        if kw.get("num_paths") is not None:  # the env refuses it too; the configs stay clear
            assert kw.get("start_path", 0) + kw["num_paths"] <= RESERVED_SEED_START, name
    n_envs = max(int(hp.get("n_envs", 1)) for f in HYPERPARAMS_DIR.glob("*.yml")
                 for hp in yaml.safe_load(f.read_text()).values() if isinstance(hp, dict))
    import inspect

    default_seed = inspect.signature(tr.train).parameters["seed"].default
    assert default_seed + tr.EVAL_SEED_OFFSET + n_envs < RESERVED_SEED_START
    assert inspect.signature(ev.compare).parameters["seed"].default < RESERVED_SEED_START


def test_cases_are_deterministic():
    import gymnasium as gym

    for c in HELDOUT[:7]:
        assert c.path is None or np.array_equal(c.path().vertices, c.path().vertices)
    for name in ("random-10000100", "target-10000300"):
        (c,) = [c for c in HELDOUT if c.name == name]
        paths = []
        for _ in range(2):
            env = gym.make(c.env_id, backend="kinematic", **c.overrides())
            env.reset(seed=c.seed)
            paths.append(env.unwrapped.path.vertices)
        np.testing.assert_array_equal(*paths)


@pytest.mark.parametrize("env_id", ["cdslm_gym/TipFollow-v0", "cdslm_gym/Reach-v0",
                                    "cdslm_gym/ObstacleCourse-v0"])
def test_the_baseline_completes_every_case_in_the_kinematic_backend(env_id):
    setup = resolve_env(env_id, backend="kinematic")
    cases = suite_cases("heldout", env_id)
    per_case, _ = evaluate_cases([ev.baseline_method("exact")], setup, cases)
    assert [r["case"] for r in per_case] == [c.name for c in cases]
    for r in per_case:
        assert r["success_rate"] == 1 and r["collision_free"] == 1, r
        assert r["progress"] == pytest.approx(1.0, abs=1e-6) and r["tip_max_mm"] < 0.05, r


def _path_files(tmp_path):
    from cdslm_gym.core.paths import sine_path

    w = sine_path(amplitude=0.03, wavelength=0.5, length=0.4).point_at(np.linspace(0, 0.4, 9))
    np.save(tmp_path / "w.npy", w)
    np.savetxt(tmp_path / "w.csv", w, delimiter=",", header="x,y,z", comments="")
    (tmp_path / "mypaths.py").write_text(
        "from cdslm_gym.core.paths import arc_path\n"
        "def bend():\n    return arc_path(radius=0.4, angle=1.0, lead_in=0.05)\n"
        "def shifted():\n    return arc_path(radius=0.4).shifted((0.1, 0.0, 0.0))\n"
        "def number():\n    return 3\n")
    np.save(tmp_path / "flat.npy", w[:, :2])
    np.save(tmp_path / "off.npy", w + 0.01)
    bad = w.copy()
    bad[3, 1] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    (tmp_path / "text.csv").write_text("a,b,c\nx,y,z\n")


def test_path_option_runs_npy_csv_and_module_function(tmp_path, monkeypatch):
    _path_files(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    for spec in (tmp_path / "w.npy", tmp_path / "w.csv", "mypaths:bend"):
        out = tmp_path / f"rep-{abs(hash(str(spec)))}"
        assert ev.main(["--env", "cdslm_gym/TipFollow-v0", "--path", str(spec), *SHORT,
                        "--out", str(out)]) == 0
        with open(out / "cases.csv") as fh:
            rows = list(csv.DictReader(fh))
        assert [r["method"] for r in rows] == ["baseline (exact)", "peer (integral)",
                                               "peer (compensated)", "peer (retimed)",
                                               "peer (aimed)", "peer (tube)", "peer (tip)",
                                               "peer (retimed_tip)"]
        assert all(r["case"] == f"path {spec}" and float(r["progress"]) > 0.99 for r in rows)
        assert "RMSE / baseline" in (out / "report.md").read_text()


def test_bad_path_inputs_exit_2_with_one_line(tmp_path, monkeypatch, capsys):
    _path_files(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    cases = {str(tmp_path / "none.npy"): "no such file",
             str(tmp_path / "flat.npy"): "shape (m, 3)",
             str(tmp_path / "off.npy"): "entry port",
             str(tmp_path / "nan.npy"): "non-finite",
             str(tmp_path / "text.csv"): "cannot be read",
             "nosuchmodule_xyz:f": "cannot be imported",
             "mypaths:nothing": "no function",
             "mypaths:number": "must return a cdslm_gym Path",
             "mypaths:shifted": "entry port",
             "justaword": "module:function"}
    for spec, words in cases.items():
        assert ev.main(["--env", "cdslm_gym/TipFollow-v0", "--path", spec, *SHORT,
                        "--out", str(tmp_path / "r")]) == 2, spec
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("agents.evaluate: error:"), err
        assert words in err[0], (spec, err[0])
    assert ev.main(["--env", "cdslm_gym/Reach-v0", "--path", str(tmp_path / "w.npy"),
                    *SHORT]) == 2
    assert "TipFollow" in capsys.readouterr().err


def test_report_ratios_are_rmse_over_the_references(tmp_path):
    out = tmp_path / "rep"
    rows = ev.evaluate("peer:integral", "cdslm_gym/TipFollow-v0",
                       env_kwargs={"max_feed": 0.12}, episodes=2, out=out, plots=False,
                       peers=ev.DEFAULT_PEERS)
    assert [r["method"] for r in rows] == ["peer (integral)", "baseline (exact)",
                                           "peer (compensated)", "peer (retimed)",
                                           "peer (aimed)", "peer (tube)", "peer (tip)",
                                           "peer (retimed_tip)"]
    with open(out / "steps.csv") as fh:
        steps = [r for r in csv.DictReader(fh) if r["step"] != "0"]
    rmse = {m: np.sqrt(np.mean([float(r["tip_error_mm"]) ** 2 for r in steps
                                if r["method"] == m])) for m in {r["method"] for r in steps}}
    base, integ, comp, ret, aim, tube, tip, rtip = (rmse[f] for f in (
        "baseline (exact)", "peer (integral)", "peer (compensated)", "peer (retimed)",
        "peer (aimed)", "peer (tube)", "peer (tip)", "peer (retimed_tip)"))
    assert base > 0
    for r in rows:
        assert r["vs_baseline"] == pytest.approx(rmse[r["method"]] / base, rel=1e-9)
        assert r["vs_integral"] == pytest.approx(rmse[r["method"]] / integ, rel=1e-9)
        assert r["vs_compensated"] == pytest.approx(rmse[r["method"]] / comp, rel=1e-9)
        assert r["vs_retimed"] == pytest.approx(rmse[r["method"]] / ret, rel=1e-9)
        assert r["vs_aimed"] == pytest.approx(rmse[r["method"]] / aim, rel=1e-9)
        assert r["vs_tube"] == pytest.approx(rmse[r["method"]] / tube, rel=1e-9)
        assert r["vs_tip"] == pytest.approx(rmse[r["method"]] / tip, rel=1e-9)
        assert r["vs_retimed_tip"] == pytest.approx(rmse[r["method"]] / rtip, rel=1e-9)
        assert 0 <= r["collision_free"] <= 1
    report = (out / "report.md").read_text()
    for header in ("RMSE / baseline", "RMSE / integral", "RMSE / compensated",
                   "RMSE / aimed", "collision-free"):
        assert header in report
    with open(out / "metrics.csv") as fh:
        assert {"vs_baseline", "vs_integral", "collision_free"} <= set(next(csv.DictReader(fh)))


def test_suite_from_the_command_line(tmp_path):
    out = tmp_path / "suite"
    res = subprocess.run([sys.executable, "-m", "agents.evaluate", "--env",
                          "cdslm_gym/Reach-v0", "--suite", "heldout", "--no-peers", "--backend",
                          "kinematic",
                          "--out", str(out)], cwd=REPO_ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    with open(out / "cases.csv") as fh:
        assert [r["case"] for r in csv.DictReader(fh)] == [
            c.name for c in suite_cases("heldout", "cdslm_gym/Reach-v0")]
    assert "| all | baseline (exact) |" in res.stdout


def test_every_version_and_backend_id_runs_its_tasks_cases():
    """TipFollow-v1, its kinematic ids and v0 get the same cases; no task takes another's."""
    from cdslm_gym.envs.suites import suite_cases, task_of

    assert task_of("cdslm_gym/TipFollowKinematic-v1") == "cdslm_gym/TipFollow"
    names = {i: [c.name for c in suite_cases("heldout", i)] for i in (
        "cdslm_gym/TipFollow-v0", "cdslm_gym/TipFollow-v1", "cdslm_gym/TipFollowKinematic-v1",
        "cdslm_gym:cdslm_gym/TipFollowKinematic-v0")}
    assert len({tuple(v) for v in names.values()}) == 1 and names["cdslm_gym/TipFollow-v0"]
    reach = {c.name for c in suite_cases("heldout", "cdslm_gym/Reach-v1")}
    assert reach.isdisjoint(names["cdslm_gym/TipFollow-v0"])


def test_a_training_path_set_never_reaches_the_suite():
    """A run trained on ``num_paths`` evaluates the suite's own paths: each path case
    turns the set off (its random case draws from the reserved reset seed, not the set)."""
    import gymnasium as gym

    (c,) = [c for c in HELDOUT if c.name == "random-10000100"]
    trained = {"backend": "kinematic", "random_path": True, "num_paths": 5}
    env = gym.make(c.env_id, **{**trained, **c.overrides()})
    _, info = env.reset(seed=c.seed)
    assert "path_index" not in info and env.unwrapped.task.paths is None
    plain = gym.make(c.env_id, backend="kinematic", **c.overrides())
    plain.reset(seed=c.seed)
    np.testing.assert_array_equal(env.unwrapped.path.vertices, plain.unwrapped.path.vertices)
    fixed = HELDOUT[0]
    env = gym.make(fixed.env_id, **{**trained, **fixed.overrides()})
    env.reset(seed=fixed.seed)
    np.testing.assert_array_equal(env.unwrapped.path.vertices, fixed.path().vertices)
