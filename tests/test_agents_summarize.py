"""agents.summarize: seeds' evaluation folders into one row, against a hand computation."""

import csv
import statistics

import pytest

from agents import summarize as sm

FIELDS = ["case", "method", "tip_rmse_mm", "vs_baseline", "progress", "collision_free",
          "episode_length"]


def _folder(tmp_path, name, policy, baseline, peers, cases):
    """A report folder: metrics.csv (pooled) and cases.csv (per case: (policy, baseline))."""
    d = tmp_path / name
    d.mkdir()

    def write(fname, rows):
        with open(d / fname, "w", newline="") as fh:
            w = csv.DictWriter(fh, FIELDS)
            w.writeheader()
            w.writerows(rows)

    def row(case, method, rmse, base):
        return {"case": case, "method": method, "tip_rmse_mm": rmse, "vs_baseline": rmse / base,
                "progress": 0.995, "collision_free": 1.0, "episode_length": 125}

    pooled = [row("all", "ppo (run)", policy, baseline), row("all", "baseline (exact)",
                                                             baseline, baseline)]
    pooled += [row("all", f"peer ({k})", v, baseline) for k, v in peers.items()]
    write("metrics.csv", pooled)
    per = []
    for i, (p, b) in enumerate(cases):
        per += [row(f"c{i}", "ppo (run)", p, b), row(f"c{i}", "baseline (exact)", b, b)]
    write("cases.csv", per)
    return d


def test_seeds_summarize_as_computed_by_hand(tmp_path):
    a = _folder(tmp_path, "s0", 4.0, 10.0, {"integral": 5.0, "compensated": 9.0},
                [(2.0, 4.0), (3.0, 3.0)])
    b = _folder(tmp_path, "s1", 6.0, 10.0, {"integral": 5.0, "compensated": 9.0},
                [(1.0, 4.0), (6.0, 5.0)])
    row = sm.summarize_seeds("x", [a, b])
    assert row["seeds"] == 2
    assert row["rmse_mean"] == 5.0 and row["rmse_std"] == pytest.approx(statistics.stdev([4, 6]))
    assert (row["rmse_min"], row["rmse_max"]) == (4.0, 6.0)
    assert row["best_peer"] == "peer (integral)" and row["peer"] == 5.0
    assert row["vs_baseline"] == pytest.approx(0.5) and row["vs_peer"] == pytest.approx(1.0)
    assert row["case_median"] == pytest.approx(statistics.median([0.5, 1.0, 0.25, 1.2]))
    assert row["case_max"] == pytest.approx(1.2)
    text = sm.table([row])
    assert "| x | 2 | 5 ± 1.4 [4, 6] | 10 | 5 (integral) | 0.5 | 1 | 0.75 (1.2)" in text


def test_a_folder_without_its_rows_is_named(tmp_path, capsys):
    with pytest.raises(ValueError, match="no report folder matched"):
        sm.summarize_seeds("x", [])
    with pytest.raises(ValueError, match="no metrics.csv"):
        sm.read_report(tmp_path)
    assert sm.main([f"x={tmp_path}/nothing*"]) != 0
    assert "no report folder matched" in capsys.readouterr().err
