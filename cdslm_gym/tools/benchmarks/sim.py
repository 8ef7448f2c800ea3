"""Benchmark: the MuJoCo model's step and control period beside Gymnasium's Ant-v5 step.

``cdslm-gym bench sim`` (or ``python -m cdslm_gym.tools.benchmarks.sim``) times, in one run:

* one ``mj_step`` of the default underwater model (``CDSLMSim()``: 7 sections, water with
  buoyancy, drag and a current), the arm fed out and moving between random targets;
* one control period of it: ``set_joint_targets`` (inverse chain to controls) plus
  ``step`` (``n_substeps`` MuJoCo steps and the divergence check), i.e. the simulation
  part of one environment step;
* one ``env.step`` of ``gymnasium.make("Ant-v5")`` with random actions (its 5 MuJoCo
  steps and Gymnasium's wrappers), resetting when an episode ends;
* with ``--implicitfast``, the control period again with that integrator.

It prints steps per second and each row's cost relative to Ant-v5's step. Absolute figures
on shared machines are noise; the ratio, measured in the same run, is the figure to quote.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from cdslm_gym.tools.cliutil import HelpFormatter, plain

__all__ = ["main"]


def _time(fn, n: int, repeats: int) -> float:
    """Best-of-``repeats`` seconds per call of ``fn`` over ``n`` calls."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best


class _Workload:
    """The default underwater model (with a current), fed out, commanded between random
    targets (|theta| <= joint_limit / 2): a new target every 5 control periods."""

    def __init__(self, seed: int, integrator: str | None = None) -> None:
        from cdslm_gym.sim import CDSLMSim, SolverOptions, WaterOptions

        solver = SolverOptions() if integrator is None else SolverOptions(integrator=integrator)
        self.sim = CDSLMSim(water=WaterOptions(current=(0.2, 0.1, 0.0)), solver=solver)
        lim = 0.5 * self.sim.robot.joint_limit
        self.feed = self.sim.robot.total_length
        self.targets = np.random.default_rng(seed).uniform(
            -lim, lim, size=(64, self.sim.robot.n_joints))
        self.sim.reset(feed=self.feed)
        self.periods(20)  # leave the straight start

    def _command(self, period: int) -> None:
        self.sim.set_joint_targets(self.targets[(period // 5) % len(self.targets)], self.feed)

    def periods(self, k: int) -> None:
        """``k`` control periods: command (inverse chain to controls) and ``step``."""
        for i in range(k):
            self._command(i)
            self.sim.step()

    def mj_steps(self, k: int) -> None:
        """``k`` bare ``mj_step`` calls, commanded as often as :meth:`periods`."""
        m, d, n_sub = self.sim.model, self.sim.data, self.sim.n_substeps
        for i in range(k):
            if i % n_sub == 0:
                self._command(i // n_sub)
            mujoco.mj_step(m, d)


def _cdslm_rows(n: int, repeats: int, seed: int, implicitfast: bool):
    work = _Workload(seed)
    sim = work.sim
    rows = [("CDSLM mj_step (underwater, 7 sections)",
             _time(work.mj_steps, n * sim.n_substeps, repeats)),
            (f"CDSLM control period ({sim.n_substeps} x {sim.timestep * 1e3:g} ms = "
             f"{sim.control_period * 1e3:g} ms)", _time(work.periods, n, repeats))]
    if implicitfast:
        rows.append(("  same with integrator=implicitfast",
                     _time(_Workload(seed, "implicitfast").periods, n, repeats)))
    return rows


def _ant_row(n: int, repeats: int, seed: int):
    import gymnasium

    env = gymnasium.make("Ant-v5")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1024)]

    def steps(k):
        for i in range(k):
            _, _, terminated, truncated, _ = env.step(actions[i % len(actions)])
            if terminated or truncated:
                env.reset()

    steps(100)
    t = _time(steps, n, repeats)
    u = env.unwrapped
    env.close()
    return (f"Ant-v5 env.step ({u.frame_skip} x {u.model.opt.timestep * 1e3:g} ms)", t)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table. Returns the exit status (0)."""
    parser = argparse.ArgumentParser(prog="cdslm-gym bench sim",
                                     description=plain(__doc__.split("\n")[0]),
                                     formatter_class=HelpFormatter)
    parser.add_argument("--periods", type=int, default=2000,
                        help="control periods (and Ant-v5 steps) per timing")
    parser.add_argument("--repeats", type=int, default=3, help="timings per row, best kept")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random targets")
    parser.add_argument("--implicitfast", action="store_true",
                        help="also time the control period with the implicitfast integrator "
                             "(it differentiates the fluid forces: about 5x dearer in water)")
    args = parser.parse_args(argv)
    if args.periods < 1 or args.repeats < 1:
        parser.error("--periods and --repeats must be >= 1")

    rows = _cdslm_rows(args.periods, args.repeats, args.seed, args.implicitfast)
    ant = _ant_row(args.periods, args.repeats, args.seed)
    rows.append(ant)
    width = max(len(name) for name, _ in rows)
    print(f"{'':{width}}  {'us/call':>9}  {'calls/s':>9}  {'cost / Ant-v5 step':>18}")
    for name, t in rows:
        print(f"{name:{width}}  {t * 1e6:9.1f}  {1.0 / t:9.0f}  {t / ant[1]:18.3f}")
    period = rows[1][1]  # the default model's control period
    verdict = "meets" if period <= ant[1] else "misses"
    print(f"\nA control period costs {period / ant[1]:.2f} x an Ant-v5 step "
          f"({verdict} the goal of <= 1).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
