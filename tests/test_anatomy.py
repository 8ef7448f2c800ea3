"""agents.anatomy: the split of a report's squared tip error by step kind, checked on a
steps.csv whose parts are known by construction."""

import csv

import numpy as np
import pytest

from agents.anatomy import anatomy, classify_steps, main

_FIELDS = ["method", "episode", "seed", "step", "feed_mm", "tip_error_mm"]


def _episode_feeds(max_feed_mm: float, step_mm: float = 6.0) -> np.ndarray:
    n = int(np.ceil(max_feed_mm / step_mm - 1e-9))
    return np.minimum(np.arange(n + 1) * step_mm, max_feed_mm)


def test_classify_marks_the_crossing_step_its_successor_and_a_short_last_step():
    feeds = _episode_feeds(787.5)
    parts = classify_steps(feeds, 150.0)
    assert parts.shape == (feeds.size - 1,)
    ends = feeds[1:]
    # the steps ending at 156, 162, 306, 312, ...: the feed passed j * 150 mm on the first
    want_exits = {round(150 * j + d, 6) for j in range(1, 6) for d in (6.0, 12.0)}
    assert {round(f, 6) for f in ends[parts == "exits"]} == want_exits
    assert list(ends[parts == "last"]) == [787.5]
    # a whole last step is not partial, and landing on a multiple is not yet a crossing
    parts = classify_steps(_episode_feeds(750.0), 150.0)
    assert "last" not in parts and parts[24] == "rest" and parts[25] == "exits"
    with pytest.raises(ValueError, match="reset row"):
        classify_steps(np.array([0.0]), 150.0)


def _write(folder, episodes):
    with open(folder / "steps.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, _FIELDS)
        w.writeheader()
        for method, seed, feeds, errors in episodes:
            for k, (f, e) in enumerate(zip(feeds, errors, strict=True)):
                w.writerow({"method": method, "episode": 0, "seed": seed, "step": k,
                            "feed_mm": f, "tip_error_mm": e})


def test_shares_and_rmses_are_those_of_the_parts(tmp_path):
    feeds = _episode_feeds(787.5)
    parts = classify_steps(feeds, 150.0)
    errors = np.concatenate([[0.0], np.where(parts == "exits", 1.0,
                                             np.where(parts == "last", 2.0, 0.5))])
    # two episodes of one method (a suite's cases share episode 0, told apart by seed)
    _write(tmp_path, [("policy", 1, feeds, errors), ("policy", 2, feeds, errors),
                      ("baseline (exact)", 1, feeds, np.full(feeds.size, 0.3))])
    rows = {r["method"]: r for r in anatomy(tmp_path, 0.15)}
    r = rows["policy"]
    n_ex, n_last, n = int((parts == "exits").sum()), 1, parts.size
    n_rest = n - n_ex - n_last
    total = n_ex * 1.0 + n_last * 4.0 + n_rest * 0.25
    assert r["steps"] == 2 * n
    assert r["exits_steps"] == pytest.approx(n_ex / n)
    assert r["exits_sq"] == pytest.approx(n_ex / total)
    assert r["last_sq"] == pytest.approx(4.0 / total)
    assert r["rest_sq"] == pytest.approx(0.25 * n_rest / total)
    assert (r["exits_rmse_mm"], r["last_rmse_mm"], r["away_rmse_mm"]) == pytest.approx(
        (1.0, 2.0, 0.5))
    assert r["rmse_mm"] == pytest.approx(np.sqrt(total / n))
    b = rows["baseline (exact)"]
    assert b["rmse_mm"] == pytest.approx(0.3) and b["exits_sq"] == pytest.approx(n_ex / n)


def test_cli_prints_a_table_and_refuses_a_folder_without_steps(tmp_path, capsys):
    feeds = _episode_feeds(60.0)
    _write(tmp_path, [("policy", 1, feeds, np.full(feeds.size, 0.1))])
    assert main([str(tmp_path), "--methods", "policy"]) == 0
    out = capsys.readouterr().out
    assert "| policy | 0.100 |" in out
    assert main([str(tmp_path / "missing")]) != 0
    assert "no steps.csv" in capsys.readouterr().err
