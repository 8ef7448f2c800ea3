"""The ``cdslm-gym`` command: ``reproduce`` (the paper's Sect. 4 experiment),
``bench {tipfollow,sim,env}`` (our time beside the peer's, measured in one run) and
``courses`` (a picture of ObstacleCourse courses with the baseline in them)."""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHES = {
    "tipfollow": "cdslm_gym.tools.benchmarks.tipfollow",
    "sim": "cdslm_gym.tools.benchmarks.sim",
    "env": "cdslm_gym.tools.benchmarks.env",
}


def _reproduce(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(
        prog="cdslm-gym reproduce",
        description="Reproduce Xue & Fan (2022) Sect. 4: the spiral of Eq. 12, L = 150 mm, "
                    "s = 6 mm, 125 steps, every tip-following method; print the Table 2 and "
                    "Table 3 analogues and write figures and metrics.")
    ap.add_argument("--out", default="results/reproduce", help="output folder")
    ap.add_argument("--spacing-mm", type=float, default=1.0,
                    help="yardstick discrete spacing in mm (default 1)")
    ap.add_argument("--no-plots", action="store_true", help="write metrics only")
    args = ap.parse_args(argv)
    if not 0.001 <= args.spacing_mm <= 75.0:
        ap.error(f"--spacing-mm must lie in [0.001, 75], got {args.spacing_mm}")
    from cdslm_gym.tools.reproduce import format_tables, run_reproduce

    report = run_reproduce(args.out, spacing=args.spacing_mm * 1e-3, plots=not args.no_plots)
    print(format_tables(report))
    print()
    print("wrote:", *report.files, sep="\n  ")
    return 0


def _courses(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(
        prog="cdslm-gym courses",
        description="Render cdslm_gym/ObstacleCourse-v0 courses (the course of each reset "
                    "seed, as agents.evaluate --seed gives them) with the exact baseline fed "
                    "part of the way in, into one PNG; print each course's kind and the "
                    "baseline's smallest clearance so far.")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001, 1002],
                    help="reset seeds, 1 to 9 (default 1000 1001 1002)")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"), default="mujoco")
    ap.add_argument("--at", type=float, default=0.6,
                    help="fraction of the course's max feed to feed in, (0, 1] (default 0.6)")
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--out", default="results/courses.png", help="PNG file")
    args = ap.parse_args(argv)
    from cdslm_gym.tools.gallery import course_gallery

    try:  # the arguments are checked (by the gallery and the env) before any course is made
        frames = course_gallery(args.seeds, args.out, backend=args.backend, at=args.at,
                                width=args.width, height=args.height)
    except ValueError as exc:
        ap.error(str(exc))
    print(f"{'seed':>6}  {'kind':8}  {'obstacles':>9}  {'feed (mm)':>9}  "
          f"{'of (mm)':>7}  {'min clearance (mm)':>18}")
    for fr in frames:
        print(f"{fr.seed:>6}  {fr.kind:8}  {fr.n_obstacles:>9}  {fr.feed * 1e3:>9.1f}  "
              f"{fr.max_feed * 1e3:>7.1f}  {fr.min_clearance * 1e3:>18.2f}")
    print("wrote:", args.out)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = ("usage: cdslm-gym reproduce [--out DIR]\n"
             f"       cdslm-gym bench {{{','.join(BENCHES)}}} [options]\n"
             "       cdslm-gym courses [--seeds S ...] [--out FILE.png] [options]")
    if not argv or argv[0] in ("-h", "--help"):
        print(usage)
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd == "reproduce":
        return _reproduce(rest)
    if cmd == "courses":
        return _courses(rest)
    if cmd == "bench":
        if not rest or rest[0] not in BENCHES:
            print(f"cdslm-gym bench: choose one of {', '.join(BENCHES)}", file=sys.stderr)
            return 2
        try:
            mod = importlib.import_module(BENCHES[rest[0]])
        except ModuleNotFoundError as exc:
            print(f"cdslm-gym bench {rest[0]}: not available ({exc})", file=sys.stderr)
            return 2
        return int(mod.main(rest[1:]) or 0)
    print(f"cdslm-gym: unknown command {cmd!r}\n{usage}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
