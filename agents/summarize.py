"""Seeds' evaluations into one row each: the learning table of the README from the report
folders of ``agents.evaluate`` (``metrics.csv``, and ``cases.csv`` of a suite).

::

    python -m agents.summarize "v1, randomized=reports/v1dr-s*/heldout" \\
        "v0 pair=reports/v0-s*/heldout" [--markdown]

Each argument is ``LABEL=GLOB``: the folders matching ``GLOB`` are one setting's seeds
(one trained policy each, evaluated on the same cases with the baseline and the peers).
Per setting, over the seeds: the policy's pooled tip RMSE (mean, standard deviation and
range), its ratio to the open-loop exact baseline's and to the best scripted peer's on the
same episodes, and over the cases of a suite the median and the largest per-case ratio to
the baseline, the smallest progress and the collision-free rate. A folder whose policy row
or baseline row is missing is an error naming it, never left out.
"""

from __future__ import annotations

import argparse
import csv
import glob
import statistics
import sys
from pathlib import Path

if not __package__:  # run as a file: make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main

__all__ = ["read_report", "summarize_seeds", "main"]


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _policy(rows: list[dict], where: Path) -> list[dict]:
    own = [r for r in rows if not r["method"].startswith(("baseline", "peer"))]
    if not own:
        raise ValueError(f"{where}: no policy row (only the baseline and the peers)")
    names = {r["method"] for r in own}
    if len(names) > 1:
        raise ValueError(f"{where}: several policies {sorted(names)}; summarize one per folder")
    return own


def read_report(folder) -> dict:
    """One evaluation folder: ``{"rmse", "vs_baseline", "vs_peer", "cases": [per-case
    ratio to the baseline], "progress", "collision_free", "baseline", "peer"}`` (mm and
    ratios; ``cases`` empty for an evaluation on seeds)."""
    folder = Path(folder)
    metrics = folder / "metrics.csv"
    if not metrics.is_file():
        raise ValueError(f"{folder}: no metrics.csv (not an agents.evaluate report folder)")
    rows = _rows(metrics)
    (pol,) = _policy(rows, metrics)
    base = [r for r in rows if r["method"].startswith("baseline")]
    if not base:
        raise ValueError(f"{metrics}: no baseline row (evaluate without --baseline-method none)")
    peer_rows = {r["method"]: r for r in rows if r["method"].startswith("peer")}
    peers = {k: float(r["tip_rmse_mm"]) for k, r in peer_rows.items()}
    best = min(peers, key=peers.get) if peers else None
    out = {"rmse": float(pol["tip_rmse_mm"]), "baseline": float(base[0]["tip_rmse_mm"]),
           "vs_baseline": float(pol["vs_baseline"]),
           "peer": peers.get(best, float("nan")), "best_peer": best,
           "vs_peer": float(pol["tip_rmse_mm"]) / peers[best] if best else float("nan"),
           "progress": float(pol["progress"]), "collision_free": float(pol["collision_free"]),
           "baseline_collision_free": float(base[0]["collision_free"]),
           "peer_collision_free": (float(peer_rows[best]["collision_free"]) if best
                                   else float("nan")),
           "steps": float(pol["episode_length"]), "cases": []}
    cases = folder / "cases.csv"
    if cases.is_file():
        per = _policy(_rows(cases), cases)
        out["cases"] = [float(r["vs_baseline"]) for r in per]
        out["progress"] = min(float(r["progress"]) for r in per)
    return out


def summarize_seeds(label: str, folders) -> dict:
    """The row of one setting from its seeds' folders (:func:`read_report` each)."""
    reps = [read_report(f) for f in folders]
    if not reps:
        raise ValueError(f"{label}: no report folder matched")
    rmse = [r["rmse"] for r in reps]
    cases = [c for r in reps for c in r["cases"]]
    return {"label": label, "seeds": len(reps), "rmse_mean": statistics.fmean(rmse),
            "rmse_std": statistics.stdev(rmse) if len(rmse) > 1 else 0.0,
            "rmse_min": min(rmse), "rmse_max": max(rmse),
            "baseline": statistics.fmean(r["baseline"] for r in reps),
            "peer": statistics.fmean(r["peer"] for r in reps),
            "best_peer": reps[0]["best_peer"],
            "vs_baseline": statistics.fmean(r["vs_baseline"] for r in reps),
            "vs_peer": statistics.fmean(r["vs_peer"] for r in reps),
            "case_median": statistics.median(cases) if cases else float("nan"),
            "case_max": max(cases) if cases else float("nan"),
            "progress": min(r["progress"] for r in reps),
            "collision_free": statistics.fmean(r["collision_free"] for r in reps),
            "baseline_collision_free": statistics.fmean(r["baseline_collision_free"]
                                                        for r in reps),
            "peer_collision_free": statistics.fmean(r["peer_collision_free"] for r in reps),
            "steps": statistics.fmean(r["steps"] for r in reps)}


def _fmt(x: float, digits: int = 3) -> str:
    return "-" if x != x else f"{x:.{digits}g}"


def _pct(x: float) -> str:
    return "-" if x != x else f"{100 * x:.0f}%"


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    head = ("| setting | seeds | policy tip RMSE (mm), mean ± sd [min, max] | baseline (mm) | "
            "best peer (mm) | policy / baseline | policy / best peer | per-case / baseline, "
            "median (max) | progress, min | collision-free (baseline, best peer) |")
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        peer = r["best_peer"].removeprefix("peer (").removesuffix(")") if r["best_peer"] else "-"
        lines.append(
            f"| {r['label']} | {r['seeds']} | {_fmt(r['rmse_mean'])} ± {_fmt(r['rmse_std'], 2)} "
            f"[{_fmt(r['rmse_min'])}, {_fmt(r['rmse_max'])}] | {_fmt(r['baseline'])} | "
            f"{_fmt(r['peer'])} ({peer}) | {_fmt(r['vs_baseline'])} | {_fmt(r['vs_peer'])} | "
            f"{_fmt(r['case_median'])} ({_fmt(r['case_max'])}) | {100 * r['progress']:.1f}% | "
            f"{_pct(r['collision_free'])} ({_pct(r['baseline_collision_free'])}, "
            f"{_pct(r['peer_collision_free'])}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.summarize",
                                 description=__doc__.split("\n\n")[0],
                                 formatter_class=HelpFormatter)
    ap.add_argument("settings", nargs="+", metavar="LABEL=GLOB",
                    help="a setting's label and a glob of its seeds' report folders")
    add_debug_flag(ap)
    args = ap.parse_args(argv)

    def body() -> int:
        rows = []
        for item in args.settings:
            label, sep, pattern = item.partition("=")
            if not sep or not label or not pattern:
                raise ValueError(f"expected LABEL=GLOB, got {item!r}")
            rows.append(summarize_seeds(label, sorted(glob.glob(pattern))))
        print(table(rows))
        return 0

    return guarded_main("agents.summarize", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
