"""Shipped pretrained policies (cdslm_gym.pretrained): every file checked against the sha256
manifest before a model.zip (pickled code) is loaded; a tiny PPO run added, loaded and
evaluated end to end; damaged, missing, extra and unknown files refused by name."""

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents import evaluate as ev  # noqa: E402
from agents import train as tr  # noqa: E402
from agents.common import REPO_ROOT  # noqa: E402
from agents.runfolder import INCOMPLETE, load_vecnormalize  # noqa: E402
from cdslm_gym import pretrained  # noqa: E402
from cdslm_gym.pretrained import __main__ as pretrained_cli  # noqa: E402

KINEMATIC = REPO_ROOT / "configs" / "tipfollow_spiral_kinematic.yaml"
TINY = {"n_envs": 1, "n_steps": 64, "batch_size": 32, "n_epochs": 1,
        "policy_kwargs": {"net_arch": [8]}}
COMMAND = "python -m agents.train --algo ppo --config configs/tipfollow_spiral_kinematic.yaml"
FIGURE = "held-out tip RMSE 99 mm (a tiny test run)"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny PPO run folder (normalised observations, kinematic backend)."""
    return tr.train("ppo", config=KINEMATIC, env_kwargs={"max_feed": 0.12}, overrides=TINY,
                    seed=0, timesteps=192, out=tmp_path_factory.mktemp("runs") / "ppo",
                    eval_freq=0, save_freq=0, progress_bar=False, tensorboard=False)


@pytest.fixture
def root(run, tmp_path):
    """A fresh folder of policies holding the tiny run as ``tiny``."""
    root = tmp_path / "pretrained"
    pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root)
    return root


def test_shipped_manifest_parses_and_every_policy_verifies():
    doc = json.loads((pretrained.ROOT / pretrained.MANIFEST).read_text())
    assert doc["format"] == pretrained.FORMAT
    shipped = pretrained.list_policies()
    assert [p.name for p in shipped] == sorted(doc["policies"])
    for p in shipped:  # every file as the manifest says, and a figure a test re-measures
        assert pretrained.verify(p.name)
        assert p.check is not None and p.check["case"] and p.check["tip_rmse_mm"] > 0, p.name
    with pytest.raises(ValueError, match="unknown pretrained policy 'x'"):
        pretrained.load("x")


@pytest.mark.parametrize("name", [p.name for p in pretrained.list_policies()])
def test_shipped_policy_reaches_its_stated_figure(name):
    """Each shipped policy, loaded from the package, still reaches its stated held-out
    figure on its check case (within the stated relative tolerance): a change to the env,
    the physics or the loading that moves it fails here."""
    from agents.suite import remeasure

    got, check = remeasure(name)
    assert got == pytest.approx(check["tip_rmse_mm"], rel=check["rtol"]), check


def test_a_check_is_remeasured_and_validated(run, tmp_path, capsys):
    from agents.suite import remeasure

    root = tmp_path / "pretrained"
    pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root)
    with pytest.raises(ValueError, match="states no check"):
        remeasure("tiny", root=root)
    check = {"case": "helix", "tip_rmse_mm": 1.0, "env_kwargs": {"max_feed": 0.12}}
    pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root, overwrite=True,
                   check=check)
    got, stored = remeasure("tiny", root=root)
    assert stored == {"suite": "heldout", "rtol": 0.1, **check} and got > 0
    pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root, overwrite=True,
                   check={**check, "tip_rmse_mm": got})
    assert pretrained_cli.main(["--root", str(root), "check", "tiny"]) == 0
    assert "ok" in capsys.readouterr().out
    pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root, overwrite=True,
                   check={**check, "tip_rmse_mm": 2.0 * got})
    assert pretrained_cli.main(["--root", str(root), "check", "tiny"]) == 1
    assert "DIFFERS" in capsys.readouterr().out
    for bad, match in (({"case": "helix"}, "tip_rmse_mm"), ({"tip_rmse_mm": 1.0}, "case"),
                       ({**check, "rtol": 0.0}, "rtol"), ({**check, "x": 1}, "unknown")):
        with pytest.raises(ValueError, match=match):
            pretrained.add(run, "tiny2", command=COMMAND, figure=FIGURE, root=root,
                           check=bad)
    pretrained.add(run, "tiny3", command=COMMAND, figure=FIGURE, root=root,
                   check={**check, "case": "nope"})
    with pytest.raises(ValueError, match="not in suite 'heldout'"):
        remeasure("tiny3", root=root)


def test_add_writes_the_folder_and_its_manifest_entry(run, root):
    folder = root / "tiny"
    assert sorted(p.name for p in folder.iterdir()) == [
        "README.md", "config.yaml", "model.zip", "vecnormalize.npz"]  # never the .pkl
    entry = json.loads((root / pretrained.MANIFEST).read_text())["policies"]["tiny"]
    assert sorted(entry["files"]) == sorted(p.name for p in folder.iterdir())
    assert entry["files"]["model.zip"]["size"] == (run / "model.zip").stat().st_size
    readme = (folder / "README.md").read_text()
    assert COMMAND in readme and FIGURE in readme
    assert pretrained.list_policies(root=root) == [
        pretrained.PolicyInfo("tiny", FIGURE, COMMAND, "ppo", "cdslm_gym/TipFollow-v0")]
    assert len(pretrained.verify("tiny", root=root)) == 4
    with pytest.raises(ValueError, match="exists"):
        pretrained.add(run, "tiny", command=COMMAND, figure=FIGURE, root=root)
    with pytest.raises(ValueError, match="name must match"):
        pretrained.add(run, "../up", command=COMMAND, figure=FIGURE, root=root)


def test_loaded_policy_acts_as_the_runs_own_model(run, root):
    from stable_baselines3.common.vec_env import DummyVecEnv

    own = ev.load_agent(run)
    env = ev.eval_setup([own]).make()
    try:
        vn = load_vecnormalize(own.vecnormalize, DummyVecEnv([lambda: env]))
        pol = pretrained.load("tiny", root=root)
        assert pol.info.figure == FIGURE and pol.statistics is not None
        obs, _ = env.reset(seed=3)
        for _ in range(10):
            want = own.model.predict(vn.normalize_obs(obs), deterministic=True)[0]
            np.testing.assert_array_equal(pol.normalize_obs(obs), vn.normalize_obs(obs))
            np.testing.assert_array_equal(pol.predict(obs), want)
            obs, *_ = env.step(want)
        with_env = pretrained.load("tiny", env=env, root=root)
        assert with_env.model.get_env() is with_env.env
        np.testing.assert_array_equal(with_env.env.obs_rms.mean, vn.obs_rms.mean)
    finally:
        env.close()


def test_a_changed_byte_is_refused_naming_the_file(root):
    path = root / "tiny" / "model.zip"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"model\.zip has sha256 .*will not be loaded"):
        pretrained.load("tiny", root=root)
    path.write_bytes(bytes(data) + b"\0")
    with pytest.raises(ValueError, match=r"model\.zip has size"):
        pretrained.verify("tiny", root=root)


def test_missing_and_extra_files_are_refused(root):
    (root / "tiny" / "vecnormalize.pkl").write_bytes(b"anything")
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl is not in the manifest"):
        pretrained.load("tiny", root=root)
    (root / "tiny" / "vecnormalize.pkl").unlink()
    (root / "tiny" / "vecnormalize.npz").unlink()
    with pytest.raises(ValueError, match=r"vecnormalize\.npz is missing.*will not be loaded"):
        pretrained.load("tiny", root=root)


def test_unknown_name_and_foreign_manifest_are_refused(root):
    with pytest.raises(ValueError, match="unknown pretrained policy 'other'.*lists: tiny"):
        pretrained.load("other", root=root)
    doc = json.loads((root / pretrained.MANIFEST).read_text())
    (root / pretrained.MANIFEST).write_text(json.dumps({**doc, "format": 2}))
    with pytest.raises(ValueError, match="format 2; this version reads format 1"):
        pretrained.load("tiny", root=root)


def test_add_refuses_an_incomplete_run(run, tmp_path):
    staged = tmp_path / "ppo.incomplete"
    shutil.copytree(run, staged)
    (staged / INCOMPLETE).write_text("killed")
    with pytest.raises(ValueError, match="incomplete run"):
        pretrained.add(staged, "tiny", command=COMMAND, figure=FIGURE, root=tmp_path / "p")
    assert not (tmp_path / "p" / "tiny").exists()


def test_evaluate_a_pretrained_policy_end_to_end(root, tmp_path, capsys):
    rows = ev.evaluate("pretrained:tiny", pretrained_root=root, episodes=1,
                       baseline_method="exact", plots=False)
    assert [r["method"] for r in rows] == ["pretrained (tiny)", "baseline (exact)"]
    assert np.isfinite(rows[0]["tip_rmse_mm"])
    out = tmp_path / "report"
    assert ev.main(["--model", "pretrained:tiny", "--pretrained-root", str(root),
                    "--episodes", "1", "--no-plots", "--no-peers", "--baseline-method",
                    "none", "--out", str(out)]) == 0
    assert "pretrained:tiny" in (out / "report.md").read_text()
    assert ev.main(["--model", "pretrained:nope", "--pretrained-root", str(root)]) == 2
    assert "unknown pretrained policy 'nope'" in capsys.readouterr().err


def test_command_line_add_list_verify(run, tmp_path, capsys):
    root = str(tmp_path / "p")
    assert pretrained_cli.main(["--root", root, "add", str(run), "cli", "--command",
                                COMMAND, "--figure", FIGURE]) == 0
    assert pretrained_cli.main(["--root", root, "list"]) == 0
    assert pretrained_cli.main(["--root", root, "verify", "cli"]) == 0
    out = capsys.readouterr().out
    assert f"cli: {FIGURE}" in out and "4 files match the manifest" in out
    assert pretrained_cli.main(["list"]) == 0
    shipped = capsys.readouterr().out  # the package's own
    assert all(f"{p.name}: {p.figure}" in shipped for p in pretrained.list_policies())
    assert pretrained_cli.main(["--root", str(tmp_path / "empty"), "list"]) != 0  # no manifest


def test_the_docs_name_only_shipped_policies():
    """Every ``pretrained:<name>`` the README and docs/results.md show is in the manifest
    (a renamed or dropped policy would leave a command that fails)."""
    import re

    shipped = {info.name for info in pretrained.list_policies()}
    for doc in ("README.md", "docs/results.md"):
        named = set(re.findall(r"pretrained:([a-z0-9][a-z0-9_.-]*[a-z0-9])",
                               (REPO_ROOT / doc).read_text(encoding="utf-8")))
        assert named, doc
        assert named <= shipped, (doc, sorted(named - shipped))
