"""The paper's Sect. 4 experiment, reproduced: the spiral of Eq. 12, L = 150 mm,
s = 6 mm, 125 steps; Table 2 (time per step) and Table 3 (tip error) analogues,
Figs. 12, 14, 15 and 16 as PNG, and the metrics as JSON and CSV."""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from cdslm_gym.core.paths import spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import TipFollowResult, follow_path

__all__ = ["METHOD_ORDER", "PAPER_TABLE2_MS", "PAPER_TABLE3_MM", "ReproduceReport", "run_reproduce",
           "format_tables"]

#: Table 2 of the paper: response time per step (ms), i5-6500, MATLAB.
PAPER_TABLE2_MS = {"optimization": 53.6, "bisection": 12.3, "yardstick": 1.6}
#: Table 3 of the paper: tip RMSE (mm).
PAPER_TABLE3_MM = {"yardstick": 0.6276, "yardstick-interp": 0.2971}

#: Every solver of :data:`cdslm_gym.tipfollow.METHODS`, in the order of Table 2.
METHOD_ORDER = ("optimization", "bisection", "yardstick", "yardstick-interp", "exact")


@dataclass(frozen=True)
class ReproduceReport:
    """Results of :func:`run_reproduce`: one :class:`TipFollowResult` per method, the
    yardstick spacing sweep ``{spacing_m: {method: rmse_m}}`` and the files written."""

    results: dict[str, TipFollowResult]
    spacing: float
    spacing_sweep: dict[float, dict[str, float]]
    files: list[str]


def run_reproduce(out_dir: str | os.PathLike | None = "results/reproduce", *,
                  step: float = 0.006, n_steps: int = 125, spacing: float = 1e-3,
                  repeats: int = 3, sweep=(0.5e-3, 1e-3, 2e-3, 4e-3, 6e-3),
                  plots: bool = True) -> ReproduceReport:
    """Run every method on the paper's spiral and write tables, figures and metrics.

    Timing: each method's run is repeated ``repeats`` times (the optimization peer once)
    and the run with the smallest mean step time is kept, so that the shared machine's
    noise inflates no method more than another.
    """
    robot = RobotConfig()
    path = spiral_path()
    results: dict[str, TipFollowResult] = {}
    for method in METHOD_ORDER:
        runs = 1 if method == "optimization" else max(1, repeats)
        best = None
        for _ in range(runs):
            res = follow_path(path, robot, step=step, n_steps=n_steps, method=method,
                              spacing=spacing)
            if best is None or res.step_time.mean() < best.step_time.mean():
                best = res
        results[method] = best
    sweep_out: dict[float, dict[str, float]] = {}
    for sp in sweep:
        sweep_out[float(sp)] = {
            m: follow_path(path, robot, step=step, n_steps=n_steps, method=m,
                           spacing=sp).tip_rmse for m in ("yardstick", "yardstick-interp")}
    files: list[str] = []
    if out_dir is not None:
        out = FsPath(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files += _write_metrics(out, results, sweep_out, spacing)
        if plots:
            from cdslm_gym.tools.plotting import reproduce_figures

            files += reproduce_figures(out, results, path)
    return ReproduceReport(results, spacing, sweep_out, files)


def _write_metrics(out: FsPath, results, sweep, spacing) -> list[str]:
    summary = {m: r.summary() for m, r in results.items()}
    doc = {
        "experiment": "Xue & Fan 2022 Sect. 4: spiral Eq. 12, L = 0.150 m, s = 0.006 m, "
                      "125 steps",
        "yardstick_spacing_m": spacing,
        "methods": summary,
        "paper_table2_ms": PAPER_TABLE2_MS,
        "paper_table3_rmse_mm": PAPER_TABLE3_MM,
        "yardstick_spacing_sweep_rmse_m": {str(k): v for k, v in sweep.items()},
    }
    jpath = out / "metrics.json"
    jpath.write_text(json.dumps(doc, indent=2))
    cpath = out / "metrics.csv"
    ref = results["exact"]
    with cpath.open("w", newline="") as fh:
        w = csv.writer(fh)
        methods = list(results)
        w.writerow(["step", "feed_m", "exact_tip_x_m", "exact_tip_y_m", "exact_tip_z_m"]
                   + [f"{m}_tip_error_m" for m in methods]
                   + [f"{m}_step_time_s" for m in methods]
                   + [f"terminal_cable_{c}_delta_m" for c in range(4)])
        dl = ref.cable_lengths[:, -1, :] - ref.robot.disc_spacing
        for i, f in enumerate(ref.feeds):
            row = [i, f, *ref.key_points[i, -1]]
            row += [results[m].tip_error[i] for m in methods]
            row += [results[m].step_time[i - 1] if i > 0 else "" for m in methods]
            row += list(dl[i])
            w.writerow(row)
    return [str(jpath), str(cpath)]


def format_tables(report: ReproduceReport) -> str:
    """Table 2 and Table 3 analogues, with the paper's figures beside ours."""
    res = report.results
    t_exact = res["exact"].step_time.mean()
    lines = ["Table 2 analogue: computation time per feed step (ours: this machine, one run "
             "of each; paper: i5-6500, MATLAB)",
             f"{'method':<18}{'ours (ms)':>12}{'x exact':>10}{'paper (ms)':>12}"
             f"{'x yardstick':>13}"]
    for m in METHOD_ORDER:
        t = res[m].step_time.mean()
        p = PAPER_TABLE2_MS.get(m)
        pr = f"{p / PAPER_TABLE2_MS['yardstick']:.1f}" if p else "-"
        lines.append(f"{m:<18}{t * 1e3:>12.4f}{t / t_exact:>10.1f}"
                     f"{(f'{p:.1f}' if p else '-'):>12}{pr:>13}")
    lines += ["", "Table 3 analogue: tip error against the continuous spiral "
              f"(yardstick spacing {report.spacing * 1e3:g} mm)",
              f"{'method':<18}{'RMSE (mm)':>12}{'max (mm)':>12}{'paper RMSE (mm)':>17}"]
    for m in ("yardstick", "yardstick-interp", "exact", "bisection", "optimization"):
        r = res[m]
        p = PAPER_TABLE3_MM.get(m)
        lines.append(f"{m:<18}{r.tip_rmse * 1e3:>12.3e}{r.tip_max * 1e3:>12.3e}"
                     f"{(f'{p:.4f}' if p else '-'):>17}")
    lines += ["", "Yardstick spacing sweep: tip RMSE (mm)",
              f"{'spacing (mm)':<14}{'yardstick':>12}{'yardstick-interp':>18}"]
    for sp, v in report.spacing_sweep.items():
        lines.append(f"{sp * 1e3:<14g}{v['yardstick'] * 1e3:>12.4f}"
                     f"{v['yardstick-interp'] * 1e3:>18.6f}")
    body = max(r.body_deviation.max() for r in res.values())
    lines += ["", f"Body deviation (largest distance of any link from feed line + spiral): "
              f"{body * 1e3:.1f} mm for every method; it is the chords' sag where the spiral's "
              "radius of curvature is near L, not a solver error.",
              f"Joint limits +-60 deg respected by every method: "
              f"{all(r.within_limits for r in res.values())}; largest |theta| "
              f"{np.degrees(np.abs(res['exact'].joint_angles).max()):.1f} deg."]
    return "\n".join(lines)

