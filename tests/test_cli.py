import json

from cdslm_gym.tipfollow import METHODS
from cdslm_gym.tools import cli
from cdslm_gym.tools.reproduce import METHOD_ORDER


def test_every_method_is_reproduced():
    assert set(METHOD_ORDER) == set(METHODS)


def test_reproduce_prints_both_tables_and_writes_figures(tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Table 2 analogue" in out and "Table 3 analogue" in out
    assert "0.6276" in out and "0.2971" in out and "53.6" in out
    for name in ("metrics.json", "metrics.csv", "fig12_robot_3d.png", "fig14_tip_position.png",
                 "fig15_cable_lengths.png", "fig16_tracking_error.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["methods"]["exact"]["tip_rmse_m"] <= 1e-9
    assert doc["methods"]["yardstick-interp"]["tip_rmse_m"] < doc["methods"]["yardstick"][
        "tip_rmse_m"]
    lines = (tmp_path / "metrics.csv").read_text().splitlines()
    assert len(lines) == 127  # header + feeds 0..125
    # issue #13 item 5: the two readings of Table 3's interpolation, printed and written
    assert "Table 3, two readings of the interpolation" in out
    readings = doc["table3_readings"]
    assert [r["reading"] for r in readings["rows"]] == ["ours", "fig8-literal", "fig8-literal"]
    assert " ".join(readings["verdict"].split()) in " ".join(out.split())
    assert "fig8_literal_arc1mm_interp_tip_error_m" in lines[0].split(",")


def test_bench_env_prints_every_row(capsys):
    assert cli.main(["bench", "env", "--steps", "10", "--rounds", "1", "--no-subproc",
                     "--num-envs", "4"]) == 0
    out = capsys.readouterr().out
    for row in ("Reacher-v5", "Ant-v5", "cdslm_gym/TipFollow-v0", "ObstacleCourse-v0",
                "num_courses=4", "baseline actions", "batched", "random_path=True",
                "physics", "batched physics", "cdslm_gym/TipFollow-v1"):
        assert row in out, row
    assert "failed" not in out


def test_bench_tipfollow_runs(capsys):
    assert cli.main(["bench", "tipfollow", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "bisection" in out and "goal" in out


def test_bad_spacing_is_refused():
    import pytest

    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--spacing-mm", "0"])


def test_usage_and_bad_commands(capsys):
    assert cli.main([]) == 0
    assert "reproduce" in capsys.readouterr().out
    assert cli.main(["fly"]) == 2
    assert cli.main(["bench", "nothing"]) == 2


def test_courses_renders_each_course_with_the_baseline_in_it(tmp_path, capsys):
    """cdslm-gym courses: one panel per seed, the course of that reset seed, the baseline
    fed in and clear of it; the frames are not blank; bad input is refused."""
    import gymnasium as gym
    import pytest

    from cdslm_gym.tools.gallery import course_frames

    out = tmp_path / "c.png"
    assert cli.main(["courses", "--seeds", "3", "4", "--backend", "kinematic", "--width",
                     "64", "--height", "48", "--at", "0.3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert out.stat().st_size > 0 and "wrote:" in printed
    frames = course_frames([3], backend="kinematic", at=0.3, width=64, height=48)
    env = gym.make("cdslm_gym/ObstacleCourse-v0", backend="kinematic").unwrapped
    env.reset(seed=3)
    fr = frames[0]
    assert fr.kind == env.course.kind and fr.kind in printed
    assert fr.n_obstacles == len(env.course.scene.obstacles)
    assert 0.3 * fr.max_feed <= fr.feed < 0.3 * fr.max_feed + 0.007
    assert fr.min_clearance >= env.course.clearance - 1e-4
    assert fr.image.shape == (48, 64, 3) and fr.image.std() > 1.0
    for bad in (["--at", "0"], ["--seeds", "-1"], ["--width", "8"]):
        with pytest.raises(SystemExit):
            cli.main(["courses", "--backend", "kinematic", *bad])
    with pytest.raises(ValueError, match="seeds"):
        course_frames([])
    with pytest.raises(ValueError, match="backend"):
        course_frames([1], backend="pybullet")
