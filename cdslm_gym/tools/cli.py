"""The ``cdslm-gym`` command: ``reproduce`` (the paper's Sect. 4 experiment),
``bench {tipfollow,sim,env}`` (our time beside the peer's, measured in one run) and
``courses`` (a picture of ObstacleCourse courses with the baseline in them; ``courses build``
prebuilds a set of courses in the on-disk cache) and ``physics``
(where the baseline's tip error in the physics comes from). Output paths
are checked before any work; bad input exits with code 2 and a one-line message."""

from __future__ import annotations

import argparse
import importlib
import sys

from cdslm_gym.tools.cliutil import HelpFormatter, check_writable

BENCHES = {
    "tipfollow": "cdslm_gym.tools.benchmarks.tipfollow",
    "sim": "cdslm_gym.tools.benchmarks.sim",
    "env": "cdslm_gym.tools.benchmarks.env",
}


#: One line per subcommand, for ``cdslm-gym --help``.
COMMANDS = {
    "reproduce": "the paper's Sect. 4 experiment (spiral, every tip-following method):\n"
                 "             Table 2 / Table 3 analogues, Figs. 12-16, metrics",
    "bench": "timings beside a peer, measured in the same run: tipfollow (solvers),\n"
             "             sim (MuJoCo step vs Ant-v5), env (env step vs Gymnasium envs)",
    "courses": "a PNG of ObstacleCourse courses with the exact baseline fed into each;\n"
               "             courses build: prebuild a set of courses in the disk cache",
    "physics": "the exact baseline's tip error in the physics by drive and control\n"
               "             period, and the v1 default's split into its parts",
}
BENCH_HELP = {
    "tipfollow": "per-step time of every tip-following method on the paper's spiral",
    "sim": "the MuJoCo model's step and control period beside Gymnasium's Ant-v5 step",
    "env": "env.step of TipFollow / ObstacleCourse beside Reacher-v5 and Ant-v5",
}


def _parser(prog: str, description: str, epilog: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=prog, description=description, epilog=epilog,
                                   formatter_class=HelpFormatter)


def _reproduce(argv: list[str]) -> int:
    ap = _parser(
        "cdslm-gym reproduce",
        "Reproduce Xue & Fan (2022) Sect. 4: the spiral of Eq. 12, L = 150 mm, s = 6 mm, "
        "125 steps, every tip-following method; print the Table 2 and Table 3 analogues and "
        "write figures and metrics.",
        "examples:\n  cdslm-gym reproduce\n  cdslm-gym reproduce --out /tmp/repro "
        "--spacing-mm 0.5\n  cdslm-gym reproduce --no-plots")
    ap.add_argument("--out", default="results/reproduce", help="output folder")
    ap.add_argument("--spacing-mm", type=float, default=1.0,
                    help="yardstick discrete spacing in mm, 0.001 to 75")
    ap.add_argument("--no-plots", action="store_true", help="write metrics only")
    args = ap.parse_args(argv)
    if not 0.001 <= args.spacing_mm <= 75.0:
        ap.error(f"--spacing-mm must lie in [0.001, 75], got {args.spacing_mm}")
    try:
        check_writable(args.out, what="--out")
    except ValueError as exc:
        ap.error(str(exc))
    from cdslm_gym.tools.reproduce import format_tables, run_reproduce

    report = run_reproduce(args.out, spacing=args.spacing_mm * 1e-3, plots=not args.no_plots)
    print(format_tables(report))
    print()
    print("wrote:", *report.files, sep="\n  ")
    return 0


