"""A benchmark grid on Ray Tune: algorithm x task x backend x randomization x training seed x
budget, each trial trained with :func:`agents.train.train` and evaluated on the held-out
suite with :func:`agents.evaluate.evaluate` into its own folder; statistics with rliable
(:mod:`agents.leaderboard`).

::

    python -m agents.benchmark run --out bench/tip --algos ppo sac td3 residual-ppo \\
        --tasks configs/tipfollow_random.yaml --seeds 0 1 2 3 4 --budgets 200000
    python -m agents.benchmark run --out bench/tip --resume       # after an interruption
    python -m agents.benchmark report bench/tip                   # the statistics again

**The grid.** ``--algos``: ``ppo``, ``sac``, ``td3`` and ``residual-ppo`` (PPO on the env
with ``action_mode: residual_full, residual_base: integral, observe_body: true``: a
correction on the closed-loop integral peer's command, the whole body observed, as in
``configs/tipfollow_residual_dr.yaml``). ``--tasks``: env configs
(``configs/*.yaml``) or env ids; ``--backends`` (``config``: the task's own) and
``--randomize`` (``none``, ``default``) multiply them. ``--budgets``: training timesteps,
``N`` for every algorithm or ``ALGO:N`` for one (the off-policy algorithms may take a
smaller budget). Every trial is checked before Ray starts (the env id, the keyword names,
the hyperparameters, the env built once per distinct setting).

**Scheduling.** Ray Tune (``ray.tune.Tuner``, a grid search over the trials,
``tune.with_resources`` with ``--cpus-per-trial`` CPUs each), on a local Ray started here
(``ray.init(num_cpus=--num-cpus)``) or on a running cluster (``--address auto``,
``ray://HOST:PORT`` or ``HOST:PORT``); on several machines ``--out`` must be a folder that
every node sees (NFS or the like: Tune's storage and the trial folders live in it) and
each node needs this package installed. A failed trial is retried ``--max-failures``
times (``tune.FailureConfig``) and then reported with its error in ``trials.csv`` and the
leaderboard. ``--resume`` continues an interrupted benchmark (``Tuner.restore`` on
``OUT/tune``): finished trials are never run again (each writes ``result.json``, which a
restarted trial returns at once), unfinished ones start over, failed ones stay failed
unless ``--retry-errored``.

**Files** in ``--out``: ``benchmark.yaml`` (the plan and every session's command and wall
time), ``trials/<trial>/`` (``run/``: the training run folder; ``heldout/``: the
evaluation report; ``result.json``; ``attempts.log``; ``error.txt`` of failed attempts),
``trials.csv`` (every trial, failed and unrun ones with their status and error),
``scores.csv``, ``leaderboard.md``, ``plots/*.png`` and ``tune/`` (Tune's experiment).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import json
import os
import platform
import re
import shlex
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

if not __package__:  # run as a file: make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.runfolder import write_atomically
from cdslm_gym.tools.cliutil import HelpFormatter, add_debug_flag, guarded_main, plain

__all__ = ["ALGORITHMS", "TRIAL_COLUMNS", "TaskSpec", "plan_grid", "run_trial",
           "run_benchmark", "collect_trials", "score_table", "write_report", "main"]

#: Algorithm name -> (the SB3 algorithm, env keyword arguments on top of the task's).
ALGORITHMS = {
    "ppo": ("ppo", {}),
    "sac": ("sac", {}),
    "td3": ("td3", {}),
    "residual-ppo": ("ppo", {"action_mode": "residual_full", "residual_base": "integral",
                             "observe_body": True}),
}
BACKENDS = ("config", "mujoco", "kinematic")
#: The columns of ``trials.csv``.
TRIAL_COLUMNS = (
    "trial", "status", "algorithm", "task", "method", "env_id", "backend", "randomize",
    "seed", "budget", "attempts", "wall_time_s", "train_time_s", "eval_time_s",
    "trained_timesteps", "tip_rmse_mm", "baseline_tip_rmse_mm", "rmse_ratio", "score",
    "collision_free", "baseline_collision_free", "progress", "success_rate", "cases",
    "run_dir", "eval_dir", "error")
PLAN_FILE = "benchmark.yaml"
RESULT_FILE = "result.json"
_ADDRESS = re.compile(r"^(auto|ray://[^\s:/]+:\d+|[^\s:/]+:\d+)$")


# ----------------------------------------------------------------------------- the plan
@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One task of the grid: ``source`` (a config file or an env id), a backend on top
    (None: the config's) and a randomization preset on top (None: the config's)."""

    source: str
    backend: str | None = None
    randomize: str | None = None

    @property
    def name(self) -> str:
        src = Path(self.source)
        base = src.stem if self.source.endswith((".yaml", ".yml")) else \
            self.source.split(":")[-1].split("/")[-1]
        return base + (f"@{self.backend}" if self.backend else "") + \
            (f"+randomize={self.randomize}" if self.randomize else "")

    def document(self) -> dict:
        """The env config document (a config file parsed; an env id as ``{env_id}``)."""
        from agents.common import read_yaml

        if self.source.endswith((".yaml", ".yml")):
            doc = read_yaml(self.source, "task config")
            if not isinstance(doc, Mapping) or "env_id" not in doc:
                raise ValueError(f"task config {self.source!r} must be a mapping with an "
                                 "env_id (configs/*.yaml)")
            return dict(doc)
        return {"env_id": self.source, "env_kwargs": {}}


