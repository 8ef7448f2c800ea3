"""Where a report's tip error lies: the squared tip error of an ``agents.evaluate`` report's
``steps.csv`` split by what the arm does on each step.

::

    python -m agents.anatomy reports/ho-s0 reports/oc-s1 [--methods distilled baseline]

Per report folder and method, over the steps 1..T of every episode (the RMSE's steps):

* **section exits**: the step on which the feed passes a multiple of the link length L
  (a section leaves the guide tube: from then on its joint can bend, and the exact
  tip-following's joint rates change at once, a kink in the reference) and the step after
  it;
* **partial last step**: an episode's last step where it is shorter than the episode's
  full steps (the feed reaches ``max_feed`` between two steps, as on ObstacleCourse's
  0.7875 m with 6 mm steps: the arm stops within one control period);
* **the rest**.

Each part's share of the steps, its share of the squared error and the RMSE over it; the
RMSE without the first two parts says what a controller does away from those events.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

if not __package__:  # run as a file: make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.core.validation import check_real
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main

__all__ = ["PARTS", "classify_steps", "anatomy", "main"]

#: The parts of :func:`anatomy`, in its rows' order.
PARTS = ("exits", "last", "rest")
_TOL_MM = 1e-6


def classify_steps(feed_mm: np.ndarray, link_length_mm: float) -> np.ndarray:
    """The part of each step of one episode (``feed_mm`` (T + 1,): the feed after each of
    its steps, the reset's first): ``(T,)`` array of :data:`PARTS` names for steps 1..T."""
    feed = np.asarray(feed_mm, dtype=float)
    if feed.ndim != 1 or feed.size < 2:
        raise ValueError(f"an episode needs its reset row and at least one step, got "
                         f"{feed.size} rows")
    advance = np.diff(feed)
    # sections past the port: the multiples j L (j >= 1) the feed has passed
    past = np.maximum(0, np.floor((feed - _TOL_MM) / link_length_mm)).astype(int)
    crossing = past[1:] > past[:-1]
    exits = crossing.copy()
    exits[1:] |= crossing[:-1]
    parts = np.where(exits, "exits", "rest").astype(object)
    full = np.max(advance)
    if advance.size > 1 and advance[-1] < full - 1e-3 and not exits[-1]:
        parts[-1] = "last"
    return parts


def anatomy(folder, link_length: float | None = None) -> list[dict]:
    """The rows of one report folder (its ``steps.csv``): per method, ``{"method",
    "steps", "rmse_mm"}`` and per part of :data:`PARTS` ``{part}_steps`` (share of the
    steps), ``{part}_sq`` (share of the squared error) and ``{part}_rmse_mm`` (NaN where
    the part has no step), and ``away_rmse_mm`` (the RMSE over ``rest``)."""
    link = RobotConfig().link_length if link_length is None else link_length
    link = check_real("link_length", link, low=0.0, high=10.0, low_open=True)
    path = Path(folder) / "steps.csv"
    if not path.is_file():
        raise ValueError(f"{folder}: no steps.csv (not an agents.evaluate report folder)")
    episodes: dict = defaultdict(list)
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            key = (r["method"], r["seed"], r["episode"])
            episodes[key].append((int(r["step"]), float(r["feed_mm"]),
                                  float(r["tip_error_mm"])))
    per_method: dict = defaultdict(lambda: ([], []))
    for (method, _, _), rows in episodes.items():
        rows.sort()
        if rows[0][0] != 0:
            raise ValueError(f"{path}: an episode of {method!r} has no reset row (step 0)")
        feed = np.array([r[1] for r in rows])
        err = np.array([r[2] for r in rows[1:]])
        parts, errs = per_method[method]
        parts.append(classify_steps(feed, 1e3 * link))
        errs.append(err)
    out = []
    for method, (parts, errs) in per_method.items():
        p, e2 = np.concatenate(parts), np.concatenate(errs) ** 2
        total = e2.sum()
        row = {"method": method, "steps": int(p.size), "rmse_mm": float(np.sqrt(e2.mean()))}
        for part in PARTS:
            sel = p == part
            row[f"{part}_steps"] = float(sel.mean())
            row[f"{part}_sq"] = float(e2[sel].sum() / total) if total > 0 else float("nan")
            row[f"{part}_rmse_mm"] = float(np.sqrt(e2[sel].mean())) if sel.any() else float(
                "nan")
        row["away_rmse_mm"] = row["rest_rmse_mm"]
        out.append(row)
    return out


def _pct(x: float) -> str:
    return "-" if x != x else f"{100 * x:.1f}%"


def _mm(x: float) -> str:
    return "-" if x != x else f"{x:.3f}"


def table(rows: list[tuple[str, dict]]) -> str:
    """``(report, row)`` pairs as a Markdown table."""
    lines = ["| report | method | tip RMSE (mm) | section exits: steps, sq. error, RMSE | "
             "partial last step: steps, sq. error, RMSE | RMSE of the rest (mm) |",
             "|---|---|---:|---:|---:|---:|"]
    for name, r in rows:
        lines.append(
            f"| {name} | {r['method']} | {_mm(r['rmse_mm'])} | {_pct(r['exits_steps'])}, "
            f"{_pct(r['exits_sq'])}, {_mm(r['exits_rmse_mm'])} | {_pct(r['last_steps'])}, "
            f"{_pct(r['last_sq'])}, {_mm(r['last_rmse_mm'])} | {_mm(r['away_rmse_mm'])} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.anatomy",
                                 description=__doc__.split("\n\n")[0],
                                 formatter_class=HelpFormatter)
    ap.add_argument("reports", nargs="+", metavar="REPORT",
                    help="agents.evaluate report folders (each with its steps.csv)")
    ap.add_argument("--link-length", type=float, default=None,
                    help="the arm's link length L (m); default the paper's arm's")
    ap.add_argument("--methods", nargs="*", default=None, metavar="PREFIX",
                    help="only the methods whose name starts with one of these")
    add_debug_flag(ap)
    args = ap.parse_args(argv)

    def body() -> int:
        rows = []
        for folder in args.reports:
            for r in anatomy(folder, args.link_length):
                if args.methods is None or r["method"].startswith(tuple(args.methods)):
                    rows.append((Path(folder).name, r))
        print(table(rows))
        return 0

    return guarded_main("agents.anatomy", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