def _courses_build(argv: list[str]) -> int:
    ap = _parser(
        "cdslm-gym courses build",
        "Build the courses start_course .. start_course + num_courses - 1 of an ObstacleCourse "
        "env into the on-disk course cache (cdslm_gym.courses.cache), in parallel processes, "
        "as the env with course_cache= would at its first reset; entries already there are "
        "read and checked (checksum, format version, arguments), stale or corrupted ones "
        "rebuilt. Pass the arguments the training env will have: the set is keyed by every "
        "one that shapes a course.",
        "examples:\n  cdslm-gym courses build --num-courses 10000\n  cdslm-gym courses "
        "build --num-courses 200 --start-course 100000 --kind pipe --workers 2 "
        "--cache-dir /tmp/courses")
    ap.add_argument("--num-courses", type=int, required=True, help="courses in the set, >= 1")
    ap.add_argument("--start-course", type=int, default=0, help="first course index, >= 0")
    ap.add_argument("--env-id", default="cdslm_gym/ObstacleCourse-v1",
                    help="the env (its version's physics shapes the courses)")
    ap.add_argument("--kind", default=None, help="course_kind: pipe, plates or forest "
                    "(default: drawn from each course's index)")
    ap.add_argument("--clearance", type=float, default=0.01, help="course_clearance (m)")
    ap.add_argument("--no-course-physics", action="store_true",
                    help="course_physics=False: designed around the kinematic reference only")
    ap.add_argument("--workers", type=int, default=None,
                    help="processes (default: os.cpu_count())")
    ap.add_argument("--cache-dir", default=None,
                    help="cache folder (default: $CDSLM_GYM_CACHE or ~/.cache/cdslm_gym/"
                         "courses)")
    ap.add_argument("--no-verify", action="store_true",
                    help="count existing files as valid without reading them")
    ap.add_argument("--models", choices=("both", "kinematic", "mujoco", "none"),
                    default="both",
                    help="also store each course's compiled MuJoCo model for the env's "
                         "physics in these backends, as training stores them at first use "
                         "(a reset that meets a course not in memory then reads it instead "
                         "of compiling)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.num_courses < 1:
        ap.error(f"--num-courses must be >= 1, got {args.num_courses}")
    if args.start_course < 0:
        ap.error(f"--start-course must be >= 0, got {args.start_course}")
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    import gymnasium as gym

    import cdslm_gym  # noqa: F401  (registers the ids)

    if not args.env_id.startswith("cdslm_gym/ObstacleCourse"):
        ap.error(f"--env-id must be a cdslm_gym/ObstacleCourse id, got {args.env_id!r}")
    def make(backend):
        return gym.make(args.env_id, backend=backend, num_courses=args.num_courses,
                        start_course=args.start_course, course_kind=args.kind,
                        course_clearance=args.clearance,
                        course_physics=not args.no_course_physics,
                        course_cache=True if args.cache_dir is None else args.cache_dir,
                        course_workers=args.workers)

    try:
        env = make("kinematic")
    except (ValueError, TypeError, gym.error.Error) as exc:
        ap.error(str(exc))
    task = env.unwrapped.task
    cache = task.disk_cache
    print(f"set {cache.key[:16]}.. in {cache.directory}")
    print(f"courses {args.start_course} .. {args.start_course + args.num_courses - 1} of "
          f"{args.env_id}, kind {args.kind or 'drawn'}, clearance {args.clearance:g} m")
    report = task.ensure_courses(quiet=args.quiet, verify=not args.no_verify)
    for index, why in sorted(report.rebuilt.items()):
        print(f"rebuilt course {index}: {why}")
    print(report.summary())
    backends = {"both": ("kinematic", "mujoco"), "none": ()}.get(args.models, (args.models,))
    for backend in backends:
        model_env = env if backend == "kinematic" else make(backend)
        compiled, kept = model_env.unwrapped.task.ensure_models(
            quiet=args.quiet, verify=not args.no_verify)
        print(f"{backend} models: {compiled} compiled, {kept} kept")
        if model_env is not env:
            model_env.close()
    env.close()
    return 0


def _courses(argv: list[str]) -> int:
    if argv and argv[0] == "build":
        return _courses_build(argv[1:])
    ap = _parser(
        "cdslm-gym courses",
        "Render cdslm_gym/ObstacleCourse-v0 courses (the course of each reset seed, as "
        "agents.evaluate --seed gives them) with the exact baseline fed part of the way in, "
        "into one PNG; print each course's kind and the baseline's smallest clearance so far.",
        "examples:\n  cdslm-gym courses\n  cdslm-gym courses build --help\n  cdslm-gym courses "
        "--seeds 1 2 3 4 5 6 --backend "
        "kinematic --out /tmp/courses.png\n  cdslm-gym courses --seeds 7 --at 1 --width 960 "
        "--height 720")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001, 1002],
                    help="reset seeds, 1 to 9 of them, each >= 0")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"), default="mujoco",
                    help="simulation backend of the env")
    ap.add_argument("--at", type=float, default=0.6,
                    help="fraction of the course's max feed to feed in, (0, 1]")
    ap.add_argument("--width", type=int, default=480, help="width of each panel (pixels)")
    ap.add_argument("--height", type=int, default=360, help="height of each panel (pixels)")
    ap.add_argument("--out", default="results/courses.png", help="PNG file")
    args = ap.parse_args(argv)
    from cdslm_gym.tools.gallery import course_gallery

    try:  # the arguments are checked (by the gallery and the env) before any course is made
        check_writable(args.out, what="--out", is_file=True)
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


