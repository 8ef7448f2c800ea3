"""Evaluate a trained policy against the tip-following baseline on the same scenes.

::

    python -m agents.evaluate --model runs/ppo --episodes 5 --out reports/ppo
    python -m agents.evaluate --model baseline --env cdslm_gym/TipFollow-v0 --backend kinematic

Every method (the saved policy, deterministic, with its ``VecNormalize`` statistics; and
:class:`~cdslm_gym.envs.baseline.YardstickPolicy`) runs the same episodes: a fresh env each,
reset with the seeds ``seed, seed + 1, ...``, so random paths and obstacle courses are the
same scenes for all. Per method it reports the tip tracking error (RMSE, mean and max over
the steps 1..T of every episode, ``info["tip_error"]``: distance of the tip to the
continuous path), the largest body deviation from the exact reference body
(``info["body_deviation"]``), success rate (``info["is_success"]``: the feed reached the
end without collision), episodes with a collision, the path completed (final
``info["progress"]``), episode length, return, and the policy's compute time per step
(its ``predict``, with observation normalisation; the env step not included).

Writes ``report.md`` (Markdown table), ``metrics.csv`` (the table), ``episodes.csv`` (one
row per method and episode), ``steps.csv`` (one row per step), ``trajectory_3d.png`` (the
first episode's arm and tip trajectory against the path, one panel per method) and
``tip_error_vs_feed.png``.

On the command line, beside the baseline, the closed-loop scripted peers of
:mod:`cdslm_gym.envs.peers` (:data:`~agents.methods.DEFAULT_PEERS`: ``peer (integral)``,
``peer (compensated)``, ``peer (retimed)``, ``peer (aimed)``, ``peer (tube)``,
``peer (tip)``, ``peer (retimed_tip)``; ``--no-peers`` skips them; ``peers=`` in Python,
none by default;
``--model peer:<name>`` evaluates one alone) run on the same scenes in ``action_mode="full"``; the
table gives every method's tip RMSE over the baseline's and over each peer's
(``RMSE / baseline``, ...). ``--suite heldout`` runs named cases that training never draws
instead of seeds, ``--path`` the user's own path (:mod:`agents.suite`).

``--model pretrained:<name>`` evaluates a policy shipped in :mod:`cdslm_gym.pretrained`
(each of its files checked against the package's sha256 manifest before it is loaded;
``--pretrained-root`` names another folder of policies and manifest).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

if not __package__:  # run as a file (python agents/evaluate.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import EnvSetup, bare_env_id, parse_key_values, resolve_env
from agents.methods import (
    DEFAULT_PEERS,
    Agent,
    Method,
    agent_method,
    baseline_method,
    load_agent,
    peer_method,
    pretrained_method,
)
from agents.report import SUITE_COLUMNS, TABLE_COLUMNS, format_table, write_report
from cdslm_gym.tools.cliutil import (
    HelpFormatter,
    add_debug_flag,
    check_writable,
    guarded_main,
    plain,
)

__all__ = ["TABLE_COLUMNS", "EpisodeLog", "Method", "baseline_method", "load_agent",
           "agent_method", "run_episodes", "summarize", "evaluate", "compare",
           "evaluate_methods", "eval_setup", "build_methods", "format_table", "main",
           "DEFAULT_PEERS", "peer_method", "run_methods", "add_ratios", "ratio_references",
           "pretrained_method"]

# ----------------------------------------------------------------------------- rollouts
@dataclass
class EpisodeLog:
    """One episode of one method. Per-step arrays have ``T + 1`` rows (row 0: after
    reset), SI units; ``reward`` and ``policy_time`` (s) have ``T``."""

    method: str
    episode: int
    seed: int
    path: object = field(repr=False)
    feed: np.ndarray = field(repr=False)
    tip_error: np.ndarray = field(repr=False)
    reference_tip_error: np.ndarray = field(repr=False)
    body_deviation: np.ndarray = field(repr=False)
    clearance: np.ndarray = field(repr=False)
    progress: np.ndarray = field(repr=False)
    collision: np.ndarray = field(repr=False)
    key_points: np.ndarray = field(repr=False)  # (T+1, n+1, 3) m
    reward: np.ndarray = field(repr=False)
    policy_time: np.ndarray = field(repr=False)
    is_success: bool = False
    truncated: bool = False

    @property
    def length(self) -> int:
        return len(self.reward)


def _key_points(env) -> np.ndarray:
    """The whole body's key points (``info`` carries only the tip's position)."""
    return np.array(env.unwrapped.metrics.key_points, dtype=float)


def run_episodes(setup: EnvSetup, method: Method, seeds: Sequence[int]) -> list[EpisodeLog]:
    """Run ``method`` for one episode per seed on a fresh env of ``setup`` (a scripted
    method's in its plain mode: :func:`_method_env`)."""
    env = _method_env(setup, method, {})
    try:
        return _rollouts(env, method.name, method.bind(env), seeds)
    finally:
        env.close()


def _rollouts(env, name: str, predict, seeds: Sequence[int]) -> list[EpisodeLog]:
    logs = []
    for i, seed in enumerate(seeds):
        obs, info = env.reset(seed=int(seed))
        rows, kps, rewards, times = [info], [_key_points(env)], [], []
        term = trunc = False
        while not (term or trunc):
            t0 = time.perf_counter()
            action = predict(obs)
            times.append(time.perf_counter() - t0)
            obs, r, term, trunc, info = env.step(action)
            rows.append(info)
            kps.append(_key_points(env))
            rewards.append(float(r))
        col = {k: np.array([row[k] for row in rows], dtype=float) for k in (
            "feed", "tip_error", "reference_tip_error", "body_deviation", "clearance",
            "progress", "collision")}
        logs.append(EpisodeLog(
            name, i, int(seed), env.unwrapped.path, col["feed"], col["tip_error"],
            col["reference_tip_error"], col["body_deviation"], col["clearance"],
            col["progress"], col["collision"].astype(bool), np.array(kps),
            np.array(rewards), np.array(times), bool(info["is_success"]), bool(trunc)))
    return logs


def summarize(logs: Sequence[EpisodeLog]) -> dict:
    """The table row of one method's episodes (mm, ms at the edge)."""
    err = np.concatenate([lg.tip_error[1:] for lg in logs])
    times = np.concatenate([lg.policy_time for lg in logs])
    return {
        "method": logs[0].method,
        "episodes": len(logs),
        "tip_rmse_mm": 1e3 * float(np.sqrt(np.mean(err ** 2))),
        "tip_mean_mm": 1e3 * float(err.mean()),
        "tip_max_mm": 1e3 * float(err.max()),
        "body_deviation_max_mm": 1e3 * max(float(lg.body_deviation.max()) for lg in logs),
        "success_rate": float(np.mean([lg.is_success for lg in logs])),
        "collisions": int(sum(bool(lg.collision.any()) for lg in logs)),
        "collision_free": float(np.mean([not lg.collision.any() for lg in logs])),
        "progress": float(np.mean([lg.progress[-1] for lg in logs])),
        "episode_length": float(np.mean([lg.length for lg in logs])),
        "return": float(np.mean([lg.reward.sum() for lg in logs])),
        "policy_ms": 1e3 * float(times.mean()),
        "policy_ms_median": 1e3 * float(np.median(times)),
    }


# ----------------------------------------------------------------------------- entry points
def evaluate_methods(methods: Sequence[Method], setup: EnvSetup, *, episodes: int = 3,
                     seed: int = 0, out=None, plots: bool = True) -> list[dict]:
    """Run every method on the same ``episodes`` seeds of ``setup``; write the report
    into ``out`` (if given); return the table rows (:func:`summarize`)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not methods:
        raise ValueError("nothing to evaluate: give a model or a baseline method")
    t0 = time.perf_counter()
    seeds = [int(seed) + i for i in range(int(episodes))]
    names = [m.name for m in methods]
    names = [n if names.count(n) == 1 else f"{n} #{i + 1}" for i, n in enumerate(names)]
    logs = run_methods(methods, names, setup, seeds)
    rows = add_ratios([summarize(v) for v in logs.values()], methods)
    if out is not None:
        write_report(out, rows, logs, setup, methods, seeds, plots=plots,
                     wall=time.perf_counter() - t0)
    return rows


def run_methods(methods: Sequence[Method], names: Sequence[str], setup: EnvSetup,
                seeds: Sequence[int], **overrides) -> dict:
    """``{name: [EpisodeLog, ...]}``: every method on a fresh env of ``setup`` (with
    ``overrides`` and the method's own ``env_kwargs``), one episode per seed."""
    envs = [_method_env(setup, m, overrides) for m in methods]
    try:  # bind every method before running any, so that a bad one fails first
        bound = [m.bind(env) for m, env in zip(methods, envs, strict=True)]
        return {n: _rollouts(env, n, p, seeds) for n, env, p in zip(names, envs, bound,
                                                                     strict=True)}
    finally:
        for env in envs:
            env.close()



# the policy's own action settings, which a scripted method's env does not take (a peer
# that needs command_tube names it in its own env_kwargs)
_RESIDUAL_ONLY = ("residual_scale", "residual_base", "command_tube", "residual_setpoint")


def _method_env(setup: EnvSetup, method: Method, overrides: dict):
    """A fresh env of ``setup`` for ``method``: a scripted one (the baseline, a peer)
    commands plainly, so a residual mode of the evaluation's env is replaced by its plain
    mode (``"residual_full"`` -> ``"full"``) and the residual-only options dropped (the
    baseline's action added to the baseline's would be neither); then the method's own
    ``env_kwargs``."""
    import gymnasium as gym

    import cdslm_gym  # noqa: F401 - registers the ids

    kwargs = {**setup.kwargs(), **overrides}
    # training-only options: relative_reward's episodes' worlds come from a seed stream of
    # its own, so the methods would not meet the same episodes (and a plain mode refuses
    # it); course_reuse replays courses, and an evaluation counts distinct ones
    kwargs.pop("relative_reward", None)
    kwargs.pop("course_reuse", None)
    if method.info.get("kind") in ("baseline", "peer"):
        mode = kwargs.get("action_mode")
        if isinstance(mode, str) and mode.startswith("residual_"):
            kwargs["action_mode"] = mode.removeprefix("residual_")
        for key in _RESIDUAL_ONLY:
            kwargs.pop(key, None)
        action = kwargs.get("action")
        if isinstance(action, dict):
            action = {k: v for k, v in action.items() if k not in _RESIDUAL_ONLY}
            if str(action.get("action_mode", "")).startswith("residual_"):
                action["action_mode"] = action["action_mode"].removeprefix("residual_")
            kwargs["action"] = action
    return gym.make(setup.env_id, **{**kwargs, **method.env_kwargs})

def ratio_references(methods: Sequence[Method]) -> dict[str, int]:
    """``{"baseline": i, "<peer>": j, ...}``: the index of the first baseline and of each
    peer among ``methods``, the references of the ratio columns."""
    refs = {}
    for i, m in enumerate(methods):
        key = "baseline" if m.info.get("kind") == "baseline" else m.info.get("peer")
        if key is not None and key not in refs:
            refs[key] = i
    return refs


def add_ratios(rows: Sequence[dict], methods: Sequence[Method]) -> list[dict]:
    """``rows`` (one per method, in order) with ``vs_<reference>``: each row's tip RMSE
    over the reference's (the first baseline, each peer: :func:`ratio_references`) on the
    same episodes; NaN where the reference's RMSE is 0."""
    refs = ratio_references(methods)
    out = []
    for r in rows:
        r = dict(r)
        for key, i in refs.items():
            ref = rows[i]["tip_rmse_mm"]
            r[f"vs_{key}"] = r["tip_rmse_mm"] / ref if ref > 0 else float("nan")
        out.append(r)
    return out


def eval_setup(agents: Sequence[Agent], env_id: str | None = None, *, config=None,
               env_kwargs=None, backend: str | None = None) -> EnvSetup:
    """The env to evaluate on: ``config`` (with ``env_id`` / ``env_kwargs`` / ``backend``
    on top) if given; else the first agent's training env (same id), with the flags on
    top; else ``env_id`` with its registered defaults."""
    if config is None and agents:
        trained = agents[0].config["env"]
        if env_id is None or bare_env_id(env_id) == bare_env_id(trained["env_id"]):
            config = trained
    return resolve_env(env_id, config=config, env_kwargs=env_kwargs, backend=backend)


def build_methods(models: Sequence, *, baseline_methods: Sequence[str] = ("exact",),
                  which: str = "final", device: str = "cpu", trust_pickle: bool = False,
                  peers: Sequence[str] = (), pretrained_root=None, unfinished: bool = False
                  ) -> tuple[list[Agent], list[Method]]:
    """Load the models (run folders or ``.zip``; the word ``"baseline"`` is skipped,
    ``"peer:<name>"`` is that scripted peer, ``"pretrained:<name>"`` a shipped policy of
    :func:`pretrained_method` from ``pretrained_root``), then add one baseline per solver
    in ``baseline_methods`` and the ``peers`` not already named."""
    named = [str(m)[5:] for m in models if str(m).startswith("peer:")]
    def loaded(m):
        if str(m).startswith("pretrained:"):
            return pretrained_method(str(m)[11:], root=pretrained_root, device=device)
        agent = load_agent(m, which=which, device=device, trust_pickle=trust_pickle,
                           unfinished=unfinished)
        return agent, agent_method(agent)

    pairs = [loaded(m) for m in models if str(m) != "baseline" and
             not str(m).startswith("peer:")]
    agents, methods = [a for a, _ in pairs], [m for _, m in pairs]
    methods += [peer_method(p) for p in named]
    methods += [baseline_method(b) for b in baseline_methods]
    methods += [peer_method(p) for p in peers if p not in named]
    return agents, methods


def compare(models: Sequence, env_id: str | None = None, *, config=None, episodes: int = 3,
            seed: int = 0, out=None, baseline_methods: Sequence[str] = ("exact",),
            backend: str | None = None, env_kwargs=None, which: str = "final",
            device: str = "cpu", plots: bool = True, trust_pickle: bool = False,
            peers: Sequence[str] = (), suite: str | None = None,
            path: str | None = None, pretrained_root=None,
            unfinished: bool = False) -> list[dict]:
    """Evaluate every model (run folders or ``.zip``; ``"baseline"`` entries are skipped,
    ``"peer:<name>"`` is a scripted peer, ``"pretrained:<name>"`` a policy shipped in
    :mod:`cdslm_gym.pretrained`, from ``pretrained_root`` if given), one baseline per solver in
    ``baseline_methods`` and the scripted ``peers`` on the same seeds (the env:
    :func:`eval_setup`); write the report into ``out`` if given; return the table rows
    (models first, in order, then the baselines and peers; keys of :func:`summarize` and
    the ``vs_*`` ratios of :func:`add_ratios`). ``trust_pickle``, ``unfinished``: see
    :func:`load_agent`.
    ``peers``: none by default here (the rows callers count stay as they were); the
    command lines run :data:`DEFAULT_PEERS` unless ``--no-peers``.

    With ``suite`` (a name of :data:`cdslm_gym.envs.suites.SUITES`) or ``path`` (the user's
    path, :func:`agents.suite.load_user_path`) the methods run on those cases instead of
    ``episodes`` seeds (:func:`agents.suite.evaluate_cases`) and the aggregated rows are
    returned; a suite without an env (no ``env_id``, config or model) runs every id it
    covers, each into ``out/<id's name>``."""
    _check_count("episodes", episodes, 1)
    _check_count("seed", seed, 0)
    if suite is not None and path is not None:
        raise ValueError("give --suite or --path, not both")
    if out is not None:
        check_writable(out, what="out")
    agents, methods = build_methods(models, baseline_methods=baseline_methods, which=which,
                                    device=device, trust_pickle=trust_pickle, peers=peers,
                                    pretrained_root=pretrained_root, unfinished=unfinished)
    if suite is not None or path is not None:
        return _compare_cases(agents, methods, env_id, config, env_kwargs, backend, seed,
                              out, suite, path)
    setup = eval_setup(agents, env_id, config=config, env_kwargs=env_kwargs, backend=backend)
    return evaluate_methods(methods, setup, episodes=episodes, seed=seed, out=out, plots=plots)


def _compare_cases(agents, methods, env_id, config, env_kwargs, backend, seed, out, suite,
                   path) -> list[dict]:
    """:func:`compare` on a suite's cases or the user's path."""
    from agents.suite import TIP_FOLLOW, evaluate_cases, user_case
    from cdslm_gym.envs.suites import suite_cases

    if path is not None:
        setup = eval_setup(agents, env_id or (None if agents or config else TIP_FOLLOW),
                           config=config, env_kwargs=env_kwargs, backend=backend)
        case = user_case(path, setup.env_id, seed)
        return evaluate_cases(methods, setup, [case], out=out, title=f"path {path}")[1]
    if env_id is None and config is None and not agents:
        ids = sorted({c.env_id for c in suite_cases(suite)})
        rows = []
        for eid in ids:
            sub = None if out is None else Path(out) / eid.split("/")[-1]
            rows += [{"env_id": eid, **r} for r in _compare_cases(
                agents, methods, eid, None, env_kwargs, backend, seed, sub, suite, None)]
        return rows
    setup = eval_setup(agents, env_id, config=config, env_kwargs=env_kwargs, backend=backend)
    cases = suite_cases(suite, setup.env_id)
    return evaluate_cases(methods, setup, cases, out=out, title=f"suite {suite!r}")[1]


def _check_count(name: str, value, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if not low <= value <= 2 ** 31 - 1:
        raise ValueError(f"{name} must be in [{low}, {2 ** 31 - 1}], got {value}")


def evaluate(model=None, env_id: str | None = None, *, config=None, episodes: int = 3,
             seed: int = 0, out=None, baseline_method: str | None = "exact",
             backend: str | None = None, env_kwargs=None, which: str = "final",
             device: str = "cpu", plots: bool = True, trust_pickle: bool = False,
             peers: Sequence[str] = (), suite: str | None = None,
             path: str | None = None, pretrained_root=None,
             unfinished: bool = False) -> list[dict]:
    """Evaluate a saved policy (run folder, ``.zip``, ``"peer:<name>"``,
    ``"pretrained:<name>"``, or None /
    ``"baseline"`` for the scripted methods alone), the baseline (``baseline_method``;
    None for none) and the ``peers`` on the same seeds (or ``suite`` / ``path`` cases):
    :func:`compare` with one model."""
    return compare([] if model is None else [model], env_id, config=config,
                   episodes=episodes, seed=seed, out=out,
                   baseline_methods=() if baseline_method is None else (baseline_method,),
                   backend=backend, env_kwargs=env_kwargs, which=which, device=device,
                   plots=plots, trust_pickle=trust_pickle, peers=peers, suite=suite,
                   path=path, pretrained_root=pretrained_root, unfinished=unfinished)


#: What ``--help`` of evaluate and compare says about loading files.
TRUST_NOTE = """Trust: a model.zip is pickled code (SB3 zips hold pickled objects, run as they
load): evaluate only models you trained or got from a source you trust. The observation
statistics are read as plain arrays (vecnormalize.npz); a run folder that has them only as
vecnormalize.pkl is refused unless --trust-pickle (which converts it once). A policy shipped
in cdslm_gym.pretrained (--model pretrained:<name>) is loaded only after every file matches
the package's sha256 manifest."""


def add_common_args(ap: argparse.ArgumentParser) -> None:
    """The flags evaluate.py and compare.py share."""
    ap.add_argument("--env", help="env id (default the first model's training env)")
    ap.add_argument("--config", help="env config YAML (configs/*.yaml)")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"),
                    help="simulation backend, on top of the env's config")
    ap.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                    help="env keyword arguments on top of the config's, e.g. max_feed:0.3")
    ap.add_argument("--episodes", type=int, default=3, help="episodes per method, >= 1")
    ap.add_argument("--seed", type=int, default=0,
                    help="first reset seed (then seed + 1, ...), >= 0")
    ap.add_argument("--out", help="report folder (default reports/<name>)")
    ap.add_argument("--baseline-method", nargs="+", default=["exact"],
                    help="tip-following solver(s) of the baseline: exact, yardstick, "
                    "yardstick-interp, bisection; 'none' for no baseline")
    ap.add_argument("--which", choices=("final", "best"), default="final",
                    help="final model.zip or the eval callback's best model")
    ap.add_argument("--device", default="cpu",
                    help="torch device for the policy: cpu, auto, cuda[:<index>]")
    ap.add_argument("--no-plots", action="store_true", help="tables and CSVs only")
    ap.add_argument("--no-peers", action="store_true",
                    help="skip the closed-loop scripted peers run beside the baseline by "
                    f"default ({', '.join('peer:' + p for p in DEFAULT_PEERS)})")
    ap.add_argument("--suite", help="evaluate on a named suite of cases instead of seeds: "
                    "heldout (paths, courses and targets that training never draws)")
    ap.add_argument("--path", help="evaluate on your own path (TipFollow): module:function "
                    "returning a cdslm_gym Path, or a .npy / .csv file of (m, 3) waypoints "
                    "in metres starting at the origin")
    ap.add_argument("--trust-pickle", action="store_true",
                    help="load statistics that exist only as SB3's vecnormalize.pkl "
                    "(unpickling runs the file's code) and write vecnormalize.npz beside it")
    ap.add_argument("--unfinished", action="store_true",
                    help="evaluate a checkpoint (RUN.incomplete/checkpoints/<algo>_<N>_steps"
                    ".zip) of a run still training or killed (refused without it)")
    ap.add_argument("--pretrained-root", metavar="DIR",
                    help="folder of manifest.json and the policies that pretrained:<name> "
                    "loads (default the package's own, cdslm_gym/pretrained)")
    add_debug_flag(ap)


def run_cli(args, models: Sequence, default_out: str, prog: str) -> int:
    """Shared body of the evaluate and compare commands: a one-line error and exit code 2
    for bad input (:func:`~cdslm_gym.tools.cliutil.guarded_main`)."""
    baselines = [] if args.baseline_method == ["none"] else list(args.baseline_method)
    out = Path(args.out or default_out)

    def body() -> int:
        rows = compare(models, args.env, config=args.config, episodes=args.episodes,
                       seed=args.seed, out=out, baseline_methods=baselines,
                       backend=args.backend, env_kwargs=parse_key_values(args.env_kwargs),
                       which=args.which, device=args.device, plots=not args.no_plots,
                       trust_pickle=args.trust_pickle,
                       peers=() if args.no_peers else DEFAULT_PEERS, suite=args.suite,
                       path=args.path, pretrained_root=args.pretrained_root,
                       unfinished=args.unfinished)
        cases = args.suite or args.path
        print(format_table(rows, SUITE_COLUMNS if cases else TABLE_COLUMNS))
        print(f"\nreport: {out / 'report.md'}")
        return 0

    return guarded_main(prog, body, debug=args.debug)


EPILOG = """examples:
  python -m agents.evaluate --model runs/ppo --episodes 5 --out reports/ppo
  python -m agents.evaluate --model runs/ppo --which best --baseline-method exact yardstick
  python -m agents.evaluate --model baseline --env cdslm_gym/TipFollow-v0 --backend kinematic
  python -m agents.evaluate --model runs/ppo --suite heldout --out reports/ppo-heldout
  python -m agents.evaluate --model peer:integral --env cdslm_gym/TipFollow-v0 --path my.npy
  python -m agents.evaluate --model pretrained:<name> --suite heldout

""" + TRUST_NOTE


def main(argv: list[str] | None = None) -> int:
    from cdslm_gym.envs.peers import PEERS

    ap = argparse.ArgumentParser(prog="python -m agents.evaluate",
                                 description=plain(__doc__.split("\n\n")[0]),
                                 formatter_class=HelpFormatter, epilog=EPILOG)
    ap.add_argument("--model", default="baseline",
                    help="run folder of agents.train, a model .zip, 'baseline', or "
                    f"'peer:<name>' ({', '.join(PEERS)}), of which peer:mpc plans on the "
                    "simulator's whole state (a privileged ceiling, not among the default "
                    "peers), or 'pretrained:<name>' "
                    "(a policy shipped in cdslm_gym.pretrained: python -m cdslm_gym.pretrained "
                    "list)")
    add_common_args(ap)
    args = ap.parse_args(argv)
    name = "baseline" if args.model == "baseline" else Path(args.model).name
    if args.model.startswith("pretrained:"):
        name = "pretrained-" + args.model[11:]
    return run_cli(args, [args.model], f"reports/{name}", "agents.evaluate")


if __name__ == "__main__":
    sys.exit(main())
