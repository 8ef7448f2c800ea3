"""The files of an evaluation (:mod:`agents.evaluate`): ``report.md`` (Markdown table, the
env, the methods), ``metrics.csv``, ``episodes.csv``, ``steps.csv``, ``trajectory_3d.png``
and ``tip_error_vs_feed.png``. Millimetres and milliseconds in the files, SI inside."""

from __future__ import annotations

import csv
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.common import EnvSetup

__all__ = ["TABLE_COLUMNS", "SUITE_COLUMNS", "format_table", "table_columns", "write_report",
           "write_csv"]

#: Row keys of the table, their headers and formats.
TABLE_COLUMNS = (
    ("method", "method", "{}"),
    ("tip_rmse_mm", "tip RMSE (mm)", "{:.4g}"),
    ("tip_mean_mm", "tip mean (mm)", "{:.4g}"),
    ("tip_max_mm", "tip max (mm)", "{:.4g}"),
    ("body_deviation_max_mm", "body dev. max (mm)", "{:.4g}"),
    ("success_rate", "success", "{:.0%}"),
    ("collisions", "collisions", "{:d}"),
    ("collision_free", "collision-free", "{:.0%}"),
    ("progress", "path completed", "{:.1%}"),
    ("episode_length", "ep. length", "{:.1f}"),
    ("return", "return", "{:.1f}"),
    ("policy_ms", "policy (ms/step)", "{:.3f}"),
)


def write_report(out, rows: Sequence[dict], logs_by_method: dict, setup, methods, seeds, *,
                 plots: bool = True, wall: float = 0.0) -> list[Path]:
    """Write every file of an evaluation into the folder ``out``: ``rows`` the table (of
    ``agents.evaluate.summarize``), ``logs_by_method`` ``{name: [EpisodeLog, ...]}``,
    ``wall`` the evaluation's time (s); return the files."""
    from agents.evaluate import summarize

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = [write_csv(out / "metrics.csv", rows),
             write_csv(out / "episodes.csv", _episode_rows(logs_by_method, summarize)),
             write_csv(out / "steps.csv", step_rows(logs_by_method))]
    if plots:
        files += _plots(out, logs_by_method)
    report = out / "report.md"
    report.write_text(_report_md(rows, setup, methods, seeds, [report, *files], wall))
    return [report, *files]

#: The columns of a suite's tables (:mod:`agents.suite`): per case and aggregated.
SUITE_COLUMNS = (
    ("case", "case", "{}"),
    ("method", "method", "{}"),
    ("tip_rmse_mm", "tip RMSE (mm)", "{:.4g}"),
    ("tip_max_mm", "tip max (mm)", "{:.4g}"),
    ("progress", "path completed", "{:.1%}"),
    ("collision_free", "collision-free", "{:.0%}"),
    ("success_rate", "success", "{:.0%}"),
    ("episode_length", "steps", "{:.1f}"),
)


def table_columns(rows: Sequence[dict], columns=TABLE_COLUMNS) -> tuple:
    """``columns`` with a ratio column after the tip RMSE for every ``vs_<reference>`` key
    of the rows (:func:`agents.evaluate.add_ratios`: RMSE / the reference's RMSE), and
    without ``case`` where the rows have none."""
    ratios = [k for k in (rows[0] if rows else {}) if k.startswith("vs_")]
    out = []
    for col in columns:
        if col[0] == "case" and rows and "case" not in rows[0]:
            continue
        out.append(col)
        if col[0] == "tip_rmse_mm":
            out += [(k, f"RMSE / {k[3:]}", "{:.3g}") for k in ratios]
    return tuple(out)


