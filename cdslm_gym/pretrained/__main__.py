"""``python -m cdslm_gym.pretrained {list,verify,check,add}``: the shipped policies
(:mod:`cdslm_gym.pretrained`) on the command line."""

from __future__ import annotations

import argparse
import sys

from cdslm_gym import pretrained
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main

EPILOG = """examples:
  python -m cdslm_gym.pretrained list
  python -m cdslm_gym.pretrained verify ppo-tipfollow
  python -m cdslm_gym.pretrained check ppo-tipfollow
  python -m cdslm_gym.pretrained add runs/ppo ppo-tipfollow \\
      --command "python -m agents.train --algo ppo --config configs/tipfollow_spiral.yaml" \\
      --figure "held-out tip RMSE 1.9 mm (agents.evaluate --suite heldout, 12 cases)"

A model.zip is pickled code: the manifest's sha256 of every file is what makes a shipped
policy trustworthy; load and verify refuse any file that differs from it."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m cdslm_gym.pretrained",
                                 description="List, verify, check or add pretrained policies.",
                                 formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--root", help="folder of manifest.json and the policies (default the "
                    "package's own)")
    add_debug_flag(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="names with their stated held-out figures")
    ver = sub.add_parser("verify", help="check a policy's files against the manifest")
    ver.add_argument("name")
    chk = sub.add_parser("check", help="re-measure a policy's stated figure on its case")
    chk.add_argument("name")
    add = sub.add_parser("add", help="copy a finished run folder in and write its entry")
    add.add_argument("run_dir", help="run folder of python -m agents.train")
    add.add_argument("name", help="policy name, [a-z0-9][a-z0-9_.-]*")
    add.add_argument("--command", required=True, help="the command that trained it")
    add.add_argument("--figure", required=True, help="its stated held-out figure")
    add.add_argument("--overwrite", action="store_true", help="replace a policy of that name")
    add.add_argument("--check-case", metavar="CASE", help="a case of the held-out suite on "
                     "which tests/test_pretrained.py re-measures the figure (with "
                     "--check-rmse)")
    add.add_argument("--check-rmse", type=float, metavar="MM",
                     help="the policy's tip RMSE on --check-case, mm")
    add.add_argument("--check-rtol", type=float, default=0.1, metavar="R",
                     help="relative tolerance of the re-measurement, (0, 1]")
    add.add_argument("--check-env-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                     help="env keyword arguments of the check on top of the training env's, "
                     "e.g. randomize:off")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        if args.cmd == "list":
            rows = pretrained.list_policies(root=args.root)
            for p in rows:
                print(f"{p.name}: {p.figure} ({p.algo}, {p.env_id})")
            if not rows:
                print("no pretrained policies shipped yet")
        elif args.cmd == "verify":
            files = pretrained.verify(args.name, root=args.root)
            print(f"{args.name}: {len(files)} files match the manifest ({', '.join(files)})")
        elif args.cmd == "check":
            from agents.suite import remeasure

            got, check = remeasure(args.name, root=args.root)
            want = check["tip_rmse_mm"]
            ok = abs(got - want) <= check["rtol"] * want
            print(f"{args.name}: tip RMSE {got:.4g} mm on {check['suite']}/{check['case']}, "
                  f"stated {want:.4g} mm (rtol {check['rtol']:g}): "
                  f"{'ok' if ok else 'DIFFERS'}")
            return 0 if ok else 1
        else:
            check = None
            if (args.check_case is None) != (args.check_rmse is None):
                raise ValueError("give --check-case and --check-rmse together")
            if args.check_case is not None:
                from agents.common import parse_key_values

                check = {"case": args.check_case, "tip_rmse_mm": args.check_rmse,
                         "rtol": args.check_rtol,
                         "env_kwargs": parse_key_values(args.check_env_kwargs)}
            info = pretrained.add(args.run_dir, args.name, command=args.command,
                                  figure=args.figure, root=args.root,
                                  overwrite=args.overwrite, check=check)
            print(f"added {info.name}: {info.figure}")
        return 0

    return guarded_main("cdslm_gym.pretrained", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
