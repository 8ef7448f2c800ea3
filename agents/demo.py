"""Train PPO on the paper's spiral for a few minutes and compare it with the baseline.

::

    python -m agents.demo                      # ~3 minutes on 2 CPU cores
    python -m agents.demo --timesteps 20000    # a quick look

Trains PPO (``configs/hyperparams/ppo.yml``) on ``cdslm_gym/TipFollow-v0`` with
``configs/tipfollow_spiral_kinematic.yaml``: the kinematic backend (the commanded
configuration is the configuration; no cable or water dynamics), chosen for speed (PPO
trains about 1.5 times as many steps per second as with the MuJoCo physics on this
machine). It is the -v0 id on purpose: the release its hyperparameters and the README's
figures are for (in the kinematic backend -v1 differs only in its 0.16 s control period).
Then evaluates the trained policy deterministically against
the exact and yardstick tip-following baselines on the same episode and prints the
table and the report's location.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

if not __package__:  # run as a file (python agents/demo.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import REPO_ROOT
from agents.evaluate import compare, format_table
from agents.train import train
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main, plain

__all__ = ["DEFAULT_TIMESTEPS", "demo", "main"]

#: About 2 minutes of training on an idle 2-core machine of this project, 3 on a shared one.
DEFAULT_TIMESTEPS = 200_000
CONFIG = REPO_ROOT / "configs" / "tipfollow_spiral_kinematic.yaml"


def demo(*, timesteps: int = DEFAULT_TIMESTEPS, seed: int = 0, out="runs/demo",
         episodes: int = 1, baselines=("exact", "yardstick"), progress_bar: bool = True):
    """Train, evaluate, and return ``(rows, run_dir, report_dir, train_s, eval_s)``."""
    out = Path(out)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        # the demo trains -v0 on purpose (the release its hyperparameters and the README's
        # figures are for; in the kinematic backend v1 differs only in its control period),
        # so Gymnasium's notice that a -v1 exists is said once, in the docstring, not per env
        warnings.filterwarnings("ignore", message=".*TipFollow-v0 is out of date")
        return _demo(out, timesteps, seed, episodes, baselines, progress_bar, t0)


def _demo(out, timesteps, seed, episodes, baselines, progress_bar, t0):
    run = train("ppo", config=CONFIG, seed=seed, timesteps=timesteps,
                out=out / f"ppo-{timesteps}-seed{seed}", overwrite=True,
                progress_bar=progress_bar)
    t1 = time.perf_counter()
    rows = compare([run], episodes=episodes, seed=seed, out=out / "report",
                   baseline_methods=baselines)
    return rows, run, out / "report", t1 - t0, time.perf_counter() - t1


EPILOG = """examples:
  python -m agents.demo                      # about 3 minutes on 2 CPU cores
  python -m agents.demo --timesteps 20000    # a quick look
  python -m agents.demo --seed 1 --episodes 2 --out runs/demo-seed1"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.demo",
                                 description=plain(__doc__.split("\n\n")[0]),
                                 formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--timesteps", type=int, default=DEFAULT_TIMESTEPS,
                    help="PPO training budget, >= 1")
    ap.add_argument("--seed", type=int, default=0, help="training and evaluation seed")
    ap.add_argument("--episodes", type=int, default=1,
                    help="evaluation episodes (the spiral is the same every episode)")
    ap.add_argument("--out", default="runs/demo",
                    help="folder for the run (ppo-<timesteps>-seed<seed>/) and report/")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_debug_flag(ap)
    args = ap.parse_args(argv)
    if args.timesteps < 1:
        ap.error(f"--timesteps must be >= 1, got {args.timesteps}")

    def body() -> int:
        rows, run, report, t_train, t_eval = demo(
            timesteps=args.timesteps, seed=args.seed, out=args.out, episodes=args.episodes,
            progress_bar=not args.no_progress)
        print(f"\nPPO, {args.timesteps} timesteps on cdslm_gym/TipFollow-v0 (kinematic "
              f"backend, the paper's spiral), seed {args.seed}: trained in {t_train:.0f} s, "
              f"evaluated in {t_eval:.0f} s\n")
        print(format_table(rows))
        print(f"\nrun: {run}\nreport: {report / 'report.md'}")
        return 0

    return guarded_main("agents.demo", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
