"""Train PPO, SAC or TD3 (Stable-Baselines3) on a cdslm_gym env into a run folder.

::

    python -m agents.train --algo ppo --env cdslm_gym/TipFollow-v0 \\
        --config configs/tipfollow_spiral_kinematic.yaml --timesteps 100000 --out runs/ppo

The run folder holds ``model.zip``, ``vecnormalize.pkl`` (when the hyperparameters
normalise), ``config.yaml`` (algo, env, hyperparameters, seed, timesteps, versions),
``learning_curve.csv`` / ``learning_curve.png`` (episode return and tip error against
timesteps), ``monitor/`` (SB3 ``Monitor`` CSVs), ``eval/evaluations.npz`` and
``best/`` (``EvalCallback`` on a separate eval env), ``checkpoints/`` and ``tb/``
(TensorBoard).

Hyperparameters: the env id's entry of ``configs/hyperparams/<algo>.yml`` (RL Zoo format),
or its ``<env id>@<backend>`` entry where the file has one for the run's backend.

Normalisation (``normalize`` in ``configs/hyperparams/<algo>.yml``): the observation
mixes radians, metres of very different sizes (feed up to 1 m, tip error of mm) and
rad/s, so every algorithm normalises observations (``VecNormalize``); PPO also normalises
rewards (its value targets), SAC and TD3 do not (their replay buffer already holds raw
rewards and the critics' targets need no rescaling at these magnitudes). The eval env
uses the training statistics with reward normalisation off.

Repeatability: with the same seed, arguments and machine a run is repeated exactly
(``set_random_seed``, the algorithm's ``seed``, env reset and action-space seeds
``seed + rank``; the eval env uses ``seed + 10000``; torch threads default to 1).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as _dt
import functools
import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import yaml

if not __package__:  # run as a file (python agents/train.py): make the package importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.common import (
    ALGO_NAMES,
    MONITOR_KEYWORDS,
    EnvSetup,
    algo_class,
    load_hyperparams,
    make_env,
    parse_key_values,
    prepare_hyperparams,
    resolve_env,
    vec_episode_tracking,
    versions,
)

__all__ = ["train", "build_vec_env", "write_learning_curve", "main", "EVAL_SEED_OFFSET"]

#: How training envs are vectorised: SB3's DummyVecEnv / SubprocVecEnv of single envs, or
#: ``gymnasium.make_vec``'s vector entry point in this process (TipFollow's kinematic
#: backend is batched in numpy there, :mod:`cdslm_gym.envs.vector`).
VEC_ENVS = ("dummy", "subproc", "batched")

#: The eval env's seeds start here above the training seed (other scenes than training).
EVAL_SEED_OFFSET = 10_000
LEARNING_CURVE_COLUMNS = ("timesteps", "episode", "return", "length", "tip_rmse_mm",
                          "tip_max_mm", "body_deviation_max_mm", "progress", "is_success",
                          "collision", "wall_time_s")


def build_vec_env(setup: EnvSetup, *, n_envs: int, seed: int, monitor_dir: Path | None = None,
                  vec_env: str = "dummy"):
    """A ``VecEnv`` of ``n_envs`` copies of ``setup``'s env, each in ``Monitor`` (writing
    :data:`~agents.common.MONITOR_KEYWORDS` to ``monitor_dir`` if given) around
    :class:`~agents.common.EpisodeTracking`; seeds ``seed + rank``."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    if vec_env == "batched":  # gymnasium.make_vec's vector entry point, in this process
        import gymnasium as gym

        import cdslm_gym  # noqa: F401
        from cdslm_gym.envs.vector import sb3_vec_env

        if gym.spec(setup.env_id).vector_entry_point:
            venv = gym.make_vec(setup.env_id, num_envs=n_envs,
                                vectorization_mode="vector_entry_point", **setup.kwargs())
        else:  # no batched version: single envs, reset within the step as SB3 expects
            venv = gym.make_vec(setup.env_id, num_envs=n_envs, vectorization_mode="sync",
                                vector_kwargs={"autoreset_mode":
                                               gym.vector.AutoresetMode.SAME_STEP},
                                **setup.kwargs())
        if monitor_dir is not None:
            monitor_dir.mkdir(parents=True, exist_ok=True)
        return VecMonitor(vec_episode_tracking(sb3_vec_env(venv)),
                          None if monitor_dir is None else str(monitor_dir / "batched"),
                          info_keywords=MONITOR_KEYWORDS)
    cls = DummyVecEnv if vec_env == "dummy" else SubprocVecEnv
    return make_vec_env(functools.partial(make_env, setup.env_id), n_envs=n_envs, seed=seed,
                        env_kwargs=setup.kwargs(), vec_env_cls=cls,
                        monitor_dir=None if monitor_dir is None else str(monitor_dir),
                        monitor_kwargs={"info_keywords": MONITOR_KEYWORDS})


