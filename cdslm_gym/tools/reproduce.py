"""The paper's Sect. 4 experiment, reproduced: the spiral of Eq. 12, L = 150 mm,
s = 6 mm, 125 steps; Table 2 (time per step) and Table 3 (tip error) analogues, Table 3's
interpolation under two readings of Sect. 3.2 (ours and Fig. 8 literal,
:mod:`cdslm_gym.tools.paper_readings`), Figs. 12, 14, 15 and 16 as PNG, and the metrics as
JSON and CSV."""

from __future__ import annotations

import csv
import json
import math
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from cdslm_gym.core.paths import spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import TipFollowResult, follow_path
from cdslm_gym.tools.paper_readings import error_stats, follow_fig8_literal

__all__ = ["METHOD_ORDER", "PAPER_TABLE2_MS", "PAPER_TABLE3_MM", "PAPER_TABLE3_READING",
           "READING_CASES", "READING_SWEEP_CASES", "ReadingRow", "ReproduceReport",
           "run_reproduce", "table3_readings", "readings_verdict", "format_readings",
           "format_tables"]

#: Table 2 of the paper: response time per step (ms), i5-6500, MATLAB.
PAPER_TABLE2_MS = {"optimization": 53.6, "bisection": 12.3, "yardstick": 1.6}
#: Table 3 of the paper: tip RMSE (mm).
PAPER_TABLE3_MM = {"yardstick": 0.6276, "yardstick-interp": 0.2971}

#: What the paper says of its interpolation (Table 3, Sect. 4.2 and Fig. 16): the two RMSE
#: (mm), "reduced by about 52 %", "the maximum error with interpolation is less than 0.8 mm",
#: and "the tracking error increases with time".
PAPER_TABLE3_READING = {"plain_rmse_mm": 0.6276, "interp_rmse_mm": 0.2971,
                        "reduction_pct": 52.0, "interp_max_below_mm": 0.8, "grows": True}

#: The rows of the two-readings block: (reading, spacing m, discretisation). ``"ours"`` is
#: the package's yardstick / yardstick-interp (faithful, and exact on Eq. 9's chord);
#: ``"fig8-literal"`` is :func:`~cdslm_gym.tools.paper_readings.follow_fig8_literal`.
READING_CASES = (("ours", 6e-3, "arc"), ("fig8-literal", 1e-3, "arc"),
                 ("fig8-literal", 2e-3, "t"))
_READING_TITLE = {"ours": "ours", "fig8-literal": "Fig. 8 literal"}
#: The spacing sweep behind the verdict's "no spacing gives 52 %": each reading (and each
#: discretisation of Fig. 8 literal) at 1, 2, .., 8 mm.
READING_SWEEP_CASES = tuple((r, k * 1e-3, d) for r, d in (("ours", "arc"), ("fig8-literal", "arc"),
                                                          ("fig8-literal", "t"))
                            for k in range(1, 9))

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
    #: :func:`table3_readings`' rows (empty when not computed).
    readings: tuple = ()
    #: the same at :data:`READING_SWEEP_CASES` (empty when not computed).
    reading_sweep: tuple = ()


