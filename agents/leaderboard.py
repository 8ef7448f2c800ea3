"""The statistics of a benchmark (:mod:`agents.benchmark`), with ``rliable``: a pure
function of a score table, so that ``python -m agents.benchmark report FOLDER`` reruns it
offline.

Scores (one row per finished trial and metric, ``scores.csv``):

* ``rmse_score``: the baseline's held-out tip RMSE over the policy's, both pooled over all
  steps of all cases of the suite (:mod:`agents.suite`): higher is better, 1 is the exact
  baseline, 0.5 a policy with twice its error;
* ``collision_free`` (ObstacleCourse only): the policy's fraction of held-out courses
  without a collision.

Per task and metric, :func:`aggregate` gives every method's (algorithm and budget) IQM
(``rliable.metrics.aggregate_iqm``) with its 95 % stratified-bootstrap interval
(``rliable.library.get_interval_estimates``, one task, the training seeds as runs), its
median and mean, the probability of improvement ``P(X > Y)`` of every pair of methods (X
before Y in sorted order; ``P(Y > X) = 1 - P(X > Y)``;
``rliable.metrics.probability_of_improvement`` with its interval) and the performance
profiles (``rliable.library.create_performance_profile``).
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["METRICS", "SCORE_COLUMNS", "Aggregate", "aggregate", "format_leaderboard",
           "write_plots", "read_scores"]

#: The metrics of a score table and what the leaderboard calls them.
METRICS = {"rmse_score": "baseline RMSE / policy RMSE",
           "collision_free": "collision-free rate"}
#: The columns of ``scores.csv``.
SCORE_COLUMNS = ("task", "method", "algorithm", "budget", "seed", "metric", "score", "trial")


@dataclass
class Aggregate:
    """What :func:`aggregate` computes. ``rows``: one per task, metric and method
    (``n``, ``iqm``, ``iqm_low``, ``iqm_high``, ``median``, ``mean``); ``improvement``: one
    per task, metric and pair, X before Y in sorted order (``x``, ``y``, ``p``, ``p_low``,
    ``p_high``: the probability that a run of X scores above a run of Y); ``profiles``:
    ``{(task, metric): (taus, {method: fraction}, {method: (2, len(taus)) interval})}``."""

    rows: list[dict] = field(default_factory=list)
    improvement: list[dict] = field(default_factory=list)
    profiles: dict = field(default_factory=dict)
    reps: int = 2000
    seed: int = 0
    confidence: float = 0.95


def _check_scores(scores: Sequence[Mapping]) -> None:
    if not isinstance(scores, Sequence) or isinstance(scores, str | bytes):
        raise TypeError(f"scores must be a sequence of rows (mappings), got "
                        f"{type(scores).__name__}")
    for i, row in enumerate(scores):
        missing = [k for k in ("task", "method", "metric", "score") if k not in row]
        if missing:
            raise ValueError(f"scores row {i} lacks {missing}: {dict(row)}")
        if row["metric"] not in METRICS:
            raise ValueError(f"scores row {i}: metric must be one of {list(METRICS)}, got "
                             f"{row['metric']!r}")
        value = float(row["score"])
        if not math.isfinite(value):
            raise ValueError(f"scores row {i} (trial {row.get('trial', '?')}, "
                             f"{row['metric']}) has a non-finite score {value}; a policy "
                             "RMSE of 0 or a baseline RMSE of 0 or NaN cannot be scored")


def _groups(scores) -> dict:
    """``{(task, metric): {method: array of scores}}``, tasks, metrics and methods in
    sorted order (the bootstrap draws depend on the order)."""
    out: dict = {}
    for row in scores:
        out.setdefault((str(row["task"]), str(row["metric"])), {}).setdefault(
            str(row["method"]), []).append(float(row["score"]))
    return {k: {m: np.asarray(v, dtype=float) for m, v in sorted(out[k].items())}
            for k in sorted(out)}


def _taus(arrays) -> np.ndarray:
    top = max(float(a.max()) for a in arrays.values())
    return np.linspace(0.0, max(top, 1.0) * 1.05, 41)


def aggregate(scores: Sequence[Mapping], *, reps: int = 2000, seed: int = 0,
              confidence: float = 0.95) -> Aggregate:
    """IQM, intervals, probability of improvement and performance profiles of a score table
    (rows with ``task``, ``method``, ``metric``, ``score``; see the module docstring).

    Every (task, metric) is bootstrapped with ``random_state=numpy.random.RandomState(seed)``
    and numpy's global generator seeded with ``seed`` at the start of each (rliable draws
    the resamples of its stratified bootstrap from the global one; it is restored after):
    the same table, ``reps`` and ``seed`` give the same numbers, and a task's numbers do
    not depend on the other tasks.

    Raises:
        ValueError / TypeError: a row without those keys, an unknown metric, a non-finite
            score, ``reps`` < 10 or ``confidence`` outside (0, 1).
    """
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 10:
        raise ValueError(f"reps must be an int >= 10, got {reps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    _check_scores(scores)
    with warnings.catch_warnings(), _global_numpy_seed(seed):
        # rliable hands arch the RandomState that arch now deprecates
        warnings.filterwarnings("ignore", message="random_state is deprecated",
                                category=FutureWarning)
        return _aggregate(scores, reps, seed, float(confidence))


@contextlib.contextmanager
def _global_numpy_seed(seed: int):
    """numpy's global generator seeded with ``seed`` inside, restored after: rliable's
    ``StratifiedBootstrap.update_indices`` draws its resamples with ``np.random.choice``
    whatever ``random_state`` it is given (rliable 1.2), so the intervals are repeatable
    only this way."""
    state = np.random.get_state()  # noqa: NPY002 - the generator rliable draws from
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _aggregate(scores, reps: int, seed: int, confidence: float) -> Aggregate:
    from rliable import library as rly
    from rliable import metrics

    out = Aggregate(reps=reps, seed=seed, confidence=confidence)

    def iqm(x):
        return np.array([metrics.aggregate_iqm(x)])

    for (task, metric), arrays in _groups(scores).items():
        runs = {m: a[:, None] for m, a in arrays.items()}  # (runs, 1 task)
        np.random.seed(seed)  # noqa: NPY002 - each task's draws apart from the others'
        point, interval = rly.get_interval_estimates(
            runs, iqm, reps=reps, confidence_interval_size=confidence,
            random_state=np.random.RandomState(seed))
        for m, a in arrays.items():
            out.rows.append({"task": task, "metric": metric, "method": m, "n": len(a),
                             "iqm": float(point[m][0]), "iqm_low": float(interval[m][0, 0]),
                             "iqm_high": float(interval[m][1, 0]),
                             "median": float(np.median(a)), "mean": float(a.mean())})
        names = list(runs)  # each pair once: P(Y > X) = 1 - P(X > Y) (ties count half)
        pairs = {f"{x},{y}": [runs[x], runs[y]] for i, x in enumerate(names)
                 for y in names[i + 1:]}
        if pairs:
            p_point, p_interval = rly.get_interval_estimates(
                pairs, metrics.probability_of_improvement, reps=reps,
                confidence_interval_size=confidence, random_state=np.random.RandomState(seed))
            for pair in pairs:
                x, y = pair.split(",", 1)
                out.improvement.append({
                    "task": task, "metric": metric, "x": x, "y": y,
                    "p": float(np.squeeze(p_point[pair])),
                    "p_low": float(np.squeeze(p_interval[pair])[0]),
                    "p_high": float(np.squeeze(p_interval[pair])[1])})
        taus = _taus(arrays)
        prof, prof_ci = rly.create_performance_profile(
            runs, taus, reps=reps, confidence_interval_size=confidence)
        out.profiles[(task, metric)] = (taus, prof, prof_ci)
    return out


def read_scores(path) -> list[dict]:
    """The rows of a ``scores.csv`` (:data:`SCORE_COLUMNS`), scores as floats."""
    import csv

    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for i, row in enumerate(rows):
        try:
            row["score"] = float(row["score"])
        except (KeyError, ValueError):
            raise ValueError(f"{path}: row {i + 2} has no numeric score: {row}") from None
    return rows


def _ci(r: Mapping, fmt: str = "{:.3g}") -> str:
    return (f"{fmt.format(r['iqm'])} [{fmt.format(r['iqm_low'])}, "
            f"{fmt.format(r['iqm_high'])}]")


def format_leaderboard(agg: Aggregate, trials: Sequence[Mapping], *, header: Sequence[str] = (),
                       plots: Mapping | None = None) -> str:
    """``leaderboard.md``: per task a table of every method (trials finished / failed / not
    run, IQM of each metric with its interval, median tip RMSE, mean wall time per trial),
    the probability of improvement between methods and the failed trials with their
    error. ``trials``: the rows of ``trials.csv``; ``plots``: ``{(task, metric): [file
    names]}`` to link."""
    pct = round(100 * agg.confidence)
    lines = list(header)
    lines += [f"Scores on the held-out suite. **score**: {METRICS['rmse_score']}, the tip "
              "RMSE pooled over every step of every case (1 = the exact baseline, higher is "
              f"better); **collision-free**: the fraction of held-out courses without a "
              f"collision (ObstacleCourse). IQM: interquartile mean over training seeds "
              f"(rliable), [{pct} % stratified-bootstrap interval, {agg.reps} resamples, "
              f"seed {agg.seed}]; P(X > Y): rliable's probability of improvement.", ""]
    tasks = sorted({str(t["task"]) for t in trials} | {r["task"] for r in agg.rows})
    for task in tasks:
        lines += [f"## {task}", ""]
        t_rows = [t for t in trials if str(t["task"]) == task]
        methods = sorted({str(t["method"]) for t in t_rows})
        metric_names = [m for m in METRICS if any(r["task"] == task and r["metric"] == m
                                                  for r in agg.rows)]
        head = ["method", "trials ok / failed / not run"]
        head += [f"{'score' if m == 'rmse_score' else 'collision-free'} IQM [{pct} % CI]"
                 for m in metric_names]
        head += ["median tip RMSE (mm)", "median baseline RMSE (mm)", "wall / trial (s)"]
        lines += ["| " + " | ".join(head) + " |",
                  "|---|" + "|".join("---:" for _ in head[1:]) + "|"]
        for method in methods:
            mine = [t for t in t_rows if str(t["method"]) == method]
            done = [t for t in mine if t["status"] == "complete"]
            failed = sum(t["status"] == "error" for t in mine)
            cells = [method, f"{len(done)} / {failed} / {len(mine) - len(done) - failed}"]
            for metric in metric_names:
                r = [r for r in agg.rows if (r["task"], r["metric"], r["method"]) ==
                     (task, metric, method)]
                cells.append(_ci(r[0]) if r else "-")

            def med(key, rows=done):
                vals = [float(t[key]) for t in rows if t.get(key) not in (None, "")]
                return f"{np.median(vals):.4g}" if vals else "-"

            cells += [med("tip_rmse_mm"), med("baseline_tip_rmse_mm"), med("wall_time_s")]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        imp = [r for r in agg.improvement if r["task"] == task]
        if imp:
            lines += [f"Probability of improvement P(X > Y) [{pct} % CI]:", "",
                      "| metric | X | Y | P(X > Y) |", "|---|---|---|---:|"]
            lines += [f"| {r['metric']} | {r['x']} | {r['y']} | {r['p']:.2f} "
                      f"[{r['p_low']:.2f}, {r['p_high']:.2f}] |" for r in imp]
            lines.append("")
        for metric in metric_names:
            for name in (plots or {}).get((task, metric), ()):
                lines.append(f"![{task} {metric}]({name})")
        bad = [t for t in t_rows if t["status"] == "error"]
        if bad:
            lines += ["", "Failed trials (after their retries):", ""]
            lines += [f"* `{t['trial']}` ({t['attempts']} attempt(s)): {t['error']}"
                      for t in bad]
        lines.append("")
    return "\n".join(lines)


def _slug(text: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")


def write_plots(agg: Aggregate, folder) -> dict:
    """PNG plots into ``folder`` (matplotlib's Agg backend), per task and metric: the IQM
    with its interval (``iqm_<task>_<metric>.png``), the performance profile
    (``profile_...``) and the probability of improvement (``improvement_...``, with two
    methods or more), drawn with ``rliable.plot_utils``. Returns ``{(task, metric): [file
    names]}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files: dict = {}
    for (task, metric), (taus, prof, prof_ci) in agg.profiles.items():
        slug = _slug(f"{task}_{metric}")
        names = []
        rows = [r for r in agg.rows if (r["task"], r["metric"]) == (task, metric)]
        point = {r["method"]: np.array([r["iqm"]]) for r in rows}
        interval = {r["method"]: np.array([[r["iqm_low"]], [r["iqm_high"]]]) for r in rows}
        fig, _ = plot_utils.plot_interval_estimates(
            point, interval, metric_names=[f"IQM {METRICS[metric]}"],
            algorithms=list(point), xlabel="")
        fig.suptitle(task, fontsize=9)
        names.append(f"iqm_{slug}.png")
        fig.savefig(folder / names[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 4))
        plot_utils.plot_performance_profiles(prof, taus, performance_profile_cis=prof_ci,
                                             ax=ax, xlabel=f"{METRICS[metric]} (τ)")
        ax.legend(fontsize=8)
        ax.set_title(task, fontsize=9)
        names.append(f"profile_{slug}.png")
        fig.savefig(folder / names[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
        imp = [r for r in agg.improvement if (r["task"], r["metric"]) == (task, metric)]
        if imp:
            est = {f"{r['x']},{r['y']}": r["p"] for r in imp}
            ci = {f"{r['x']},{r['y']}": np.array([r["p_low"], r["p_high"]]) for r in imp}
            fig, ax = plt.subplots(figsize=(5, 0.4 * len(imp) + 1.5))
            plot_utils.plot_probability_of_improvement(est, ci, ax=ax)
            ax.set_title(f"{task}: {metric}", fontsize=9)
            names.append(f"improvement_{slug}.png")
            fig.savefig(folder / names[-1], dpi=110, bbox_inches="tight")
            plt.close(fig)
        files[(task, metric)] = names
    return files