def _int(name: str, value, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be {span}, got {value}")
    return value


def parse_budgets(items: Sequence, algos: Sequence[str]) -> dict[str, list[int]]:
    """``{algo: [budgets]}`` from ``["200000", "sac:50000"]``: a bare number is every
    algorithm's budget unless one is named (``ALGO:N``, repeatable)."""
    plain_b, named = [], {}
    for item in items:
        text = str(item)
        algo, sep, num = text.rpartition(":")
        try:
            n = int(float(num))
        except ValueError:
            raise ValueError(f"--budgets entries must be N or ALGO:N timesteps, got "
                             f"{text!r}") from None
        if n != float(num) or n < 1:
            raise ValueError(f"--budgets: a budget must be a whole number >= 1, got {text!r}")
        if sep:
            if algo not in ALGORITHMS:
                raise ValueError(f"--budgets {text!r}: {algo!r} is not one of "
                                 f"{list(ALGORITHMS)}")
            named.setdefault(algo, []).append(n)
        else:
            plain_b.append(n)
    out = {}
    for a in algos:
        out[a] = named.get(a) or plain_b
        if not out[a]:
            raise ValueError(f"--budgets gives no budget for {a!r}: add N or {a}:N")
    return out


def _overrides_for(algorithm: str, overrides: Mapping | None) -> dict:
    """The hyperparameters of ``overrides`` for ``algorithm``: plain keys for every
    algorithm, ``ALGO.key`` for one (``ppo.key`` also for residual-ppo, which is PPO)."""
    out = {}
    for key, value in dict(overrides or {}).items():
        prefix, sep, name = str(key).rpartition(".")
        if not sep:
            out[key] = value
            continue
        if prefix not in ALGORITHMS:
            raise ValueError(f"--params {key!r}: {prefix!r} is not one of {list(ALGORITHMS)}")
        if prefix in (algorithm, ALGORITHMS[algorithm][0]):
            out[name] = value
    return out


def _budget_label(n: int) -> str:
    return f"{n // 1_000_000}M" if n % 1_000_000 == 0 else \
        f"{n // 1000}k" if n % 1000 == 0 else str(n)


def _key(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")


def plan_grid(algos: Sequence[str], tasks: Sequence[str], seeds: Sequence[int],
              budgets: Sequence, *, backends: Sequence[str] = ("config",),
              randomize: Sequence[str] = ("none",), env_kwargs: Mapping | None = None,
              overrides: Mapping | None = None, hyperparams: str | None = None,
              n_envs: int | None = None, eval_freq: int = 0, check_envs: bool = True
              ) -> list[dict]:
    """The trials of the grid, each a YAML-ready dict (``trial`` key, ``algorithm``,
    ``algo``, ``task``, ``method``, ``env`` document, ``backend``, ``randomize``, ``seed``,
    ``budget`` and the training settings), every one checked: a ValueError / TypeError
    naming the bad input before anything runs."""
    from agents.common import (
        check_model_kwargs,
        load_hyperparams,
        prepare_hyperparams,
        resolve_env,
    )
    from agents.train import EVAL_SEED_OFFSET, MAX_SEED

    for name, seq in (("algos", algos), ("tasks", tasks), ("seeds", seeds),
                      ("budgets", budgets), ("backends", backends),
                      ("randomize", randomize)):
        if isinstance(seq, str) or not len(seq):
            raise ValueError(f"--{name} must list at least one value, got {seq!r}")
        if len(set(map(str, seq))) != len(seq):
            raise ValueError(f"--{name} lists a value twice: {list(seq)}")
    for a in algos:
        if a not in ALGORITHMS:
            raise ValueError(f"--algos: {a!r} is not one of {list(ALGORITHMS)}")
    for b in backends:
        if b not in BACKENDS:
            raise ValueError(f"--backends: {b!r} is not one of {list(BACKENDS)}")
    seeds = [_int("seed", s, 0, MAX_SEED - EVAL_SEED_OFFSET) for s in seeds]
    per_algo = parse_budgets(budgets, algos)
    if n_envs is not None:
        _int("n_envs", n_envs, 1, 1024)
    _int("eval_freq", eval_freq, -(2 ** 62))
    specs = [TaskSpec(t, None if b == "config" else b, None if r == "none" else r)
             for t in tasks for b in backends for r in randomize]
    trials, checked = [], set()
    for spec in specs:
        doc = spec.document()
        for algorithm in algos:
            algo, algo_kwargs = ALGORITHMS[algorithm]
            kwargs = {**dict(env_kwargs or {}), **algo_kwargs}
            if spec.randomize is not None:
                kwargs["randomize"] = spec.randomize
            setup = resolve_env(None, config=doc, env_kwargs=kwargs, backend=spec.backend)
            backend = setup.env_kwargs.get("backend", "mujoco")
            raw = load_hyperparams(algo, setup.env_id, hyperparams, backend=backend)
            mine = _overrides_for(algorithm, overrides)
            raw.update(mine)
            prep = prepare_hyperparams(raw)
            check_model_kwargs(algo, prep.model_kwargs)
            full = {**prep.env_kwargs, **setup.env_kwargs}
            marker = (setup.env_id, yaml.safe_dump(full, sort_keys=True), str(doc.get("path")))
            if check_envs and marker not in checked:  # the env's own checks of the values
                dataclasses.replace(setup, env_kwargs=full).make().close()
                checked.add(marker)
            for budget in per_algo[algorithm]:
                method = f"{algorithm} ({_budget_label(budget)})"
                for seed in seeds:
                    trials.append({
                        "trial": _key(f"{algorithm}-{spec.name}-b{budget}-s{seed}"),
                        "algorithm": algorithm, "algo": algo, "task": spec.name,
                        "method": method, "env": doc, "env_kwargs": kwargs,
                        "backend": spec.backend, "randomize": spec.randomize,
                        "seed": seed, "budget": budget, "hyperparams": hyperparams,
                        "overrides": mine, "n_envs": n_envs,
                        "eval_freq": eval_freq})
    keys = [t["trial"] for t in trials]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ValueError(f"two tasks have the same name {dup[0]!r}; give them different "
                         "file names")
    return trials


# ----------------------------------------------------------------------------- one trial
def _write_json(path: Path, data: dict) -> None:
    # whole or not at all: a killed trial never leaves half a result
    text = json.dumps(data, indent=1, sort_keys=True)
    write_atomically(path, lambda tmp: Path(tmp).write_text(text))


def _log(path: Path, text: str) -> None:
    with open(path, "a") as fh:
        fh.write(f"{_dt.datetime.now().isoformat(timespec='seconds')} pid {os.getpid()} "
                 f"{text}\n")


def train_and_evaluate(trial: Mapping, folder) -> dict:
    """Train ``trial`` (a dict of :func:`plan_grid`) with :func:`agents.train.train` into
    ``folder/trials/<trial>/run`` and evaluate it on the held-out suite with
    :func:`agents.evaluate.evaluate` (the exact baseline beside it, no peers) into
    ``.../heldout``; write and return its ``result.json``. A trial whose ``result.json``
    exists returns it without running again."""
    import fcntl

    tdir = Path(folder) / "trials" / trial["trial"]
    tdir.mkdir(parents=True, exist_ok=True)
    # One attempt at a time: a worker of an interrupted session may still be running when
    # the resumed one starts; the lock is released when its process ends.
    with open(tdir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _train_and_evaluate(trial, tdir)


def _train_and_evaluate(trial: Mapping, tdir: Path) -> dict:
    from agents.evaluate import evaluate
    from agents.train import train

    done = tdir / RESULT_FILE
    if done.is_file():
        _log(tdir / "attempts.log", "finished before: returning result.json")
        return json.loads(done.read_text())
    _log(tdir / "attempts.log", "started")
    try:
        t0 = time.perf_counter()
        run = train(trial["algo"], config=trial["env"], hyperparams=trial["hyperparams"],
                    overrides=trial["overrides"], env_kwargs=trial["env_kwargs"],
                    n_envs=trial["n_envs"], seed=trial["seed"], timesteps=trial["budget"],
                    out=tdir / "run", backend=trial["backend"],
                    eval_freq=trial["eval_freq"], save_freq=0, progress_bar=False,
                    tensorboard=False, overwrite=True)
        t1 = time.perf_counter()
        rows = evaluate(run, suite="heldout", out=tdir / "heldout", plots=False, peers=())
        t2 = time.perf_counter()
    except BaseException:
        with open(tdir / "error.txt", "a") as fh:
            fh.write(f"--- attempt at {_dt.datetime.now().isoformat(timespec='seconds')}\n")
            fh.write(traceback.format_exc())
        _log(tdir / "attempts.log", "failed")
        raise
    from agents.runfolder import load_run_config

    agent = rows[0]
    base = next(r for r in rows if r["method"].startswith("baseline"))
    cfg = load_run_config(run)
    result = {
        "trial": trial["trial"], "tip_rmse_mm": agent["tip_rmse_mm"],
        "baseline_tip_rmse_mm": base["tip_rmse_mm"], "rmse_ratio": agent["vs_baseline"],
        "collision_free": agent["collision_free"],
        "baseline_collision_free": base["collision_free"], "progress": agent["progress"],
        "success_rate": agent["success_rate"], "cases": agent["episodes"],
        "train_time_s": t1 - t0, "eval_time_s": t2 - t1, "wall_time_s": t2 - t0,
        "trained_timesteps": cfg["trained_timesteps"], "env_id": cfg["env"]["env_id"],
        "backend": cfg["env"]["env_kwargs"].get("backend", "mujoco"),
        "run_dir": str(run), "eval_dir": str(tdir / "heldout")}
    _write_json(done, result)
    _log(tdir / "attempts.log", "finished")
    return result


def run_trial(config: Mapping) -> None:
    """The Tune trainable: :func:`train_and_evaluate` of ``config["trial"]`` into
    ``config["folder"]``, its result reported to Tune."""
    from ray import tune

    tune.report({k: v for k, v in train_and_evaluate(config["trial"], config["folder"]).items()
                 if isinstance(v, int | float)})


# ----------------------------------------------------------------------------- Ray Tune
def _runtime_env() -> dict:
    """Workers import this checkout's ``agents`` and ``cdslm_gym`` first (a cluster on
    other machines needs the package installed there)."""
    root = str(Path(__file__).resolve().parent.parent)
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    return {"env_vars": {"PYTHONPATH": path}}


def _init_ray(address: str | None, num_cpus: int | None) -> None:
    import ray

    if address is None:
        ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False,
                 runtime_env=_runtime_env(), log_to_driver=True)
    else:
        ray.init(address=address, runtime_env=_runtime_env(), log_to_driver=True)


def check_run_args(folder, *, address: str | None, num_cpus: int | None,
                   cpus_per_trial: float, max_failures: int, max_concurrent: int,
                   resume: bool) -> Path:
    """The benchmark folder (absolute) once the run's own arguments are checked (before
    the grid, which imports the training stack)."""
    from cdslm_gym.tools.cliutil import check_writable

    folder = Path(folder).resolve()
    if address is not None and not _ADDRESS.match(address):
        raise ValueError(f"--address must be auto, ray://HOST:PORT or HOST:PORT, got "
                         f"{address!r}")
    if isinstance(cpus_per_trial, bool) or not isinstance(cpus_per_trial, int | float) or \
            not cpus_per_trial > 0:
        raise ValueError(f"--cpus-per-trial must be > 0, got {cpus_per_trial!r}")
    _int("max_failures", max_failures, 0)
    _int("max_concurrent", max_concurrent, 0)
    if num_cpus is not None:
        _int("num_cpus", num_cpus, 1)
        if address is not None:
            raise ValueError("--num-cpus is for the local Ray; a cluster (--address) has "
                             "its own")
    plan_file = folder / PLAN_FILE
    if resume and not plan_file.is_file():
        raise ValueError(f"--resume: {folder} holds no benchmark ({PLAN_FILE}); start one "
                         "without --resume")
    if not resume:
        if plan_file.exists():
            raise ValueError(f"--out {str(folder)!r} already holds a benchmark; pass --resume "
                             "to continue it or choose another --out")
        check_writable(folder, what="--out")
    return folder


def run_benchmark(folder, trials: Sequence[Mapping] | None = None, *, address: str | None = None,
                  num_cpus: int | None = None, cpus_per_trial: float = 1.0,
                  max_failures: int = 2, max_concurrent: int = 0, resume: bool = False,
                  retry_errored: bool = False, reps: int = 2000, stats_seed: int = 0,
                  plots: bool = True) -> list[dict]:
    """Run (or with ``resume`` continue) the benchmark of ``trials`` (:func:`plan_grid`;
    with ``resume`` the plan in ``folder/benchmark.yaml``) on Ray Tune, then write
    ``trials.csv``, ``scores.csv``, ``leaderboard.md`` and the plots; return the trial
    rows. See the module docstring."""
    folder = check_run_args(folder, address=address, num_cpus=num_cpus,
                            cpus_per_trial=cpus_per_trial, max_failures=max_failures,
                            max_concurrent=max_concurrent, resume=resume)
    plan_file = folder / PLAN_FILE
    if resume:
        if trials is not None:
            raise ValueError("resume takes the plan from the folder; give no grid")
        plan = yaml.safe_load(plan_file.read_text())
    else:
        if trials is None or not trials:
            raise ValueError("no trials to run")
        folder.mkdir(parents=True, exist_ok=True)
        plan = {"created": _dt.datetime.now().isoformat(timespec="seconds"),
                "trials": list(trials), "sessions": []}
    session = {"command": shlex.join(sys.orig_argv),
               "started": _dt.datetime.now().isoformat(timespec="seconds"),
               "address": address or "local", "machine": _machine(), "wall_time_s": None}
    plan["sessions"].append(session)
    _write_plan(plan_file, plan)
    t0 = time.perf_counter()

    from ray import tune

    _init_ray(address, num_cpus)
    try:
        trainable = tune.with_resources(run_trial, {"cpu": cpus_per_trial})
        exp = folder / "tune"
        if resume and tune.Tuner.can_restore(str(exp)):
            tuner = tune.Tuner.restore(str(exp), trainable, resume_unfinished=True,
                                       resume_errored=False, restart_errored=retry_errored)
        else:  # a fresh start, or the first session was killed before Tune saved its state
            tuner = tune.Tuner(
                trainable,
                param_space={"folder": str(folder),
                             "trial": tune.grid_search(list(plan["trials"]))},
                tune_config=tune.TuneConfig(
                    max_concurrent_trials=max_concurrent or None, reuse_actors=False,
                    trial_name_creator=_trial_name, trial_dirname_creator=_trial_name),
                run_config=tune.RunConfig(
                    name="tune", storage_path=str(folder), verbose=1,
                    failure_config=tune.FailureConfig(max_failures=max_failures)))
        grid = tuner.fit()
        for result in grid:  # errors Tune saw outside the trial's code (a worker died)
            if result.error is not None:
                tdir = folder / "trials" / result.config["trial"]["trial"]
                tdir.mkdir(parents=True, exist_ok=True)
                if not (tdir / "error.txt").is_file():
                    (tdir / "error.txt").write_text(f"--- reported by Tune\n{result.error}\n")
    finally:
        import ray

        ray.shutdown()
        session["wall_time_s"] = round(time.perf_counter() - t0, 1)
        _write_plan(plan_file, plan)
    return write_report(folder, reps=reps, seed=stats_seed, plots=plots)


def _trial_name(trial) -> str:
    return trial.config["trial"]["trial"]


def _write_plan(path: Path, plan: dict) -> None:
    text = yaml.safe_dump(plan, sort_keys=False)
    write_atomically(path, lambda tmp: Path(tmp).write_text(text))


def _machine() -> str:
    return f"{platform.node()}: {platform.processor() or platform.machine()}, " \
           f"{os.cpu_count()} CPUs, {platform.system()} {platform.release()}"


# ----------------------------------------------------------------------------- the files
def _error_line(text: str) -> str:
    """The last attempt's exception as one line (``Type: message``)."""
    last = text.rsplit("--- ", 1)[-1].strip().splitlines()
    lines = [ln.strip() for ln in last if ln.strip() and not ln.startswith(" ")]
    return lines[-1][:300] if lines else "unknown error"


def collect_trials(folder) -> list[dict]:
    """One row (:data:`TRIAL_COLUMNS`) per trial of ``folder/benchmark.yaml``, read from
    the trial folders: ``complete`` (its result), ``error`` (its last error, one line;
    ``error.txt`` has every attempt's traceback) or ``pending`` (never finished)."""
    folder = Path(folder)
    plan_file = folder / PLAN_FILE
    if not plan_file.is_file():
        raise ValueError(f"{folder} holds no benchmark ({PLAN_FILE})")
    rows = []
    for t in yaml.safe_load(plan_file.read_text())["trials"]:
        tdir = folder / "trials" / t["trial"]
        row = {k: "" for k in TRIAL_COLUMNS}
        row.update({k: t[k] for k in ("trial", "algorithm", "task", "method", "seed",
                                      "budget")},
                   env_id=t["env"]["env_id"], backend=t["backend"] or "config",
                   randomize=t["randomize"] or "none")
        log = tdir / "attempts.log"
        row["attempts"] = sum(" started" in ln for ln in log.read_text().splitlines()) \
            if log.is_file() else 0
        if (tdir / RESULT_FILE).is_file():
            res = json.loads((tdir / RESULT_FILE).read_text())
            row.update({k: res[k] for k in TRIAL_COLUMNS if k in res and k != "trial"})
            row["score"] = 1.0 / res["rmse_ratio"] if res["rmse_ratio"] > 0 else float("inf")
            row["status"] = "complete"
        elif (tdir / "error.txt").is_file():
            row.update(status="error", error=_error_line((tdir / "error.txt").read_text()))
        else:
            row["status"] = "pending"
        rows.append(row)
    return rows


def score_table(trials: Sequence[Mapping]) -> list[dict]:
    """The score rows (:data:`agents.leaderboard.SCORE_COLUMNS`) of the finished trials:
    ``rmse_score`` (baseline RMSE / policy RMSE) for each, ``collision_free`` for the
    ObstacleCourse ones."""
    from cdslm_gym.envs.suites import task_of

    out = []
    for t in trials:
        if t["status"] != "complete":
            continue
        base = {k: t[k] for k in ("task", "method", "algorithm", "budget", "seed", "trial")}
        out.append({**base, "metric": "rmse_score", "score": float(t["score"])})
        if task_of(t["env_id"]).endswith("ObstacleCourse"):
            out.append({**base, "metric": "collision_free",
                        "score": float(t["collision_free"])})
    return out


def _write_csv(path: Path, rows: Sequence[Mapping], columns: Sequence[str]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)
    return path


def write_report(folder, *, reps: int = 2000, seed: int = 0, plots: bool = True
                 ) -> list[dict]:
    """``trials.csv``, ``scores.csv``, ``leaderboard.md`` and ``plots/`` of the benchmark in
    ``folder`` from its files alone (rerun offline by ``report``); return the trial rows."""
    from agents.leaderboard import SCORE_COLUMNS, aggregate, format_leaderboard, write_plots

    folder = Path(folder)
    trials = collect_trials(folder)
    scores = score_table(trials)
    _write_csv(folder / "trials.csv", trials, TRIAL_COLUMNS)
    _write_csv(folder / "scores.csv", scores, SCORE_COLUMNS)
    agg = aggregate(scores, reps=reps, seed=seed)
    files = write_plots(agg, folder / "plots") if plots and scores else {}
    files = {k: [f"plots/{n}" for n in v] for k, v in files.items()}
    plan = yaml.safe_load((folder / PLAN_FILE).read_text())
    sessions = plan.get("sessions", [])
    wall = sum(s.get("wall_time_s") or 0.0 for s in sessions)
    counts = {s: sum(t["status"] == s for t in trials) for s in ("complete", "error",
                                                                 "pending")}
    header = [f"# Benchmark `{folder.name}`", "",
              f"{len(trials)} trials: {counts['complete']} complete, {counts['error']} "
              f"failed, {counts['pending']} not run. Wall time {wall:.0f} s over "
              f"{len(sessions)} session(s); machine: "
              f"{sessions[-1]['machine'] if sessions else _machine()}; Ray: "
              f"{', '.join(sorted({s['address'] for s in sessions}))}.", "",
              "Command(s):", ""] + [f"    {s['command']}" for s in sessions] + [""]
    (folder / "leaderboard.md").write_text(format_leaderboard(agg, trials, header=header,
                                                              plots=files))
    return trials


# ----------------------------------------------------------------------------- CLI
EPILOG = """examples:
  python -m agents.benchmark run --out bench/tiny --algos ppo sac --tasks \\
      configs/tipfollow_spiral_kinematic.yaml --seeds 0 1 --budgets 512 \\
      --params ppo.n_steps:64 batch_size:64 sac.learning_starts:100
  python -m agents.benchmark run --out bench/v1 --algos ppo sac td3 residual-ppo \\
      --tasks configs/tipfollow_random.yaml configs/obstacle_course.yaml \\
      --randomize none default --seeds 0 1 2 3 4 --budgets 1000000 sac:200000 td3:200000 \\
      --address auto
  python -m agents.benchmark run --out bench/v1 --resume
  python -m agents.benchmark report bench/v1

--address: auto (a cluster started on this machine with ray start), ray://HOST:PORT (Ray
Client) or HOST:PORT (the head's GCS). On several machines --out must be a shared folder."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m agents.benchmark",
                                 description=plain(__doc__.split("\n\n")[0]),
                                 formatter_class=HelpFormatter, epilog=EPILOG)
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run or resume a benchmark", formatter_class=HelpFormatter)
    run.add_argument("--out", required=True, help="the benchmark folder")
    run.add_argument("--resume", action="store_true",
                     help="continue the benchmark in --out (its own plan; give no grid)")
    run.add_argument("--retry-errored", action="store_true",
                     help="with --resume: run the failed trials again")
    g = run.add_argument_group("the grid (not with --resume)")
    g.add_argument("--algos", nargs="+", choices=list(ALGORITHMS), metavar="ALGO",
                   help=f"algorithms: {', '.join(ALGORITHMS)}")
    g.add_argument("--tasks", nargs="+", metavar="CONFIG_OR_ID",
                   help="env configs (configs/*.yaml) or env ids")
    g.add_argument("--backends", nargs="+", choices=BACKENDS, metavar="BACKEND",
                   help="config (the task's own), mujoco, kinematic (default: config)")
    g.add_argument("--randomize", nargs="+", metavar="PRESET",
                   help="none (the task's own) or a preset, e.g. default (default: none)")
    g.add_argument("--seeds", nargs="+", type=int, help="training seeds")
    g.add_argument("--budgets", nargs="+", metavar="N|ALGO:N",
                   help="training timesteps: N for every algorithm, ALGO:N for one")
    g.add_argument("--params", nargs="+", default=None, metavar="KEY:VALUE",
                   help="hyperparameters on top of configs/hyperparams/<algo>.yml: KEY for "
                   "every algorithm, ALGO.KEY for one (ppo.KEY: ppo and residual-ppo)")
    g.add_argument("--hyperparams", help="RL Zoo-format YAML (default "
                   "configs/hyperparams/<algo>.yml)")
    g.add_argument("--env-kwargs", nargs="+", default=None, metavar="KEY:VALUE",
                   help="env keyword arguments on top of every task's")
    g.add_argument("--n-envs", type=int, help="parallel envs per trial (default the "
                   "hyperparameters')")
    g.add_argument("--eval-freq", type=int, help="agents.train's eval callback, timesteps; "
                   "<= 0: none (default 0: the held-out suite is the evaluation)")
    g.add_argument("--no-env-check", action="store_true",
                   help="skip building each distinct env once before Ray starts")
    r = run.add_argument_group("Ray")
    r.add_argument("--address", help="a running cluster: auto, ray://HOST:PORT, HOST:PORT "
                   "(default: start a local Ray)")
    r.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    r.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs each trial holds")
    r.add_argument("--max-failures", type=int, default=2,
                   help="retries of a failed trial before it is reported as failed")
    r.add_argument("--max-concurrent", type=int, default=0,
                   help="trials at once (0: as many as the CPUs allow)")
    for p in (run, sub.add_parser("report", help="the statistics and leaderboard of a "
                                  "benchmark folder again, offline",
                                  formatter_class=HelpFormatter)):
        if p is not run:
            p.add_argument("folder", help="the benchmark folder")
        p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
        p.add_argument("--stats-seed", type=int, default=0, help="seed of the bootstrap")
        p.add_argument("--no-plots", action="store_true", help="tables only")
        add_debug_flag(p)
    return ap


_GRID = ("algos", "tasks", "backends", "randomize", "seeds", "budgets", "params",
         "hyperparams", "env_kwargs", "n_envs", "eval_freq")


def _summary(folder: Path, rows: Sequence[Mapping]) -> str:
    done = sum(r["status"] == "complete" for r in rows)
    return (f"{done} of {len(rows)} trials complete; leaderboard: {folder / 'leaderboard.md'}"
            f", trials: {folder / 'trials.csv'}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        from agents.common import parse_key_values

        if args.command == "report":
            rows = write_report(args.folder, reps=args.reps, seed=args.stats_seed,
                                plots=not args.no_plots)
            print(_summary(Path(args.folder), rows))
            return 0
        check_run_args(args.out, address=args.address, num_cpus=args.num_cpus,
                       cpus_per_trial=args.cpus_per_trial, max_failures=args.max_failures,
                       max_concurrent=args.max_concurrent, resume=args.resume)
        given = [k for k in _GRID if getattr(args, k) is not None]
        if args.resume:
            if given:
                raise ValueError(f"--resume continues the plan in --out; drop "
                                 f"--{given[0].replace('_', '-')}")
            trials = None
        else:
            if args.retry_errored:
                raise ValueError("--retry-errored is for --resume")
            missing = [k for k in ("algos", "tasks", "seeds", "budgets") if
                       getattr(args, k) is None]
            if missing:
                raise ValueError(f"a new benchmark needs --{missing[0]} (or --resume)")
            trials = plan_grid(
                args.algos, args.tasks, args.seeds, args.budgets,
                backends=args.backends or ("config",), randomize=args.randomize or ("none",),
                env_kwargs=parse_key_values(args.env_kwargs),
                overrides=parse_key_values(args.params), hyperparams=args.hyperparams,
                n_envs=args.n_envs, eval_freq=0 if args.eval_freq is None else args.eval_freq,
                check_envs=not args.no_env_check)
            print(f"{len(trials)} trials")
        rows = run_benchmark(args.out, trials, address=args.address, num_cpus=args.num_cpus,
                             cpus_per_trial=args.cpus_per_trial,
                             max_failures=args.max_failures,
                             max_concurrent=args.max_concurrent, resume=args.resume,
                             retry_errored=args.retry_errored, reps=args.reps,
                             stats_seed=args.stats_seed, plots=not args.no_plots)
        print(_summary(Path(args.out).resolve(), rows))
        return 0

    return guarded_main("agents.benchmark", body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
