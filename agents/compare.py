"""Several trained policies against the tip-following baseline, in one table.

::

    python -m agents.compare --models runs/ppo runs/sac runs/td3 --episodes 5 \\
        --out reports/compare [--baseline-method exact yardstick]

Same measurement and files as :mod:`agents.evaluate` (every method on the same seeds and
scenes); the env is ``--config`` / ``--env`` if given, else the first model's training
env. The function is :func:`agents.evaluate.compare`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

if not __package__:  # run as a file (python agents/compare.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluate import TRUST_NOTE, add_common_args, compare, run_cli
from cdslm_gym.tools.cliutil import HelpFormatter, plain

__all__ = ["compare", "main"]

EPILOG = """examples:
  python -m agents.compare --models runs/ppo runs/sac runs/td3 --episodes 5
  python -m agents.compare --models runs/ppo runs/ppo/checkpoints/ppo_50000_steps.zip \\
      --baseline-method exact yardstick --out reports/ppo-progress
  python -m agents.compare --models runs/ppo --config configs/tipfollow_spiral.yaml

""" + TRUST_NOTE


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.compare",
                                 description=plain(__doc__.split("\n\n")[0]),
                                 formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--models", nargs="+", required=True,
                    help="run folders of agents.train (or model .zip files)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    return run_cli(args, args.models, "reports/compare", "agents.compare")


if __name__ == "__main__":
    sys.exit(main())