def _physics(argv: list[str]) -> int:
    ap = _parser(
        "cdslm-gym physics",
        "The exact baseline on the spiral (Eq. 12) in the MuJoCo model: tip RMSE / max by "
        "drive (ideal, pair, tensioned at 100 / 200 / 300 N, without feed-forward) and "
        "control period (20 ms, 160 ms), and the v1 default's error split into gravity, "
        "lag, compliance and backlash; JSON and CSV under --out.",
        "examples:\n  cdslm-gym physics\n  cdslm-gym physics --quick --out /tmp/physics")
    ap.add_argument("--out", default="results/physics", help="output folder")
    ap.add_argument("--quick", action="store_true",
                    help="to 0.3 m, 160 ms only, two drives (a smoke test)")
    args = ap.parse_args(argv)
    try:
        check_writable(args.out, what="--out")
    except ValueError as exc:
        ap.error(str(exc))
    from cdslm_gym.tools.physics_table import format_report, run_physics

    report = run_physics(args.out, quick=args.quick)
    print(format_report(report))
    print()
    print("wrote:", *report.files, sep="\n  ")
    return 0


def _bench(argv: list[str]) -> int:
    listing = "\n".join(f"  {name:<10} {text}" for name, text in BENCH_HELP.items())
    usage = (f"usage: cdslm-gym bench {{{','.join(BENCHES)}}} [options]\n\n"
             "Timings beside a peer, measured in the same run (ratios are the figures\n"
             f"to quote on a shared machine):\n{listing}\n\n"
             "cdslm-gym bench <name> --help shows the options of one.")
    if argv and argv[0] in ("-h", "--help"):
        print(usage)
        return 0
    if not argv or argv[0] not in BENCHES:
        got = f", got {argv[0]!r}" if argv else ""
        print(f"cdslm-gym bench: choose one of {', '.join(BENCHES)}{got}\n\n{usage}",
              file=sys.stderr)
        return 2
    try:
        mod = importlib.import_module(BENCHES[argv[0]])
    except ModuleNotFoundError as exc:
        print(f"cdslm-gym bench {argv[0]}: not available ({exc})", file=sys.stderr)
        return 2
    return int(mod.main(argv[1:]) or 0)


def _usage() -> str:
    lines = ["usage: cdslm-gym {reproduce,bench,courses,physics} [options]", "",
             "Tools of cdslm_gym (the cable-driven snake-like manipulator of Xue & Fan 2022).",
             "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, text in COMMANDS.items()]
    lines += ["", "cdslm-gym <command> --help shows the options of one; training and",
              "evaluation: python -m agents.train --help, python -m agents.evaluate --help.",
              "", "examples:", "  cdslm-gym reproduce --out results/reproduce",
              "  cdslm-gym bench env --steps 500", "  cdslm-gym courses --seeds 1 2 3"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd == "reproduce":
        return _reproduce(rest)
    if cmd == "courses":
        return _courses(rest)
    if cmd == "bench":
        return _bench(rest)
    if cmd == "physics":
        return _physics(rest)
    print(f"cdslm-gym: unknown command {cmd!r}; choose one of {', '.join(COMMANDS)}\n\n"
          f"{_usage()}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