@dataclass(frozen=True)
class ReadingRow:
    """One row pair of the two-readings block: one reading at one spacing, without
    (``plain``) and with (``interp``) Eq. 8-9. ``plain`` and ``interp`` are
    :func:`~cdslm_gym.tools.paper_readings.error_stats` dicts (m) with ``peak_step`` (the
    1-based step of the largest error) added; ``tip_error_*`` are ``(n_steps+1,)`` m;
    ``w`` is Eq. 7's steps per link, the window of the growth ratio."""

    reading: str
    spacing: float
    discretisation: str
    n_steps: int
    w: int
    plain: dict
    interp: dict
    tip_error_plain: np.ndarray
    tip_error_interp: np.ndarray

    @property
    def reduction_pct(self) -> float:
        """How much Eq. 8-9 reduce the RMSE, %: ``100 (1 - interp / plain)``."""
        return 100.0 * (1.0 - self.interp["rmse"] / self.plain["rmse"])

    @property
    def key(self) -> str:
        """A column-name stem, e.g. ``fig8_literal_arc1mm``."""
        return f"{self.reading.replace('-', '_')}_{self.discretisation}{self.spacing * 1e3:g}mm"

    @property
    def title(self) -> str:
        return _READING_TITLE[self.reading]

    def summary(self) -> dict:
        return {"reading": self.reading, "spacing_m": self.spacing,
                "discretisation": self.discretisation,
                "plain": {f"{k}_m" if k in ("rmse", "max") else k: v
                          for k, v in self.plain.items()},
                "interp": {f"{k}_m" if k in ("rmse", "max") else k: v
                           for k, v in self.interp.items()},
                "reduction_pct": self.reduction_pct}


def _stats(tip_error, w: int) -> dict:
    out = error_stats(tip_error, w)
    out["peak_step"] = int(np.argmax(np.asarray(tip_error)[1:])) + 1
    return out


def table3_readings(path=None, robot: RobotConfig | None = None, *, step: float = 0.006,
                    n_steps: int = 125, cases=READING_CASES) -> tuple[ReadingRow, ...]:
    """Table 3 under two readings of Sect. 3.2 (issue #13 item 5), one :class:`ReadingRow`
    per ``(reading, spacing, discretisation)`` of ``cases``: ``"ours"`` runs
    :func:`follow_path` (``"yardstick"`` / ``"yardstick-interp"``, arc spacing only),
    ``"fig8-literal"`` runs :func:`follow_fig8_literal`. Default path: the spiral."""
    path = spiral_path() if path is None else path
    robot = RobotConfig() if robot is None else robot
    w = max(1, int(round(robot.link_length / step)))
    rows = []
    for reading, sp, disc in cases:
        if reading == "ours":
            if disc != "arc":
                raise ValueError(f"the package's yardstick spaces its points by arc length; "
                                 f"got discretisation {disc!r} for reading 'ours'")
            errs = [follow_path(path, robot, step=step, n_steps=n_steps, method=m,
                                spacing=sp).tip_error
                    for m in ("yardstick", "yardstick-interp")]
        elif reading == "fig8-literal":
            errs = [follow_fig8_literal(path, robot, step=step, n_steps=n_steps, spacing=sp,
                                        discretisation=disc, interpolate=ip).tip_error
                    for ip in (False, True)]
        else:
            raise ValueError(f"reading must be one of {tuple(_READING_TITLE)}, got {reading!r}")
        rows.append(ReadingRow(reading, float(sp), disc, n_steps, w, _stats(errs[0], w),
                               _stats(errs[1], w),
                               np.asarray(errs[0]), np.asarray(errs[1])))
    return tuple(rows)


def _claims(row: ReadingRow, rows) -> list[str]:
    """The paper's claims of Sect. 4.2 a row meets beside its RMSE: the error grows with
    time (Fig. 16), the interpolated maximum is below 0.8 mm, and (among ``rows``' readings)
    the reduction nearest the paper's 52 %."""
    paper = PAPER_TABLE3_READING
    out = []
    if row.interp["growth"] > 1.0:
        out.append("its error grows with time, as in Fig. 16")
    if row.interp["max"] * 1e3 < paper["interp_max_below_mm"]:
        out.append(f"its interpolated maximum stays below {paper['interp_max_below_mm']:g} mm")
    gap = abs(row.reduction_pct - paper["reduction_pct"])
    if all(gap <= abs(r.reduction_pct - paper["reduction_pct"]) for r in rows
           if r.reading != row.reading):
        out.append(f"its reduction is the nearest to {paper['reduction_pct']:g} %")
    return out


