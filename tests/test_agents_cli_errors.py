"""The command lines answer bad input with one line naming the input and what is allowed,
exit code 2 and no traceback (``--debug`` shows it), before any work."""

import shutil
import subprocess
import sys

import pytest

pytest.importorskip("stable_baselines3")

from agents import compare as compare_cli  # noqa: E402
from agents import evaluate as ev  # noqa: E402
from agents import train as tr  # noqa: E402
from agents.common import REPO_ROOT  # noqa: E402
from cdslm_gym.tools import cli  # noqa: E402

KINEMATIC = REPO_ROOT / "configs" / "tipfollow_spiral_kinematic.yaml"
TINY = ["--algo", "ppo", "--config", str(KINEMATIC), "--env-kwargs", "max_feed:0.12",
        "--params", "n_envs:1", "n_steps:64", "batch_size:32", "n_epochs:1",
        "policy_kwargs:dict(net_arch=[8])", "--eval-freq", "0", "--save-freq", "0",
        "--no-progress", "--no-tensorboard"]


def one_line_error(capsys, prog, *words):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"{prog}: error:") and "Traceback" not in err[0], err
    for w in words:
        assert w in err[0], (w, err[0])
    return err[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    assert tr.main([*TINY, "--timesteps", "64", "--out", str(out)]) == 0
    return out


def test_train_refuses_bad_files_and_ids(tmp_path, capsys):
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("env_id: cdslm_gym/TipFollow-v0\nenv_kwargs: {backend: [kinematic\n")
    as_list = tmp_path / "list.yaml"
    as_list.write_text("env_id: cdslm_gym/TipFollow-v0\nenv_kwargs: [backend, kinematic]\n")
    hp_bad = tmp_path / "hp.yml"
    hp_bad.write_text("default: {n_steps: 64\n")
    out = tmp_path / "out"
    cases = (
        (["--config", str(bad_yaml)], ["bad.yaml", "not valid YAML", "line"]),
        (["--config", str(as_list)], ["env_kwargs", "mapping", "list"]),
        (["--config", str(tmp_path / "none.yaml")], ["does not exist"]),
        (["--env", "nonexistent"], ["unknown env id", "nonexistent",
                                    "cdslm_gym/TipFollow-v0"]),
        (["--hyperparams", str(hp_bad)], ["hp.yml", "not valid YAML"]),
        (["--params", "n_steps:abc"], []),
        (["--params", "n_envs:0"], ["n_envs"]),
        (["--env-kwargs", "nokeyvalue"], ["key:value", "nokeyvalue"]),
    )
    for extra, words in cases:
        args = ["--algo", "ppo", "--timesteps", "64", "--out", str(out), "--no-progress",
                "--eval-freq", "0", "--save-freq", "0", "--no-tensorboard"]
        if "--config" not in extra and "--env" not in extra:
            args += ["--config", str(KINEMATIC)]
        assert tr.main([*args, *extra]) == 2, extra
        one_line_error(capsys, "agents.train", *words)
        assert not out.exists() and not (tmp_path / "out.incomplete").exists(), extra


def test_train_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ValueError, match="unknown env id"):
        tr.main(["--algo", "ppo", "--env", "nonexistent", "--out", str(tmp_path / "o"),
                 "--debug"])


def test_params_spellings(tmp_path, capsys):
    for flag in ("-params", "--params"):
        assert tr.main(["--algo", "ppo", "--config", str(KINEMATIC), flag, "n_stepz:1",
                        "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "n_stepz" in err and ("deprecated" in err) == (flag == "-params")


def test_evaluate_refuses_broken_files(run, tmp_path, capsys):
    def copy(name):
        dst = tmp_path / name
        shutil.copytree(run, dst)
        return dst

    zip_cut = copy("zipcut")
    data = (zip_cut / "model.zip").read_bytes()
    (zip_cut / "model.zip").write_bytes(data[: len(data) // 3])
    npz_cut = copy("npzcut")
    data = (npz_cut / "vecnormalize.npz").read_bytes()
    (npz_cut / "vecnormalize.npz").write_bytes(data[: len(data) // 2])
    cases = (
        (["--model", str(zip_cut)], ["model.zip", "cannot be loaded"]),
        (["--model", str(npz_cut)], ["vecnormalize.npz", "cannot be read"]),
        (["--model", str(run), "--env-kwargs", "n_lookahead:2"],
         ["observation shape", "trained on"]),
        (["--model", str(run), "--seed", "-1"], ["seed", "-1"]),
        (["--model", str(run), "--episodes", "0"], ["episodes", "0"]),
        (["--model", str(run), "--device", "cuda:7"], ["cuda:7"]),
        (["--model", str(run), "--env-kwargs", "n_stepz:2"], ["n_stepz"]),
        (["--model", str(tmp_path / "nothing")], ["neither a run folder nor a model file"]),
        (["--model", str(run), "--out", "/proc/no/such/place"], ["out",
                                                                  "not writable"]),
    )
    for args, words in cases:
        argv = [*args, "--episodes", "1", "--no-plots"] if "--episodes" not in args else \
            [*args, "--no-plots"]
        if "--out" not in args:
            argv += ["--out", str(tmp_path / "report")]
        assert ev.main(argv) == 2, args
        one_line_error(capsys, "agents.evaluate", *words)
    assert compare_cli.main(["--models", str(zip_cut), "--out", str(tmp_path / "c")]) == 2
    one_line_error(capsys, "agents.compare", "cannot be loaded")


def test_help_texts_have_no_markup_and_show_examples():
    for module in ("agents.train", "agents.evaluate", "agents.compare", "agents.demo"):
        done = subprocess.run([sys.executable, "-m", module, "--help"], cwd=REPO_ROOT,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        text = done.stdout
        assert "``" not in text and ":func:" not in text and ":mod:" not in text, module
        assert "examples:" in text, module
        if module != "agents.demo":
            assert "pickle" in text, module  # a model.zip is code: said in --help
        if module == "agents.evaluate":  # every peer --model peer:<name> takes is named
            from cdslm_gym.envs.peers import PEERS

            flat = " ".join(text.split())
            assert all(f"peer:{name}" in flat or f" {name}," in flat or f" {name})" in flat
                       for name in PEERS), flat
    text = subprocess.run([sys.executable, "-m", "agents.train", "--help"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120).stdout
    for flag in ("--seed", "--device", "--n-envs", "--eval-episodes", "--backend"):
        line = text[text.index(flag):].split("\n--")[0]
        assert len(line.split(None, 2)) > 2, flag  # has a help text


def test_cdslm_gym_help_and_unwritable_outputs(tmp_path, capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for cmd in ("reproduce", "bench", "courses"):
        assert f"  {cmd} " in out  # one described line per subcommand
    assert cli.main(["bench", "--help"]) == 0
    out = capsys.readouterr().out
    assert all(b in out for b in ("tipfollow", "sim", "env"))
    blocker = tmp_path / "file"
    blocker.write_text("")
    for cmd in (["reproduce", "--out", str(blocker / "x")],
                ["courses", "--out", str(blocker / "x.png"), "--backend", "kinematic"],
                ["courses", "--out", str(tmp_path), "--backend", "kinematic"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(cmd)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "--out" in err and "Traceback" not in err