def format_table(rows: Sequence[dict], columns=TABLE_COLUMNS) -> str:
    """The rows as a Markdown table (``columns``, default :data:`TABLE_COLUMNS`, with the
    ratio columns of :func:`table_columns`)."""
    cols = table_columns(rows, columns)
    text = {"method", "case"}
    head = "| " + " | ".join(h for _, h, _ in cols) + " |"
    sep = "|" + "|".join("---" if k in text else "---:" for k, _, _ in cols) + "|"
    body = ["| " + " | ".join(f.format(r[k]) for k, _, f in cols) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def write_csv(path: Path, rows: Sequence[dict]) -> Path:
    """``rows`` (dicts with the same keys) as a CSV file at ``path``."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def _episode_rows(logs_by_method: dict, summarize) -> list[dict]:
    return [{**summarize([lg]), "episode": lg.episode, "seed": lg.seed,
             "truncated": lg.truncated} for logs in logs_by_method.values() for lg in logs]


def step_rows(logs_by_method: dict) -> list[dict]:
    rows = []
    for logs in logs_by_method.values():
        for lg in logs:
            for t in range(lg.length + 1):
                tip = lg.key_points[t, -1] * 1e3
                rows.append({
                    "method": lg.method, "episode": lg.episode, "seed": lg.seed, "step": t,
                    "feed_mm": 1e3 * lg.feed[t], "progress": lg.progress[t],
                    "tip_error_mm": 1e3 * lg.tip_error[t],
                    "reference_tip_error_mm": 1e3 * lg.reference_tip_error[t],
                    "body_deviation_mm": 1e3 * lg.body_deviation[t],
                    "clearance_mm": 1e3 * lg.clearance[t], "collision": bool(lg.collision[t]),
                    "reward": lg.reward[t - 1] if t else "",
                    "policy_ms": 1e3 * lg.policy_time[t - 1] if t else "",
                    "tip_x_mm": tip[0], "tip_y_mm": tip[1], "tip_z_mm": tip[2]})
    return rows


def _plots(out: Path, logs_by_method: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cdslm_gym.tools.plotting import plot_robot_3d

    firsts = [logs[0] for logs in logs_by_method.values()]
    n = len(firsts)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(5.0 * cols, 4.6 * rows))
    for i, lg in enumerate(firsts):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        tip = lg.key_points[:, -1] * 1e3
        ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], "r-", lw=1.5, label="tip trajectory")
        plot_robot_3d(ax, lg.path, lg.key_points, every=max(1, lg.length // 5))
        ax.set_aspect("equal")
        ax.set_title(f"{lg.method}\nseed {lg.seed}", fontsize=9)
    fig.tight_layout()
    p3 = out / "trajectory_3d.png"
    fig.savefig(p3, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    floor = 1e-9  # mm: a log axis cannot show an exact zero
    for i, lg in enumerate(firsts):
        ax.plot(1e3 * lg.feed[1:], np.maximum(1e3 * lg.tip_error[1:], floor), color=f"C{i}",
                label=lg.method)
    ax.set_yscale("log")
    ax.set_xlabel("feed (mm)")
    ax.set_ylabel(f"tip tracking error (mm, floor {floor:g})")
    ax.set_title(f"first episode (seed {firsts[0].seed})", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    pe = out / "tip_error_vs_feed.png"
    fig.savefig(pe, dpi=110)
    plt.close(fig)
    return [p3, pe]


def _report_md(rows, setup: EnvSetup, methods, seeds, files, wall) -> str:
    import yaml

    lines = [f"# {setup.env_id}: policies against the tip-following baseline", "",
             f"{len(seeds)} episode(s) per method, reset seeds {list(seeds)}; every method "
             "on the same scenes, deterministic. Tip error: distance of the tip to the "
             "continuous path over steps 1..T (RMSE and mean pooled over all steps of all "
             "episodes); body dev.: largest distance of a key point from the exact "
             "reference body at the same feed; success: the feed reached the end without "
             "collision, the tip then within the env's success_tolerance (default 10 mm) of "
             "the path; path completed: final progress along the path; policy: its "
             "compute time per step (predict and observation normalisation, env step "
             "excluded; wall-clock on a shared machine, compare within this table only).",
             "", format_table(rows), "", "## Env", "", "```yaml",
             yaml.safe_dump(setup.document(), sort_keys=False).rstrip(), "```", "",
             "## Methods", ""]
    for m in methods:
        if m.info.get("kind") == "agent":
            lines.append(f"* **{m.name}**: `{m.info['model']}`, trained on "
                         f"`{m.info['trained_env']['env_id']}` with env_kwargs "
                         f"`{m.info['trained_env'].get('env_kwargs')}`")
        else:
            lines.append(method_line(m))
    lines += ["", "Ratios: a method's tip RMSE over the reference's (the first baseline, "
              "each scripted peer) on the same episodes."] if any(
        k.startswith("vs_") for k in rows[0]) else []
    lines += ["", "## Files", ""] + [f"* `{f.name}`" for f in files]
    lines += ["", f"Command: `{shlex.join(sys.orig_argv)}`", "",
              f"Evaluation time (these rollouts and files, not the whole command): "
              f"{wall:.1f} s", ""]
    return "\n".join(lines)


def method_line(m) -> str:
    """The report's line on a scripted method (baseline or peer)."""
    if m.info.get("kind") == "peer":
        env = ", ".join(f"{k}={v!r}" for k, v in m.env_kwargs.items()).replace("'", '"')
        return (f"* **{m.name}**: `cdslm_gym.envs.peers.PEERS[\"{m.info['peer']}\"]`, "
                f"closed loop on the measured joint angles, env with `{env}` (same scenes)")
    return f"* **{m.name}**: `YardstickPolicy(env, method=\"{m.info.get('solver')}\")`"