def _evidence(row: ReadingRow) -> str:
    g = row.interp["growth"]
    grows = "grows" if g > 1.0 else "does not grow"
    mx = row.interp["max"] * 1e3
    rel = "<" if mx < PAPER_TABLE3_READING["interp_max_below_mm"] else ">="
    return (f"at {row.spacing * 1e3:g} mm ({row.discretisation}) Eq. 8-9 take the RMSE from "
            f"{row.plain['rmse'] * 1e3:.4f} to {row.interp['rmse'] * 1e3:.4f} mm "
            f"({row.reduction_pct:.1f} % less), the error {grows} with time (x{g:.2f}) and "
            f"peaks at step {row.interp['peak_step']} of {row.n_steps}, max "
            f"{mx:.3f} mm ({rel} 0.8)")


def _sweep_ranges(sweep) -> dict:
    """``{(title, discretisation): (min %, max %, min mm, max mm)}`` of a sweep's reductions."""
    groups: dict = {}
    for r in sweep:
        groups.setdefault((r.title, r.discretisation), []).append(r)
    return {k: (min(r.reduction_pct for r in v), max(r.reduction_pct for r in v),
                min(r.spacing for r in v) * 1e3, max(r.spacing for r in v) * 1e3)
            for k, v in groups.items()}


def readings_verdict(rows, sweep=()) -> str:
    """One paragraph: which reading the paper most likely ran, from the rows' numbers.

    Each row counts the claims of :func:`_claims` it meets; the reading of the row that meets
    most (ties: the reduction nearest 52 %) is called the more likely. A reduction within 5
    points of 52 %, in ``rows`` or in the spacing ``sweep`` (rows of
    :data:`READING_SWEEP_CASES`), counts as reproducing it."""
    rows, sweep = list(rows), list(sweep)
    target = PAPER_TABLE3_READING["reduction_pct"]
    best = max(rows, key=lambda r: (len(_claims(r, rows)), -abs(r.reduction_pct - target)))
    claims = _claims(best, rows)
    why = ("; ".join(claims) if claims else "it meets none of the paper's claims beside the "
           "RMSE, but comes nearest")
    parts = [f"Verdict: the paper most likely ran the {best.title} reading ({why}): "
             + "; ".join(_evidence(r) for r in rows if r.reading == best.reading)
             + " (paper: 0.6276 to 0.2971 mm, 52 % less, grows, max < 0.8)."]
    for name in dict.fromkeys(r.reading for r in rows):
        if name != best.reading:
            others = [r for r in rows if r.reading == name]
            parts.append(f"{others[0].title.capitalize()}: "
                         + "; ".join(_evidence(r) for r in others) + ".")
    hits = [r for r in rows + sweep if abs(r.reduction_pct - target) <= 5.0]
    reds = ", ".join(f"{r.title} {r.spacing * 1e3:g} mm {r.discretisation} "
                     f"{r.reduction_pct:.1f} %" for r in rows)
    ranges = "; ".join(f"{t} ({d}) {lo:.1f} to {hi:.1f} %" for (t, d), (lo, hi, _, _)
                       in _sweep_ranges(sweep).items())
    if sweep:
        lo_mm = min(r.spacing for r in sweep) * 1e3
        hi_mm = max(r.spacing for r in sweep) * 1e3
        ranges = f"; at spacings {lo_mm:g} to {hi_mm:g} mm: {ranges}"
    if hits:
        parts.append("The 52 % is reproduced by " + ", ".join(
            dict.fromkeys(f"{r.title} at {r.spacing * 1e3:g} mm ({r.discretisation})"
                          for r in hits)) + f" ({reds}{ranges}).")
    else:
        parts.append(f"Neither reading reproduces the 52 % ({reds}{ranges}); the paper does "
                     "not state its discrete spacing.")
    return " ".join(parts)