def _learning_curve_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class LearningCurve(BaseCallback):
        """Collects every finished training episode (``info["episode"]`` from ``Monitor``)
        with the exact number of timesteps at which it ended."""

        def __init__(self):
            super().__init__()
            self.rows: list[dict] = []
            self._t0 = time.perf_counter()

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                ep = info.get("episode")
                if ep is None:
                    continue
                self.rows.append({
                    "timesteps": int(self.num_timesteps), "episode": len(self.rows) + 1,
                    "return": float(ep["r"]), "length": int(ep["l"]),
                    "tip_rmse_mm": 1e3 * float(ep["tip_rmse"]),
                    "tip_max_mm": 1e3 * float(ep["tip_max"]),
                    "body_deviation_max_mm": 1e3 * float(ep["body_deviation_max"]),
                    "progress": float(ep["progress"]), "is_success": bool(ep["is_success"]),
                    "collision": bool(ep["collision"]),
                    "wall_time_s": time.perf_counter() - self._t0})
            return True

    return LearningCurve()


def write_learning_curve(run_dir: Path, rows: list[dict]) -> list[Path]:
    """Write ``learning_curve.csv`` (one row per training episode) and
    ``learning_curve.png`` (return and tip RMSE against timesteps, with the eval env's
    mean return from ``eval/evaluations.npz`` where there is one)."""
    run_dir = Path(run_dir)
    csv_path = run_dir / "learning_curve.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=LEARNING_CURVE_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_e) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    if rows:
        t = np.array([r["timesteps"] for r in rows])
        ret = np.array([r["return"] for r in rows])
        err = np.array([r["tip_rmse_mm"] for r in rows])
        k = max(1, len(rows) // 20)
        smooth = lambda y: np.convolve(y, np.ones(k) / k, mode="valid")  # noqa: E731
        ax_r.plot(t, ret, ".", ms=3, alpha=0.35, color="C0", label="training episodes")
        ax_r.plot(t[k - 1:], smooth(ret), color="C0", label=f"running mean ({k})")
        ax_e.plot(t, err, ".", ms=3, alpha=0.35, color="C1")
        ax_e.plot(t[k - 1:], smooth(err), color="C1")
        if np.all(err > 0):
            ax_e.set_yscale("log")
    else:
        ax_r.text(0.5, 0.5, "no finished training episode", ha="center",
                  transform=ax_r.transAxes)
    ev = run_dir / "eval" / "evaluations.npz"
    if ev.exists():
        data = np.load(ev)
        if len(data["timesteps"]):
            ax_r.errorbar(data["timesteps"], data["results"].mean(axis=1),
                          yerr=data["results"].std(axis=1), fmt="s-", color="C3", ms=4,
                          label="eval env (deterministic)")
    ax_r.set_ylabel("episode return")
    if ax_r.get_legend_handles_labels()[0]:
        ax_r.legend(fontsize=8)
    ax_e.set_ylabel("episode tip error RMSE (mm)")
    ax_e.set_xlabel("timesteps")
    ax_r.set_title(run_dir.name, fontsize=9)
    fig.tight_layout()
    png = run_dir / "learning_curve.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [csv_path, png]


def _yaml_safe(value):
    """``value`` with anything YAML cannot write (objects) as its ``repr``."""
    if isinstance(value, Mapping):
        return {str(k): _yaml_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_yaml_safe(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    return repr(value)


def _default_run_dir(algo: str, env_id: str, seed: int) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    name = env_id.split(":")[-1].split("/")[-1]
    return Path("runs") / f"{algo}-{name}-seed{seed}-{stamp}"


def train(algo: str, env_id: str | None = None, *, config=None, hyperparams=None,
          overrides: Mapping | None = None, env_kwargs: Mapping | None = None,
          n_envs: int | None = None, seed: int = 0, timesteps: int | None = None,
          out=None, backend: str | None = None, device: str = "cpu",
          eval_freq: int = 10_000, eval_episodes: int = 3, save_freq: int = 50_000,
          vec_env: str = "dummy", n_threads: int = 1, progress_bar: bool = True,
          tensorboard: bool = True, verbose: int = 0, overwrite: bool = False,
          callbacks=()) -> Path:
    """Train ``algo`` on an env and save everything into a run folder; return its path.

    Args:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        env_id: registered id (``"cdslm_gym/TipFollow-v0"``); may be left out when
            ``config`` names one.
        config: env config (``configs/*.yaml`` path or parsed document).
        hyperparams: RL Zoo-format file or ``{env_id: {...}}`` mapping; default
            ``configs/hyperparams/<algo>.yml``.
        overrides: hyperparameters on top of the file's (``{"n_steps": 64}``).
        env_kwargs: env keyword arguments on top of the config's.
        n_envs: parallel envs (default the hyperparameters' ``n_envs``).
        seed: seeds everything (see the module docstring).
        timesteps: training budget (default the hyperparameters' ``n_timesteps``).
        out: run folder (default ``runs/<algo>-<env>-seed<seed>-<time>``); it must not hold
            a ``model.zip`` already unless ``overwrite``.
        backend: ``"mujoco"`` or ``"kinematic"``, on top of everything else.
        device: torch device.
        eval_freq: evaluate every this many timesteps (all envs together) on a separate
            env; ``<= 0`` disables. eval_episodes: episodes per evaluation.
        save_freq: checkpoint every this many timesteps; ``<= 0`` disables.
        vec_env: ``"dummy"`` (default; the envs step in well under a millisecond, so
            subprocesses rarely pay on 2 cores), ``"subproc"``, or ``"batched"``
            (``gymnasium.make_vec``'s vector entry point in this process: TipFollow's
            kinematic backend batched in numpy, :mod:`cdslm_gym.envs.vector`; other envs as
            Gymnasium's ``SyncVectorEnv``).
        n_threads: torch threads (``<= 0``: torch's default).
        progress_bar, tensorboard, verbose: SB3's.
        callbacks: further SB3 callbacks for ``learn``.
    """
    import torch
    from stable_baselines3.common.callbacks import (
        CallbackList,
        CheckpointCallback,
        EvalCallback,
        ProgressBarCallback,
    )
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    cls = algo_class(algo)
    started = time.perf_counter()
    if env_id is None and config is None:
        raise ValueError("give env_id or a config naming one")
    setup = resolve_env(env_id, config=config, env_kwargs=env_kwargs, backend=backend)
    raw = load_hyperparams(algo, setup.env_id, hyperparams,
                           backend=setup.env_kwargs.get("backend", "mujoco"))
    raw.update(dict(overrides or {}))
    prep = prepare_hyperparams(raw)
    if prep.env_kwargs:  # the hyperparameter file's env_kwargs rank below everything else
        setup = dataclasses.replace(setup, env_kwargs={**prep.env_kwargs, **setup.env_kwargs})
    seed = int(seed)
    run_dir = Path(out) if out is not None else _default_run_dir(algo, setup.env_id, seed)
    if (run_dir / "model.zip").exists() and not overwrite:
        raise ValueError(f"{run_dir} already holds a model.zip; choose another --out or pass "
                         "--overwrite")
    run_dir.mkdir(parents=True, exist_ok=True)
    if n_threads > 0:
        torch.set_num_threads(int(n_threads))
    set_random_seed(seed)

    n_envs = prep.n_envs if n_envs is None else int(n_envs)
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    timesteps = prep.n_timesteps if timesteps is None else int(timesteps)
    if timesteps is None or timesteps < 1:
        raise ValueError(f"timesteps must be >= 1 (or n_timesteps in the hyperparameters), "
                         f"got {timesteps}")

    record = {
        "algo": algo, "env": setup.document(), "hyperparams": _yaml_safe(raw),
        "normalize": prep.normalize, "n_envs": n_envs, "seed": seed, "timesteps": timesteps,
        "device": device, "vec_env": vec_env, "eval_freq": eval_freq,
        "eval_episodes": eval_episodes, "save_freq": save_freq, "n_threads": n_threads,
        "versions": versions(), "command": shlex.join(sys.orig_argv),
        "created": _dt.datetime.now().isoformat(timespec="seconds"),
    }
    _write_config(run_dir, record)

    env = build_vec_env(setup, n_envs=n_envs, seed=seed, monitor_dir=run_dir / "monitor",
                        vec_env=vec_env)
    if prep.normalize is not None:
        env = VecNormalize(env, **prep.normalize)
    curve = _learning_curve_callback()
    callbacks = [curve, *callbacks]
    eval_env = None
    if eval_freq > 0:
        from stable_baselines3.common.callbacks import BaseCallback

        # the same vectorisation as training, so that SB3 can sync the VecNormalize stats
        eval_env = build_vec_env(setup, n_envs=1, seed=seed + EVAL_SEED_OFFSET,
                                 vec_env="batched" if vec_env == "batched" else "dummy")
        if prep.normalize is not None:
            eval_env = VecNormalize(eval_env, **{**prep.normalize, "training": False,
                                                 "norm_reward": False})

        class SaveVecNormalize(BaseCallback):
            """On a new best eval: the training env's statistics beside best_model.zip."""

            def _on_step(self) -> bool:
                vn = self.model.get_vec_normalize_env()
                if vn is not None:
                    vn.save(str(run_dir / "best" / "vecnormalize.pkl"))
                return True

        callbacks.append(EvalCallback(
            eval_env, n_eval_episodes=eval_episodes, eval_freq=max(eval_freq // n_envs, 1),
            log_path=str(run_dir / "eval"), best_model_save_path=str(run_dir / "best"),
            callback_on_new_best=SaveVecNormalize(), deterministic=True, verbose=verbose))
    if save_freq > 0:
        callbacks.append(CheckpointCallback(
            save_freq=max(save_freq // n_envs, 1), save_path=str(run_dir / "checkpoints"),
            name_prefix=algo, save_vecnormalize=prep.normalize is not None, verbose=verbose))
    if progress_bar:
        callbacks.append(ProgressBarCallback())

    kwargs = dict(prep.model_kwargs)
    noise = prep.action_noise(int(np.prod(env.action_space.shape)))
    if noise is not None:
        kwargs["action_noise"] = noise
    model = cls(env=env, seed=seed, device=device, verbose=verbose,
                tensorboard_log=str(run_dir / "tb") if tensorboard else None, **kwargs)
    try:
        model.learn(total_timesteps=timesteps, callback=CallbackList(callbacks),
                    tb_log_name=algo, progress_bar=False)
    finally:
        model.save(run_dir / "model.zip")
        vn = model.get_vec_normalize_env()
        if vn is not None:
            vn.save(str(run_dir / "vecnormalize.pkl"))
        env.close()
        if eval_env is not None:
            eval_env.close()
        write_learning_curve(run_dir, curve.rows)
        record["trained_timesteps"] = int(model.num_timesteps)
        record["wall_time_s"] = round(time.perf_counter() - started, 3)
        record["episodes"] = len(curve.rows)
        _write_config(run_dir, record)
    return run_dir


def _write_config(run_dir: Path, record: dict) -> None:
    with open(run_dir / "config.yaml", "w") as fh:
        yaml.safe_dump(record, fh, sort_keys=False)


def load_run_config(run_dir) -> dict:
    """The ``config.yaml`` of a run folder."""
    p = Path(run_dir) / "config.yaml"
    if not p.is_file():
        raise ValueError(f"{run_dir} is not a run folder of agents/train.py (no config.yaml)")
    with open(p) as fh:
        return yaml.safe_load(fh)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m agents.train", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", required=True, choices=ALGO_NAMES)
    ap.add_argument("--env", help="env id, e.g. cdslm_gym/TipFollow-v0 (or from --config)")
    ap.add_argument("--config", help="env config YAML (configs/*.yaml)")
    ap.add_argument("--hyperparams", help="RL Zoo-format YAML (default "
                    "configs/hyperparams/<algo>.yml)")
    ap.add_argument("-params", "--hyperparam", nargs="+", default=[], metavar="KEY:VALUE",
                    help="override hyperparameters, e.g. n_steps:64 "
                    "policy_kwargs:'dict(net_arch=[8])'")
    ap.add_argument("--env-kwargs", nargs="+", default=[], metavar="KEY:VALUE",
                    help="env keyword arguments, e.g. max_feed:0.3")
    ap.add_argument("--n-envs", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timesteps", type=int, help="budget (default n_timesteps of the "
                    "hyperparameters)")
    ap.add_argument("--out", help="run folder (default runs/<algo>-<env>-seed<S>-<time>)")
    ap.add_argument("--backend", choices=("mujoco", "kinematic"))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--eval-freq", type=int, default=10_000, help="timesteps; <= 0: none")
    ap.add_argument("--eval-episodes", type=int, default=3)
    ap.add_argument("--save-freq", type=int, default=50_000, help="timesteps; <= 0: none")
    ap.add_argument("--vec-env", choices=VEC_ENVS, default="dummy",
                    help="batched: gymnasium.make_vec's batched TipFollow (kinematic backend)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (<= 0: default)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--no-tensorboard", action="store_true")
    ap.add_argument("--overwrite", action="store_true", help="reuse a run folder")
    ap.add_argument("-v", "--verbose", type=int, default=0)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        run = train(args.algo, args.env, config=args.config, hyperparams=args.hyperparams,
                    overrides=parse_key_values(args.hyperparam),
                    env_kwargs=parse_key_values(args.env_kwargs), n_envs=args.n_envs,
                    seed=args.seed, timesteps=args.timesteps, out=args.out,
                    backend=args.backend, device=args.device, eval_freq=args.eval_freq,
                    eval_episodes=args.eval_episodes, save_freq=args.save_freq,
                    vec_env=args.vec_env, n_threads=args.threads,
                    progress_bar=not args.no_progress, tensorboard=not args.no_tensorboard,
                    verbose=args.verbose, overwrite=args.overwrite)
    except ValueError as exc:
        print(f"agents.train: {exc}", file=sys.stderr)
        return 2
    cfg = load_run_config(run)
    print(f"trained {cfg['algo']} on {cfg['env']['env_id']} for {cfg['trained_timesteps']} "
          f"timesteps ({cfg['episodes']} episodes) in {cfg['wall_time_s']:.1f} s")
    print(f"run folder: {run}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

