"""``cdslm-gym bench tipfollow``: per-step time of every tip-following method on the
paper's spiral, measured in one run, with ratios and the tip RMSE beside each."""

from __future__ import annotations

import argparse

import numpy as np

from cdslm_gym.core.paths import spiral_path
from cdslm_gym.core.robot import RobotConfig
from cdslm_gym.tipfollow import follow_path
from cdslm_gym.tools.cliutil import HelpFormatter, plain

METHODS_TIMED = ("exact", "yardstick", "yardstick-interp", "bisection", "optimization")


def measure(*, repeats: int = 7, n_steps: int = 125, opt_steps: int = 25, step: float = 0.006,
            tol: float = 1e-9) -> dict[str, dict[str, float]]:
    """Interleave the methods ``repeats`` times (the optimization peer on its first
    ``opt_steps`` steps, once per repeat) and keep each method's median of per-run means."""
    robot, path = RobotConfig(), spiral_path()
    means: dict[str, list[float]] = {m: [] for m in METHODS_TIMED}
    finder: dict[str, list[float]] = {m: [] for m in METHODS_TIMED}
    rmse: dict[str, float] = {}
    for _ in range(repeats):
        for m in METHODS_TIMED:
            if m == "optimization" and len(means[m]) >= max(1, repeats // 3):
                continue
            res = follow_path(path, robot, step=step, method=m, tol=tol,
                              n_steps=opt_steps if m == "optimization" else n_steps)
            means[m].append(float(res.step_time.mean()))
            finder[m].append(float(res.finder_time.mean()))
            rmse[m] = res.tip_rmse
    return {m: {"step_time_s": float(np.median(v)), "finder_time_s": float(np.median(finder[m])),
                "tip_rmse_m": rmse[m], "runs": len(v)} for m, v in means.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="cdslm-gym bench tipfollow", description=plain(__doc__),
                                 formatter_class=HelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repeats")
    ap.add_argument("--tol", type=float, default=1e-9,
                    help="chord tolerance of exact and bisection, m")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    r = measure(repeats=args.repeats, tol=args.tol)
    t_exact = r["exact"]["step_time_s"]
    f_exact = r["exact"]["finder_time_s"]
    print("Tip-following on the spiral (Eq. 12), L = 150 mm, s = 6 mm, 125 steps "
          f"(optimization: first 25); tolerance {args.tol:g} m")
    print("step = the whole feed step (target point, Eq. 10-11, record, replay of all 2n "
          "joints); finder = finding the point on the path alone, what Table 2 times")
    print(f"{'method':<18}{'us/step':>10}{'x exact':>9}{'us finder':>11}{'x exact':>9}"
          f"{'tip RMSE (m)':>15}{'runs':>6}")
    for m, v in r.items():
        t, f = v["step_time_s"], v["finder_time_s"]
        print(f"{m:<18}{t * 1e6:>10.1f}{t / t_exact:>9.1f}{f * 1e6:>11.1f}{f / f_exact:>9.1f}"
              f"{v['tip_rmse_m']:>15.3e}{v['runs']:>6}")
    print()
    goals = [
        ("exact <= 50 us/step", t_exact <= 50e-6, f"{t_exact * 1e6:.1f} us"),
        (">= 100x faster than optimization",
         r["optimization"]["step_time_s"] / t_exact >= 100,
         f"{r['optimization']['step_time_s'] / t_exact:.0f}x (paper: 33x over yardstick)"),
        (">= 10x faster than bisection", r["bisection"]["step_time_s"] / t_exact >= 10,
         f"{r['bisection']['step_time_s'] / t_exact:.1f}x per step, "
         f"{r['bisection']['finder_time_s'] / f_exact:.1f}x finding the point "
         "(paper: 7.7x over yardstick)"),
        ("tip RMSE <= 1e-9 m", r["exact"]["tip_rmse_m"] <= 1e-9,
         f"{r['exact']['tip_rmse_m']:.2e} m (paper: 2.971e-04 m)"),
    ]
    for name, ok, val in goals:
        print(f"goal {name:<36} {'met' if ok else 'NOT met':<8} {val}")
    return 0