def format_readings(rows, sweep=()) -> str:
    """The two-readings block printed after Table 3, with the paper's figures and the
    verdict of :func:`readings_verdict` (``sweep``: rows of :data:`READING_SWEEP_CASES`)."""
    paper = PAPER_TABLE3_READING
    w = rows[0].w
    lines = ["Table 3, two readings of the interpolation (tip RMSE against the continuous "
             "spiral, mm)",
             f"{'reading':<16}{'points':<10}{'Eq. 8-9':<9}{'RMSE (mm)':>10}{'max (mm)':>10}"
             f"{'growth':>8}{'peak step':>11}{'reduction':>11}"]
    for r in rows:
        pts = f"{r.spacing * 1e3:g} mm {r.discretisation}"
        for name, st in (("plain", r.plain), ("interp", r.interp)):
            red = f"{r.reduction_pct:.1f} %" if name == "interp" else ""
            g = "-" if math.isnan(st["growth"]) else f"{st['growth']:.2f}"
            lines.append(f"{r.title:<16}{pts:<10}{name:<9}{st['rmse'] * 1e3:>10.4f}"
                         f"{st['max'] * 1e3:>10.3f}{g:>8}{st['peak_step']:>11d}"
                         f"{red:>11}".rstrip())
    lines += [f"{'paper':<16}{'unstated':<10}{'plain':<9}{paper['plain_rmse_mm']:>10.4f}"
              f"{'-':>10}{'grows':>8}{'end':>11}",
              f"{'paper':<16}{'unstated':<10}{'interp':<9}{paper['interp_rmse_mm']:>10.4f}"
              f"{'< ' + format(paper['interp_max_below_mm'], 'g'):>10}{'grows':>8}{'end':>11}"
              f"{format(paper['reduction_pct'], 'g') + ' %':>11}",
              textwrap.fill(
                  f"growth: RMSE of the last {w} steps / RMSE of steps {w + 1}-{2 * w} (> 1: the "
                  "error grows with time, as Fig. 16). Ours: the package's yardstick (each key "
                  "point searched about the arm's actual one). Fig. 8 literal: "
                  "cdslm_gym.tools.paper_readings.follow_fig8_literal (about the previous "
                  "discrete point, K_7 = P_m).", 100),
              textwrap.fill(readings_verdict(rows, sweep), 100)]
    return "\n".join(lines)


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
    readings = table3_readings(path, robot, step=step, n_steps=n_steps)
    reading_sweep = table3_readings(path, robot, step=step, n_steps=n_steps,
                                    cases=READING_SWEEP_CASES)
    files: list[str] = []
    if out_dir is not None:
        out = FsPath(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files += _write_metrics(out, results, sweep_out, spacing, readings, reading_sweep)
        if plots:
            from cdslm_gym.tools.plotting import reproduce_figures

            files += reproduce_figures(out, results, path)
    return ReproduceReport(results, spacing, sweep_out, files, readings, reading_sweep)


def _write_metrics(out: FsPath, results, sweep, spacing, readings=(),
                   reading_sweep=()) -> list[str]:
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
    if readings:
        doc["table3_readings"] = {
            "rows": [r.summary() for r in readings],
            "paper": PAPER_TABLE3_READING,
            "spacing_sweep": [r.summary() for r in reading_sweep],
            "verdict": readings_verdict(readings, reading_sweep)}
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
                   + [f"terminal_cable_{c}_delta_m" for c in range(4)]
                   + [f"{r.key}_{v}_tip_error_m" for r in readings for v in ("plain", "interp")])
        dl = ref.cable_lengths[:, -1, :] - ref.robot.disc_spacing
        for i, f in enumerate(ref.feeds):
            row = [i, f, *ref.key_points[i, -1]]
            row += [results[m].tip_error[i] for m in methods]
            row += [results[m].step_time[i - 1] if i > 0 else "" for m in methods]
            row += list(dl[i])
            row += [e[i] for r in readings for e in (r.tip_error_plain, r.tip_error_interp)]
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
    if report.readings:
        lines += ["", format_readings(report.readings, report.reading_sweep)]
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

